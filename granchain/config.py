"""YAML configs -> validated, SI, typed scenes; ``--set`` overrides; matrix expansion.

Everything a user can write is declared once in ``SCHEMA`` with its kind, its
default (the paper's experiment, MODEL.md section 1) and its check. A config is
checked once, here; a failure raises ``ConfigError`` whose one-line message
names the file, the key, what was expected and what was given.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import itertools
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from granchain import geometry
from granchain.errors import GranchainError
from granchain.models import registry
from granchain.scene import (
    Analysis,
    Beads,
    Contact,
    Guides,
    Material,
    Scene,
    Solver,
    Striker,
    auto_guide_elements,
)
from granchain.units import UnitError, to_si


class ConfigError(GranchainError, ValueError):
    """Invalid user input; its message names the file, the key, what was expected and given."""


# --- schema ------------------------------------------------------------------------------------

Check = Callable[[Any], str | None]  # returns what was expected when the value fails


def positive(v: float) -> str | None:
    return None if v > 0 else "a positive value"


def nonnegative(v: float) -> str | None:
    return None if v >= 0 else "a value >= 0"


def poisson(v: float) -> str | None:
    return None if -1.0 < v < 0.5 else "a Poisson ratio in (-1, 0.5)"


def unit_interval(v: float) -> str | None:
    return None if 0.0 < v < 1.0 else "a fraction in (0, 1)"


@dataclass(frozen=True)
class Field:
    kind: str  # a units.DIMENSIONS kind, or int | str | bool | choice | dofs
    default: Any = None
    check: Check | None = None
    choices: tuple[str, ...] = ()
    many: bool = False  # a list: expands the run matrix
    auto: bool = False  # the string "auto" is allowed (resolved to None)
    optional: bool = False  # null is allowed


DOFS = ("axial", "lateral", "rotation")

MATERIAL_SCHEMA: dict[str, Field] = {
    "youngs_modulus": Field("pressure", check=positive),
    "poisson_ratio": Field("dimensionless", check=poisson),
    "density": Field("density", check=positive),
}

DEFAULT_MATERIALS = {
    "steel_440c": {"youngs_modulus": 200e9, "poisson_ratio": 0.28, "density": 7800.0},
    "ptfe": {"youngs_modulus": 0.46e9, "poisson_ratio": 0.46, "density": 4302.0},
}

PAPER_STRIKER_MASSES_G = (14.1, 21.2, 28.2, 35.3, 42.3, 49.4, 56.5, 113, 226, 339, 452, 565, 678)

SCHEMA: dict[str, Any] = {
    "name": Field("str", default="granchain"),
    "offsets": Field("length", default=[0.0], check=nonnegative, many=True),
    "gravity": Field("acceleration", default=9.81, check=nonnegative),
    "beads": {
        "count": Field("int", default=21, check=lambda n: None if n >= 1 else "at least 1 bead"),
        "radius": Field("length", default=9.53e-3, check=positive),
        "mass": Field("mass", default=28.2e-3, check=positive),
        "material": Field("str", default="steel_440c"),
    },
    "striker": {
        "masses": Field("mass", default=[m * 1e-3 for m in PAPER_STRIKER_MASSES_G],
                        check=positive, many=True),
        "diameter": Field("length", default=19.1e-3, check=positive),
        "drop_height": Field("length", default=1e-2, check=positive),
        "impact_velocity": Field("speed", default="auto", check=positive, auto=True),
        "material": Field("str", default="steel_440c"),
    },
    "sensor": {"material": Field("str", default="steel_440c")},
    "guides": {
        "material": Field("str", default="ptfe"),
        "radius": Field("length", default=6.35e-3, check=positive),
        "wall": Field("length", default=0.0, check=nonnegative),
        "elements": Field("int", default="auto", check=lambda n: None if n >= 2 else "at least 2",
                          auto=True),  # auto: scene.auto_guide_elements (60 for 21 beads)
        "shape": Field("choice", default="sine", choices=("sine", "arc", "clamped")),
        "clearance": Field("length", default=0.0, check=nonnegative),
        "rigid": Field("bool", default=False),
        "mass_matrix": Field("choice", default="lumped", choices=("lumped", "consistent")),
        "rayleigh_alpha": Field("frequency", default=0.0, check=nonnegative),
        "rayleigh_beta": Field("time", default=0.0, check=nonnegative),
        "bottom_fixed": Field("dofs", default=list(DOFS)),
        "top_fixed": Field("dofs", default=["lateral"]),
    },
    "contact": {
        "alpha_n": Field("dimensionless", default=0.01, check=nonnegative),
        "alpha_t_ratio": Field("dimensionless", default=10.0, check=nonnegative),
        "friction": {
            "steel_steel": Field("dimensionless", default=0.099, check=nonnegative),
            "steel_guide": Field("dimensionless", default=0.04, check=nonnegative),
        },
        "sphere_cylinder_lambda": Field("dimensionless", default=0.656, check=positive),
        "tangential": Field("choice", default="incremental", choices=("incremental", "total")),
    },
    "solver": {
        "model": Field("choice", default="auto", choices=("auto", *registry.LEVELS)),
        "integrator": Field("choice", default="verlet", choices=tuple(registry.INTEGRATORS)),
        "dt": Field("time", default="auto", check=positive, auto=True),
        "dt_safety": Field("dimensionless", default=1.0, check=positive),
        "t_end": Field("time", default="auto", check=positive, auto=True),
        "sample_rate": Field("frequency", default=1e6, check=positive),
        "settle": Field("bool", default=True),
        "rtol": Field("dimensionless", default=1e-8, check=positive),
        "atol": Field("dimensionless", default=1e-12, check=positive),
        "energy_tolerance": Field("dimensionless", default=0.05, check=positive),
        "max_wall_time": Field("time", default=None, check=positive, optional=True),
        "slow_sample_rate": Field("frequency", default=20e3, check=positive),
        "guide_periods": Field("dimensionless", default=1.0, check=nonnegative),
        "max_steps": Field("int", default=500_000_000,
                           check=lambda n: None if n >= 1 else "at least 1"),
    },
    "analysis": {
        "window": Field("time", default=1.2e-3, check=positive),
        "arrival_at": Field("time", default=0.45e-3, check=nonnegative),
        "arrival_fraction": Field("dimensionless", default=0.05, check=unit_interval),
        "preload": Field("choice", default="keep", choices=("keep", "subtract")),
        "replicas": Field("int", default=0,
                          check=lambda n: None if n >= 0 else "zero or more"),
        "replica_perturbation": Field("dimensionless", default=1e-9, check=positive),
    },
}


def _leaf_keys(schema: Mapping[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k, v in schema.items():
        key = f"{prefix}{k}"
        out.extend(_leaf_keys(v, key + ".") if isinstance(v, dict) else [key])
    return out


KNOWN_KEYS = _leaf_keys(SCHEMA) + [f"materials.<name>.{k}" for k in MATERIAL_SCHEMA]


# --- loading -----------------------------------------------------------------------------------


def _fail(source: str, key: str, expected: str, got: Any) -> ConfigError:
    return ConfigError(f"{source}: {key}: expected {expected}, got {got!r}")


def read_yaml(path: str | Path) -> dict:
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: config file not found")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(f"{p}: not valid YAML{where}: {problem}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a text file") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise _fail(str(p), "<top level>", "a mapping of keys", type(data).__name__)
    return data


def apply_overrides(raw: dict, overrides: Iterable[str], source: str = "--set") -> dict:
    """Apply ``KEY=VALUE`` strings (dotted KEY, VALUE parsed as YAML) to a copy of ``raw``."""
    out = copy.deepcopy(raw)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"{source}: expected KEY=VALUE, got {item!r}")
        key, text = item.split("=", 1)
        key = key.strip()
        if not key or any(not part for part in key.split(".")):
            raise ConfigError(f"{source}: expected a dotted KEY before '=', got {item!r}")
        try:
            value = yaml.safe_load(text) if text.strip() else None
        except yaml.YAMLError:
            value = text
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            nxt = node.get(part)
            if not isinstance(nxt, dict):
                nxt = {}
                node[part] = nxt
            node = nxt
        node[parts[-1]] = value
    return out


def _convert(source: str, key: str, field: Field, value: Any) -> Any:
    if value is None:
        if field.optional:
            return None
        raise _fail(source, key, f"a value ({field.kind})", value)
    if field.auto and value == "auto":
        return None
    if field.many:
        items = value if isinstance(value, list) else [value]
        if not items:
            raise _fail(source, key, f"a non-empty list of {field.kind} values", value)
        single = Field(field.kind, check=field.check, choices=field.choices)
        return [_convert(source, f"{key}[{i}]", single, v) for i, v in enumerate(items)]
    kind = field.kind
    if kind == "str":
        if not isinstance(value, str) or not value:
            raise _fail(source, key, "a non-empty string", value)
        out: Any = value
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(source, key, "an integer", value)
        out = value
    elif kind == "bool":
        if not isinstance(value, bool):
            raise _fail(source, key, "true or false", value)
        out = value
    elif kind == "choice":
        if value not in field.choices:
            raise _fail(source, key, "one of " + " | ".join(field.choices), value)
        out = value
    elif kind == "dofs":
        items = value if isinstance(value, list) else [value]
        bad = [v for v in items if v not in DOFS]
        if bad:
            raise _fail(source, key, "a list drawn from " + ", ".join(DOFS), value)
        return tuple(d for d in DOFS if d in items)
    else:
        try:
            out = to_si(value, kind)
        except UnitError as exc:  # the message names key and value; the cause stays for -v
            raise _fail(source, key, f"a {kind}", value) from exc
    if field.check is not None:
        expected = field.check(out)
        if expected is not None:
            raise _fail(source, key, expected, value)
    return out


def _suggest(key: str, options: Iterable[str]) -> str:
    close = difflib.get_close_matches(key, list(options), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _resolve_tree(source: str, schema: Mapping, raw: Mapping, prefix: str = "") -> dict:
    if not isinstance(raw, Mapping):
        raise _fail(source, prefix.rstrip(".") or "<top level>", "a mapping of keys", raw)
    for k in raw:
        if k not in schema:
            key = f"{prefix}{k}"
            hint = _suggest(key, KNOWN_KEYS) or _suggest(str(k), schema.keys())
            raise ConfigError(f"{source}: {key}: unknown key{hint}")
    out = {}
    for k, spec in schema.items():
        key = f"{prefix}{k}"
        if isinstance(spec, dict):
            out[k] = _resolve_tree(source, spec, raw.get(k, {}) or {}, key + ".")
        else:
            out[k] = _convert(source, key, spec, raw.get(k, spec.default))
    return out


@dataclass(frozen=True)
class SweepConfig:
    """A validated config: its scenes in matrix order, and the raw mapping it came from."""

    name: str
    source: str
    raw: dict
    scenes: tuple[Scene, ...]


def load_config(path: str | Path, overrides: Iterable[str] = ()) -> SweepConfig:
    source = str(path)
    raw = apply_overrides(read_yaml(path), overrides)
    return build_config(raw, source)


def build_config(raw: dict, source: str = "<config>") -> SweepConfig:
    if not isinstance(raw, dict):
        raise _fail(source, "<top level>", "a mapping of keys", raw)
    body = dict(raw)
    materials_raw = body.pop("materials", {}) or {}
    tree = _resolve_tree(source, SCHEMA, body)
    materials = _resolve_materials(source, materials_raw)
    scenes = tuple(_expand(source, tree, materials))
    return SweepConfig(name=tree["name"], source=source, raw=raw, scenes=scenes)


def _resolve_materials(source: str, raw: Any) -> dict[str, Material]:
    if not isinstance(raw, Mapping):
        raise _fail(source, "materials", "a mapping of material names", raw)
    merged: dict[str, dict] = {k: dict(v) for k, v in DEFAULT_MATERIALS.items()}
    for name, props in raw.items():
        if not isinstance(props, Mapping):
            raise _fail(source, f"materials.{name}", "a mapping of material properties", props)
        merged.setdefault(str(name), {}).update(props)
    out = {}
    for name, props in merged.items():
        vals = _resolve_tree(source, MATERIAL_SCHEMA, props, f"materials.{name}.")
        out[name] = Material(name=name, **vals)
    return out


def _material(source: str, key: str, name: str, materials: Mapping[str, Material]) -> Material:
    if name not in materials:
        raise ConfigError(
            f"{source}: {key}: expected a material defined under materials "
            f"({', '.join(sorted(materials))}), got {name!r}{_suggest(name, materials)}"
        )
    return materials[name]


def _check_integrator(source: str, solver: Solver, offsets: list[float], rigid: bool) -> None:
    """The integrator must run on the level each offset's scene runs at (models.registry)."""
    expected = registry.refusal_at_level(solver.integrator, solver.model)
    if expected is not None:
        raise _fail(source, "solver.integrator", expected, solver.integrator)
    for i, delta in enumerate(offsets):
        expected = registry.refusal_for_layout(solver.integrator, delta == 0, rigid)
        if expected is not None:
            raise _fail(source, "solver.integrator",
                        f"{expected}, and offsets[{i}] is {delta * 1e3:g} mm", solver.integrator)


def _expand(source: str, t: dict, materials: Mapping[str, Material]) -> Iterable[Scene]:
    b, s, g, c, sv, an = (t[k] for k in ("beads", "striker", "guides", "contact", "solver",
                                         "analysis"))
    bead_mat = _material(source, "beads.material", b["material"], materials)
    striker_mat = _material(source, "striker.material", s["material"], materials)
    sensor_mat = _material(source, "sensor.material", t["sensor"]["material"], materials)
    guide_mat = _material(source, "guides.material", g["material"], materials)
    beads = Beads(count=b["count"], radius=b["radius"], mass=b["mass"], material=bead_mat)

    v0 = s["impact_velocity"]
    if v0 is None:
        if t["gravity"] <= 0:
            raise _fail(source, "striker.impact_velocity",
                        "a speed (auto = sqrt(2 g h) needs gravity > 0)", "auto")
        v0 = math.sqrt(2 * t["gravity"] * s["drop_height"])
    if g["wall"] >= g["radius"]:
        raise _fail(source, "guides.wall", "a wall thinner than guides.radius", g["wall"])
    g = dict(g, elements=g["elements"] or auto_guide_elements(beads.count))
    guides = Guides(material=guide_mat, **{k: v for k, v in g.items() if k != "material"})
    contact = Contact(
        alpha_n=c["alpha_n"], alpha_t_ratio=c["alpha_t_ratio"],
        mu_steel_steel=c["friction"]["steel_steel"], mu_steel_guide=c["friction"]["steel_guide"],
        sphere_cylinder_lambda=c["sphere_cylinder_lambda"], tangential=c["tangential"],
    )
    solver = Solver(**sv)
    _check_integrator(source, solver, t["offsets"], guides.rigid)
    if an["arrival_at"] >= an["window"]:
        raise _fail(source, "analysis.arrival_at", "a time shorter than analysis.window",
                    an["arrival_at"])
    analysis = Analysis(**an)

    chain_height = 2 * beads.radius * (beads.count - 1)
    for i, delta in enumerate(t["offsets"]):
        # A half sine of N touching beads cannot bow out further than about a third of its
        # height before consecutive chords fold back; refuse long before that.
        if delta > 0.35 * chain_height:
            raise _fail(source, f"offsets[{i}]",
                        f"an offset below {0.35 * chain_height * 1e3:.1f} mm for this chain",
                        f"{delta * 1e3:g} mm")
        reach = beads.radius + guides.radius + guides.clearance  # centre line to guide axis
        if geometry.fold_excess(guides.shape, delta, beads.count, beads.radius, reach) >= 0.0:
            limit = geometry.folding_offset(guides.shape, delta, beads.count, beads.radius,
                                            reach)
            raise _fail(source, f"offsets[{i}]",
                        f"an offset below {limit * 1e3:.3g} mm for this chain (bent further, "
                        f"the {guides.shape} centre line turns tighter than the "
                        f"{reach * 1e3:.3g} mm from it to the guides' axes, and the inner "
                        "guide would fold over itself)", f"{delta * 1e3:g} mm")
    base = []
    for delta, mass in itertools.product(t["offsets"], s["masses"]):
        striker = Striker(mass=mass, diameter=s["diameter"], drop_height=s["drop_height"],
                          impact_velocity=v0, material=striker_mat)
        base.append(Scene(name=t["name"], offset=delta, beads=beads, striker=striker,
                          sensor=sensor_mat, guides=guides, contact=contact,
                          gravity=t["gravity"], solver=solver, analysis=analysis))
    yield from base
    # replicas after the whole matrix: a stopped sweep has every configured scene first
    for k in range(1, analysis.replicas + 1):
        for scene in base:
            v = scene.striker.impact_velocity * (1.0 + k * analysis.replica_perturbation)
            yield scene.replace(striker=dataclasses.replace(scene.striker, impact_velocity=v),
                                replica=k, replica_of=scene.run_id)
