"""Uncertainty ensembles: the ``uncertainty:`` section, its unit-cube samples and their draws.

A section (docs/uncertainty.md)::

    uncertainty:
      samples: 16              # per scene
      sampling: sobol          # sobol | lhs | random (scipy.stats.qmc; sobol: a power of 2)
      seed: 1                  # the same seed gives the same draws, so the same run ids
      inputs:
        striker.drop_height: {normal: [nominal, 0.5 mm]}
        striker.masses: {normal: [nominal, 0.05 %]}
        materials.ptfe.youngs_modulus: {lognormal: [nominal, 10 %]}
        contact.friction.steel_guide: {uniform: [0.03, 0.05]}
        offsets: {truncnormal: [nominal, 0.5 mm, -1 mm, 1 mm]}

is read once, here, into an ``Uncertainty`` in SI: each input's distribution with its
parameters either absolute (a quantity with a unit of the key's kind), ``nominal`` (the
scene's own value of the key) or relative (``"x %"``: an sd of the mean, a bound of the
nominal value, nominal (1 + x/100)). Sample k of every scene is the unit-cube row u_k (the
same row for every scene: common random numbers), and each input's value is its
distribution's inverse CDF at its coordinate of u_k. An uncertain offset applies to curved
scenes only, its distribution truncated at zero (conditioned on a positive offset, so it
stays a monotone map of u_k). An input of a per-bead key given ``per_bead: true`` has one
column of u_k per bead (``beads.radius[1]`` ... ``[N]``, beads counted from the striker end),
each bead drawn on its own about its own nominal value (a disordered chain); without it one
draw is every bead's.
"""

from __future__ import annotations

import functools
import math
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats
from scipy.stats import qmc

from granchain import keys
from granchain.scene import Field
from granchain.schema import SCHEMA, ConfigError, Origins, shown
from granchain.units import DIMENSIONS, UnitError, a_kind, excerpt, format_si, to_si

SAMPLINGS = ("sobol", "lhs", "random")
# distribution -> its parameters, as a message names them
DISTRIBUTIONS: dict[str, tuple[str, ...]] = {
    "normal": ("mean", "sd"),
    "uniform": ("lo", "hi"),
    "lognormal": ("median", "sd of ln"),
    "truncnormal": ("mean", "sd", "lo", "hi"),
}
GRAMMAR = ("one of {normal: [mean, sd]} | {uniform: [lo, hi]} | {lognormal: [median, "
           "sd of ln]} | {truncnormal: [mean, sd, lo, hi]}")
OFFSET_KEY = "offsets"  # drawn for curved scenes only, truncated at zero
MAX_SAMPLES = 1_000_000
# u at the edge of the cube would map to an infinite draw of an unbounded distribution
CUBE_EPS = 1e-12
_PERCENT = re.compile(r"\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*%\s*")
# the continuous kinds an input may have (not an integer, a choice or a store size)
CONTINUOUS = tuple(k for k in DIMENSIONS if k != "information")


@dataclass(frozen=True)
class Param:
    """One parameter of a distribution: absolute (SI), the nominal value, or relative."""

    si: float | None = None
    nominal: bool = False
    relative: float | None = None  # a fraction: "0.5 %" -> 0.005

    def value(self, nominal: float, of: float | None = None) -> float:
        """SI: a relative parameter is a fraction of ``of`` (an sd: of the mean) or, as a
        bound, the nominal value moved by it."""
        if self.nominal:
            return nominal
        if self.relative is not None:
            return abs(of) * self.relative if of is not None else nominal * (1 + self.relative)
        return float(self.si)


@dataclass(frozen=True)
class Input:
    """One uncertain key: its distribution and parameters, the Field it sets (kind, check)."""

    key: str
    field: Field
    distribution: str
    params: tuple[Param, ...]
    typed: Any  # the distribution as written, for messages
    per_bead: bool = False  # each bead drawn on its own: one unit-cube column per bead
    beads: int = 1  # its columns: beads.count with per_bead, else 1

    @property
    def where(self) -> str:
        return f"uncertainty.inputs.{self.key}"

    @property
    def columns(self) -> tuple[str, ...]:
        """The names of its unit-cube columns: the key, or beads.radius[1] ... [N]."""
        if not self.per_bead:
            return (self.key,)
        return tuple(f"{self.key}[{k}]" for k in range(1, self.beads + 1))

    def frozen(self, nominal: float):
        """The scipy distribution of this input for a scene whose value of the key is
        ``nominal`` (and its bounds), made once per nominal: freezing one costs about 1 ms
        and a per_bead ensemble draws beads x samples values."""
        return _frozen(self.distribution, self.params, nominal)

    def check_parameters(self, nominal: float, source: str) -> None:
        """Refuse parameters that define no distribution for this nominal value."""
        p = self.params
        if self.distribution == "uniform":
            lo, hi = p[0].value(nominal), p[1].value(nominal)
            if not lo < hi:
                raise self.error(source, "[lo, hi] with lo < hi", self.typed,
                                 f" ({self.si(lo)} and {self.si(hi)} for a nominal "
                                 f"{self.si(nominal)})")
            return
        centre = p[0].value(nominal)
        spread = p[1].value(nominal, of=centre)
        what = DISTRIBUTIONS[self.distribution]
        if not spread > 0:
            raise self.error(source, f"a positive {what[1]}", self.typed)
        if self.distribution == "lognormal" and not centre > 0:
            raise self.error(source, "a positive median", self.typed)
        if self.distribution == "truncnormal":
            lo, hi = p[2].value(nominal), p[3].value(nominal)
            if not (lo < hi and lo <= centre <= hi):
                raise self.error(source, "[mean, sd, lo, hi] with lo <= mean <= hi, lo < hi",
                                 self.typed,
                                 f" ({self.si(lo)}, {self.si(centre)}, {self.si(hi)} for a "
                                 f"nominal {self.si(nominal)};"
                                 " a bound in 'x %' is relative to the nominal value)")

    def si(self, value: float) -> str:
        return format_si(value, self.field.kind)

    def error(self, source: str, expected: str, got: Any, note: str = "") -> ConfigError:
        return ConfigError(f"{source}: {excerpt(self.where, 80)}: expected {expected}, got "
                           f"{shown(got)}{note}")

    def draw(self, u: float, centre: float, source: str, sample: int) -> float:
        """The SI value at coordinate ``u`` about the nominal ``centre``, checked as the
        key's own check would check it."""
        self.check_parameters(centre, source)
        value = float(f"{float(self.ppf(np.array([u]), centre)[0]):.15g}")
        expected = self.field.check(value) if self.field.check is not None else None
        if expected is not None or not math.isfinite(value):
            raise self.error(source, f"a distribution whose draws are each "
                             f"{expected or 'finite'}", self.typed,
                             f" (sample {sample} draws {self.si(value)} for a nominal "
                             f"{self.si(centre)}; a truncnormal keeps draws within its bounds)")
        return value

    def ppf(self, u: np.ndarray, nominal: float, curved: bool = True) -> np.ndarray:
        """The draws at unit-cube coordinates ``u`` for a scene whose value is ``nominal``
        (an offset: truncated at zero)."""
        dist, _ = self.frozen(nominal)
        u = np.clip(np.asarray(u, dtype=float), CUBE_EPS, 1.0 - CUBE_EPS)
        if self.key == OFFSET_KEY:
            below = float(dist.cdf(0.0))
            u = below + u * (1.0 - below)
        return np.asarray(dist.ppf(u), dtype=float)


@functools.lru_cache(maxsize=4096)
def _frozen(distribution: str, p: tuple[Param, ...], nominal: float):
    """``Input.frozen``, cached by the distribution, its parameters and the nominal."""
    if distribution == "uniform":
        lo, hi = p[0].value(nominal), p[1].value(nominal)
        return stats.uniform(loc=lo, scale=hi - lo), (lo, hi)
    centre = p[0].value(nominal)
    spread = p[1].value(nominal, of=centre)
    if distribution == "normal":
        return stats.norm(loc=centre, scale=spread), None
    if distribution == "lognormal":
        return stats.lognorm(s=spread, scale=centre), None
    lo, hi = p[2].value(nominal), p[3].value(nominal)
    return stats.truncnorm((lo - centre) / spread, (hi - centre) / spread, loc=centre,
                           scale=spread), (lo, hi)


@dataclass(frozen=True)
class Uncertainty:
    """A validated ``uncertainty:`` section, in SI."""

    samples: int
    sampling: str
    seed: int
    inputs: tuple[Input, ...]

    @property
    def keys(self) -> tuple[str, ...]:
        """The unit cube's columns, in order: each input's key, or a per_bead input's
        ``key[k]`` for beads k = 1..N (the names of the draws and of Sobol' indices)."""
        return tuple(c for i in self.inputs for c in i.columns)

    @property
    def dimensions(self) -> int:
        """The unit cube's columns (Saltelli's D)."""
        return len(self.keys)

    def unit_cube(self) -> np.ndarray:
        """(samples, columns) rows u_k in (0, 1): the same for every scene of the config."""
        return unit_cube(self.samples, self.dimensions, self.sampling, self.seed)

    def draws(self, u_row: Sequence[float], nominal: Callable[[str], Any], curved: bool,
              source: str = "<config>", sample: int = 0) -> tuple[tuple[str, float], ...]:
        """(column, SI value) of every input the scene takes at row ``u_row`` (an offset:
        curved scenes only), each value checked as the key's own check would check it. A
        per_bead input's nominal is one value or one per bead; it gives one draw per bead
        (``beads.radius[k]``) from its own column."""
        if len(u_row) != self.dimensions:
            raise ValueError(f"a row of {self.dimensions} columns expected, got {len(u_row)}")
        out = []
        at = 0
        for inp in self.inputs:
            us, at = u_row[at:at + inp.beads], at + inp.beads
            if inp.key == OFFSET_KEY and not curved:
                continue
            centres = nominal(inp.key)
            if not isinstance(centres, (tuple, list)):
                centres = (centres,) * inp.beads
            for column, u, centre in zip(inp.columns, us, centres, strict=True):
                out.append((column, inp.draw(u, float(centre), source, sample)))
        return tuple(out)


def unit_cube(samples: int, dimensions: int, sampling: str, seed: int) -> np.ndarray:
    """``samples`` points of the unit cube of ``dimensions``: scrambled Sobol' (seeded),
    a Latin hypercube (seeded) or independent uniforms (numpy's default generator)."""
    if dimensions == 0:
        return np.zeros((samples, 0))
    if sampling == "sobol":
        engine = qmc.Sobol(d=dimensions, scramble=True, seed=seed)
        m = int(round(math.log2(samples)))
        if 2**m == samples:
            return engine.random_base2(m)
        with warnings.catch_warnings():  # refused at load; kept for direct callers
            warnings.simplefilter("ignore")
            return engine.random(samples)
    if sampling == "lhs":
        return qmc.LatinHypercube(d=dimensions, seed=seed).random(samples)
    return np.random.default_rng(seed).random((samples, dimensions))


# --- reading the section ------------------------------------------------------------------


def input_field(key: str, materials: Sequence[str] = ()) -> Field | None:
    """The Field of dotted config ``key`` (a role of a per-role key: ``contact.alpha_n.
    steel_guide``; a material property: ``materials.<name>.<property>``), or None."""
    path = keys.resolve(key, indexed=False)
    if path is None or path.material is not None and materials and \
            path.material not in materials:
        return None
    return path.field


FieldOf = Callable[[str, str], Field]  # (name for messages, dotted key) -> its Field


def parse_uncertainty(raw: Any, origins: Origins | str = "<config>",
                      materials: Sequence[str] = (), field_of: FieldOf | None = None,
                      saltelli: bool = False, bead_count: int = 1) -> Uncertainty:
    """The ``uncertainty:`` section ``raw`` validated into SI. Errors are one line naming
    the file (or --set) and ``uncertainty.<key>``. ``field_of``: the config's own lookup of
    a key's Field (its errors name the key); ``saltelli``: a sensitivity section gives the
    rows, so samples and sampling are not the section's to give; ``bead_count``: the
    chain's beads.count, a per_bead input's columns."""
    origins = origins if isinstance(origins, Origins) else Origins(origins)

    def fail(key: str, expected: str, got: Any) -> ConfigError:
        return ConfigError(f"{origins.of(key)}: {excerpt(key, 80)}: expected {expected}, got "
                           f"{shown(got)}")

    if not isinstance(raw, Mapping):
        raise fail("uncertainty", "a mapping with samples, sampling, seed and inputs", raw)
    known = ("samples", "sampling", "seed", "inputs")
    for k in raw:
        if k not in known:
            raise ConfigError(f"{origins.of(f'uncertainty.{k}')}: "
                              f"{excerpt(f'uncertainty.{k}', 80)}: unknown key (expected "
                              f"{', '.join(known)})")
    if saltelli:
        for k in ("samples", "sampling"):
            if k in raw:
                raise ConfigError(f"{origins.of(f'uncertainty.{k}')}: uncertainty.{k}: not "
                                  "used with a sensitivity section (Saltelli's design gives "
                                  "the rows: set sensitivity.samples, its N)")
        raw = {**raw, "samples": 1, "sampling": "lhs"}
    sampling = raw.get("sampling", "sobol")
    if sampling not in SAMPLINGS:
        raise fail("uncertainty.sampling", "one of " + " | ".join(SAMPLINGS), sampling)
    samples = raw.get("samples")
    if isinstance(samples, bool) or not isinstance(samples, int) or not \
            1 <= samples <= MAX_SAMPLES:
        raise fail("uncertainty.samples", f"an integer of samples per scene, 1 to "
                   f"{MAX_SAMPLES}", samples)
    if sampling == "sobol":
        check_power_of_two(samples, "uncertainty.samples", origins,
                           "with sampling: sobol (scrambled Sobol' points are balanced in "
                           "powers of 2 only; or sampling: lhs)")
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise fail("uncertainty.seed", "a non-negative integer", seed)
    inputs_raw = raw.get("inputs")
    if not isinstance(inputs_raw, Mapping) or not inputs_raw:
        raise fail("uncertainty.inputs", "a mapping of dotted config keys to distributions",
                   inputs_raw)
    # columns of the unit cube in the keys' sorted order, not the mapping's: a stored config
    # (JSON with sorted keys) then draws exactly what the config drew
    inputs = tuple(_read_input(str(key), inputs_raw[key], origins, materials, field_of,
                               bead_count) for key in sorted(inputs_raw, key=str))
    return Uncertainty(samples=samples, sampling=sampling, seed=seed, inputs=inputs)


def check_power_of_two(n: int, key: str, origins: Origins, why: str) -> None:
    if n & (n - 1) == 0:
        return
    lower = 2 ** int(math.floor(math.log2(n)))
    raise ConfigError(f"{origins.of(key)}: {key}: expected a power of 2 {why}, got {n} "
                      f"(nearest: {lower} or {2 * lower})")


def per_bead_inputs() -> tuple[str, ...]:
    """The per-bead keys an input may draw bead by bead (``per_bead: true``)."""
    return tuple(k for k in keys.PER_BEAD if keys.resolve(k).kind in CONTINUOUS)


def _read_input(key: str, value: Any, origins: Origins, materials: Sequence[str],
                field_of: FieldOf | None, bead_count: int = 1) -> Input:
    where = f"uncertainty.inputs.{key}"
    source = origins.of(where)
    if field_of is not None and key not in ("striker.mass", "offset"):
        spec = field_of(where, key)  # the config's own lookup: its one-line error
    else:
        spec = input_field(key, materials)
    if spec is None:
        from granchain.schema import KNOWN_KEYS, _suggest

        hint = _suggest(key, KNOWN_KEYS) if key not in ("striker.mass", "offset") else (
            f" (did you mean {'striker.masses' if key == 'striker.mass' else 'offsets'!r}?)")
        raise ConfigError(f"{source}: {excerpt(where, 80)}: unknown key{hint}")
    if spec.kind not in CONTINUOUS:
        raise ConfigError(f"{source}: {excerpt(where, 80)}: expected a key of a continuous "
                          f"quantity (a length, mass, modulus, ratio ...), got a key of kind "
                          f"{spec.kind}")
    per_bead = value.get("per_bead", False) if isinstance(value, Mapping) else False
    if per_bead is not False:
        if not isinstance(per_bead, bool):
            raise ConfigError(f"{source}: {excerpt(where, 80)}.per_bead: expected true or "
                              f"false, got {shown(per_bead)}")
        if key not in per_bead_inputs():
            raise ConfigError(f"{source}: {excerpt(where, 80)}: expected per_bead on a "
                              f"per-bead key ({', '.join(per_bead_inputs())}), got per_bead: "
                              f"true on {excerpt(key, 80)}, a key of one value")
    dist = {k: v for k, v in value.items() if k != "per_bead"} \
        if isinstance(value, Mapping) else value
    if not isinstance(dist, Mapping) or len(dist) != 1:
        raise ConfigError(f"{source}: {excerpt(where, 80)}: expected {GRAMMAR}"
                          f"{' (and per_bead: true | false)' * isinstance(value, Mapping)}, got "
                          f"{shown(value)}")
    (name, params), = dist.items()
    if name not in DISTRIBUTIONS:
        raise ConfigError(f"{source}: {excerpt(where, 80)}: expected {GRAMMAR}, got "
                          f"{shown(value)}")
    names = DISTRIBUTIONS[name]
    if not isinstance(params, list) or len(params) != len(names):
        raise ConfigError(f"{source}: {excerpt(where, 80)}: expected {name}: "
                          f"[{', '.join(names)}], got {shown(value)}")
    read = []
    for role, p in zip(names, params, strict=True):
        is_spread = role in ("sd", "sd of ln")
        kind = "dimensionless" if role == "sd of ln" else spec.kind
        read.append(_read_param(p, kind, is_spread, role == "sd of ln", f"{where} ({role})",
                                source, value))
    return Input(key=key, field=spec, distribution=name, params=tuple(read), typed=value,
                 per_bead=per_bead, beads=bead_count if per_bead else 1)


def _read_param(p: Any, kind: str, spread: bool, log_spread: bool, where: str, source: str,
                typed: Any) -> Param:
    """``nominal`` (not a spread), "x %" (a spread: of the mean; a bound: of the nominal,
    signed), or a quantity of ``kind``."""
    if p == "nominal":
        if spread:
            raise ConfigError(f"{source}: {where}: expected a spread (a quantity or 'x %'), "
                              f"got {shown(p)}")
        return Param(nominal=True)
    if isinstance(p, str) and (m := _PERCENT.fullmatch(p)):
        fraction = float(m.group(1)) / 100.0
        if log_spread:
            return Param(si=fraction)  # sd of ln: 10 % is 0.1
        return Param(relative=fraction)
    try:
        return Param(si=to_si(p, kind))
    except UnitError as exc:
        expected = ("a number or 'x %'" if kind == "dimensionless"
                    else f"{a_kind(kind)}, 'x %' or nominal")
        raise ConfigError(f"{source}: {where}: expected {expected} ({exc}), got "
                          f"{shown(p)} in {shown(typed)}") from None


# --- the study's points times the samples (granchain.study.Points) ------------------------


class BaseOrigins(Origins):
    """Origins read from a study base (the config file, or the --set that gave a key)."""

    def __init__(self, base: Any) -> None:
        super().__init__(base.source)
        self.base = base

    def of(self, key: str) -> str:
        return self.base.origin(key)


def sample_point(uq: Uncertainty, u_row: Sequence[float], k: int, point: Any,
                 nominal: Mapping[str, float], base: Any) -> Any:
    """Sample ``k`` (unit-cube row ``u_row``) of the matrix point ``point`` whose nominal
    values are ``nominal`` (``point_nominals``): the point with its draws (an offset: curved
    points only)."""
    draws = dict(uq.draws(u_row, nominal.__getitem__, point.offset > 0,
                          base.origin("uncertainty.inputs"), k))
    # a per_bead input's draws (beads.radius[k]) set its key's list of beads 1..N
    overrides = {inp.key: [draws[c] for c in inp.columns] if inp.per_bead else draws[inp.key]
                 for inp in uq.inputs if inp.columns[0] in draws}
    return point.with_draws(draws, k, overrides)


def point_nominals(uq: Uncertainty, point: Any, base: Any) -> dict[str, Any]:
    """SI nominal of each uncertain key at ``point``: offsets and striker.masses the point's
    own, any other key the resolved value of its scene (no input is a matrix axis:
    granchain.study refuses that); a per_bead input's a float per bead where they differ. A
    per-role key whose roles differ is refused (draw one role), and so is a per-bead key
    whose beads differ without per_bead (one draw for every bead would erase the pattern)."""
    own = point.values()
    out = {}
    for inp in uq.inputs:
        value = own[inp.key] if inp.key in own else base.nominal(point, inp.key)
        if isinstance(value, Mapping):
            roles = " or ".join(f"{inp.key}.{r}" for r in value)
            raise ConfigError(f"{base.origin(inp.where)}: {inp.where}: expected a key of one "
                              f"value, got a key whose roles differ ({shown(value)}): draw "
                              f"{roles}")
        if isinstance(value, list):  # a per-bead key whose beads differ
            if not inp.per_bead:
                raise ConfigError(f"{base.origin(inp.where)}: {inp.where}: expected a key of "
                                  f"one value, got a per-bead key whose beads differ "
                                  f"({shown(value)}): draw each bead about its own value "
                                  "(per_bead: true)")
            out[inp.key] = tuple(float(v) for v in value)
            continue
        out[inp.key] = float(value)
    return out


def nominal_point(raw: Mapping, config: Any, i: int) -> tuple[float, float]:
    """The nominal offset and striker mass (SI) of scene ``i`` of a study config built from
    ``raw`` (a drawn offset or mass: the config's value it was drawn about)."""
    point = config.study.points[i]
    offsets = raw.get("offsets", SCHEMA["offsets"].default)
    masses = (raw.get("striker") or {}).get("masses", SCHEMA["striker"]["masses"].default)
    offsets = offsets if isinstance(offsets, list) else [offsets]
    masses = masses if isinstance(masses, list) else [masses]
    return (to_si(offsets[point.offset_index], "length"),
            to_si(masses[point.mass_index], "mass"))


def stored_configs(attrs: Mapping[str, Mapping]) -> list[dict]:
    """The distinct configs (raw mappings, from the ``config`` attribute) that ``attrs``'
    runs (run id -> attributes) were swept from, in the order first met."""
    import json

    seen: dict[str, dict] = {}
    for a in attrs.values():
        text = a.get("config")
        if not text or text in seen:
            continue
        raw = json.loads(text) if isinstance(text, (str, bytes)) else dict(text)
        if isinstance(raw, dict):
            seen[text] = raw
    return list(seen.values())
