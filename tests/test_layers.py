"""The layers of granchain import only downwards and hold no import cycle (issue 23 item 6).

The order is read from the one block of docs/extending.md that states it, so the page and
this test cannot drift. Every import counts: at the top of a module, inside a function, and
under ``if TYPE_CHECKING:``; importing ``p.q.m`` from outside the package ``p.q`` imports
``p.q`` too (its ``__init__`` runs first).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"granchain": ROOT, "granchain_cli": ROOT / "cli"}  # package -> folder holding it
DOC = ROOT / "docs" / "extending.md"
INTRO = "Layers import only downwards."


def layer_table(text: str) -> list[list[str]]:
    """The paths of each layer, top layer first, from the first fenced block after INTRO:
    a line starting in column 0 lists paths (", "-separated, up to two spaces), and a
    trailing comma carries the list to the next line; an indented line is description only.
    A path without a folder of its own is inside granchain/."""
    block = text[text.index(INTRO):].split("```")[1]
    layers: list[list[str]] = []
    carry = False
    for line in block.splitlines():
        if not line.strip() or line[0].isspace():
            carry = False
            continue
        paths = re.split(r"\s{2,}", line.strip())[0]
        items = [p.strip() for p in paths.split(",") if p.strip()]
        items = [p if p.startswith(("granchain/", "cli/")) else "granchain/" + p for p in items]
        if carry:
            layers[-1].extend(items)
        else:
            layers.append(items)
        carry = paths.rstrip().endswith(",")
    return layers


def modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of granchain/ and cli/granchain_cli/."""
    out = {}
    for package, folder in SOURCES.items():
        for path in sorted((folder / package).rglob("*.py")):
            parts = path.relative_to(folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def layer_of(path: Path, layers: list[list[str]]) -> int | None:
    """Index (0: top) of the layer whose most specific listed path covers ``path``."""
    rel = path.relative_to(ROOT).as_posix()
    best, best_len = None, -1
    for i, items in enumerate(layers):
        for item in items:
            covers = rel == item if item.endswith(".py") else rel.startswith(item)
            if covers and len(item) > best_len:
                best, best_len = i, len(item)
    return best


def imports(name: str, path: Path, known: dict[str, Path]) -> list[tuple[str, int]]:
    """(imported granchain module, line) of every import in the module ``name``: the module
    itself for ``from m import f``, the submodule for ``from p import m``, and each parent
    package outside ``name``'s own."""
    is_package = path.name == "__init__.py"
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")[: len(name.split(".")) - node.level + is_package]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in known else module
                       for a in node.names]
        for target in targets:
            parts = target.split(".")
            while parts and ".".join(parts) not in known:  # an object's name, or not ours
                parts.pop()
            if not parts or ".".join(parts) == name:
                continue
            out.append((".".join(parts), node.lineno))
            # the packages it is imported through, but the top one (whose __init__ runs
            # before any module of it, the importer's own)
            for k in range(2, len(parts)):
                package = ".".join(parts[:k])
                if package in known and not (name + ".").startswith(package + "."):
                    out.append((package, node.lineno))
    return out


@pytest.fixture(scope="module")
def graph():
    layers = layer_table(DOC.read_text())
    known = modules()
    where = {name: layer_of(path, layers) for name, path in known.items()}
    edges = {name: imports(name, path, known) for name, path in known.items()}
    return layers, known, where, edges


def test_the_layer_table_is_read_from_the_docs():
    """issue 23 item 6: the block parses into the stated layers, top first, each path an
    existing file or folder, none listed twice."""
    layers = layer_table(DOC.read_text())
    assert layers[0] == ["cli/granchain_cli/"]
    assert layers[1] == ["granchain/__init__.py", "granchain/api.py"]  # issue 24 item 6
    assert layers[-1] == ["granchain/core/"]
    paths = [p for items in layers for p in items]
    assert len(paths) == len(set(paths))
    assert [p for p in paths if not (ROOT / p).exists()] == []


def test_every_module_has_a_layer(graph):
    """issue 23 item 6: a module no line of the table covers fails, named."""
    _, _, where, _ = graph
    assert [name for name, layer in where.items() if layer is None] == []


def test_no_import_from_a_lower_layer_to_a_higher_one(graph):
    """issue 23 item 6: every import, lazy or under TYPE_CHECKING, points to the importer's
    layer or one below; a violation names both modules, the line and both layers."""
    layers, known, where, edges = graph
    bad = []
    for name, targets in edges.items():
        for target, line in targets:
            if where[target] is not None and where[name] is not None \
                    and where[target] < where[name]:
                bad.append(f"{name} (layer of {layers[where[name]][0]}) imports {target} "
                           f"(layer of {layers[where[target]][0]}, higher) at "
                           f"{known[name].relative_to(ROOT)}:{line}")
    assert bad == []


def cycles(edges: dict[str, list[tuple[str, int]]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w, _ in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycle(graph):
    """issue 23 item 6: no two modules import each other, directly or through others (also
    within a layer); a cycle is named with the imports that close it."""
    _, known, _, edges = graph
    found = []
    for comp in cycles(edges):
        inner = sorted({f"{a} -> {b} ({known[a].relative_to(ROOT)}:{line})"
                        for a in comp for b, line in edges[a] if b in comp})
        found.append("; ".join(inner))
    assert found == []


def test_the_checks_catch_what_they_should(tmp_path):
    """issue 23 item 6: the parser sees a lazy import, a TYPE_CHECKING one, a relative one
    and the package an import passes through; the cycle finder finds a two-module loop."""
    source = ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
              "    from granchain.store import Store\n"
              "def f():\n    from granchain.models.registry import LEVELS\n"
              "from . import units\n")
    known = {"granchain.store": Path("store.py"), "granchain.models": Path("__init__.py"),
             "granchain.models.registry": Path("registry.py"),
             "granchain.units": Path("units.py"), "granchain.scene": Path("scene.py")}
    probe = tmp_path / "scene.py"
    probe.write_text(source)
    found = sorted(imports("granchain.scene", probe, known))
    assert found == [("granchain.models", 5), ("granchain.models.registry", 5),
                     ("granchain.store", 3), ("granchain.units", 6)]
    assert cycles({"a": [("b", 1)], "b": [("a", 2)], "c": [("a", 3)]}) == [["a", "b"]]
