"""Compiled kernels cannot go stale: the cache is keyed by every core source file.

numba's own ``cache=True`` keys a kernel by its defining file only, so editing a helper in
another file (here ``contact.hertz_energy``, inlined into ``chain1d.chain1d_energy``) used to
leave the old machine code in use. Each check runs in a fresh interpreter on a copy of the
package, as a user upgrading granchain or a developer editing core/ would.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import granchain

PACKAGE = Path(granchain.__file__).resolve().parent

PROBE = """
import json
import numpy as np
from granchain.core import KERNEL_SOURCE_HASH, kernel_cache_dir
from granchain.core.chain1d import chain1d_energy
out = np.zeros(3)
# two beads 1 um into contact with each other, nothing else: the contact energy (2/5) A d^2.5
chain1d_energy(np.array([1.0, 0.0]), np.zeros(2), np.array([1.0 + 1e-6, 0.0]),
               np.array([1e10, 0.0]), np.ones(2), 0.0, out)
print(json.dumps({"contact": out[1], "hash": KERNEL_SOURCE_HASH,
                  "dir": str(kernel_cache_dir()),
                  "hits": sum(chain1d_energy.stats.cache_hits.values())}))
"""


def _copy(tmp_path: Path) -> Path:
    shutil.copytree(PACKAGE, tmp_path / "granchain",
                    ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path / "granchain" / "core" / "contact.py"


def _probe(tmp_path: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("GRANCHAIN_CACHE_DIR",
                                                            "NUMBA_CACHE_DIR")}
    env["PYTHONPATH"] = str(tmp_path)
    r = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                       env=env, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_editing_a_helper_in_another_file_recompiles_the_kernel(tmp_path):
    contact = _copy(tmp_path)
    first = _probe(tmp_path)
    assert first["dir"].startswith(str(tmp_path))  # the copy's cache, not the project's
    delta = (1.0 + 1e-6) - 1.0
    assert abs(first["contact"] - 0.4 * 1e10 * delta**2.5) < 1e-12 * first["contact"]
    again = _probe(tmp_path)
    assert again["hits"] > 0 and again["contact"] == first["contact"]  # reused

    text = contact.read_text()
    edited = text.replace("return 0.4 * a_coef * delta * delta * math.sqrt(delta)",
                          "return 0.8 * a_coef * delta * delta * math.sqrt(delta)")
    assert edited != text
    contact.write_text(edited)
    changed = _probe(tmp_path)
    assert changed["hash"] != first["hash"]
    assert changed["hits"] == 0
    assert abs(changed["contact"] / first["contact"] - 2.0) < 1e-12
    assert not Path(first["dir"]).exists()  # the stale cache was removed

    contact.write_text(text)  # back to the original source: its key again, compiled afresh
    restored = _probe(tmp_path)
    assert restored["hash"] == first["hash"] and restored["contact"] == first["contact"]


def test_every_kernel_lives_in_core():
    """The hash covers granchain/core/ only, so a kernel elsewhere could go stale."""
    outside = [p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*.py")
               if "core" not in p.relative_to(PACKAGE).parts
               and re.search(r"^\s*@(numba\.)?(njit|jit|vectorize|guvectorize)\b",
                             p.read_text(), re.M)]
    assert outside == []


def test_no_kernel_takes_a_fastmath_flag_but_the_allowed_ones():
    """issue 25 item 3: a fastmath flag lets LLVM fuse or reorder what it finds fit, and
    that can depend on how the code was compiled: with "contract" on dem3d-fe's kernels a
    run's floats differed between a process that compiled its kernel and one that loaded it
    from the cache (docs/performance.md, "Reproducible floats: no FMA contraction"). So no
    kernel of granchain.core takes one, but core.FASTMATH_ALLOWED's (a sum of energies)."""
    import importlib
    import pkgutil

    import granchain.core as core

    for info in pkgutil.iter_modules(core.__path__):
        importlib.import_module(f"granchain.core.{info.name}")
    flags = {name: d.targetoptions.get("fastmath") for name, d in core.dispatchers().items()}
    assert len(flags) > 100  # every kernel and helper seen
    taking = {name: set(f) if not isinstance(f, bool) else f for name, f in flags.items() if f}
    assert taking == core.FASTMATH_ALLOWED
