"""YAML configs -> validated, SI, typed scenes; ``--set`` overrides; matrix expansion.

Everything a user can write is declared once, on the scene field it sets
(granchain.scene: ``setting(kind, default, ...)``, the default being the paper's
experiment, docs/model.md section 1); ``SCHEMA`` is derived from those declarations and
the scenes are built from the resolved config field by field, so a new key needs
no code here. A config is checked once, here; a failure raises ``ConfigError``
whose one-line message names the file, the key, what was expected and what was given.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import datetime
import functools
import itertools
import math
import re
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from granchain import geometry, histories, keys, study
from granchain.assembly import (
    NORMAL_LAW,
    assemble,
    effective_modulus,
    hertz_contact_time,
    reduced_mass,
)
from granchain.contact_laws import LAWS, alpha_for_restitution
from granchain.models import base, registry
from granchain.models.base import run_plan
from granchain.models.plan import RunPlan
from granchain.roles import CONTACT_ROLES, ROLE_ALIASES, RoleValues, of_role, role_value
from granchain.scene import (
    DOFS,
    PROBE_PLACES,
    Beads,
    Field,
    Material,
    Probe,
    Scene,
    Solver,
    Unresolvable,
    force_window_end,
    leaves_plane,
    positive,
    sections,
    settings,
)
from granchain.scene import yield_pressure as scene_yield_pressure
from granchain.schema import (
    KNOWN_KEYS,
    MATERIAL_SCHEMA,
    SCHEMA,
    VALUE_EXCERPT,
    ConfigError,
    Default,
    Origins,
    _suggest,
    shown,
)
from granchain.study.axes import refuse_replicas
from granchain.text_files import TextFile, read_text_file
from granchain.units import (
    DIMENSIONS,
    UnitError,
    a_kind,
    excerpt,
    format_si,
    si_text,
    split_quantity,
    to_si,
)

# yield_strength (sources in docs/validity.md): hardened 440C, 0.2 % proof stress 1.9 GPa
# (AK Steel's 440C bulletin, hardened and stress relieved, HRC 57); unfilled PTFE, compressive
# yield about 10 MPa at 23 degC (typical data-sheet value; higher at impact strain rates)
DEFAULT_MATERIALS = {
    "steel_440c": {"youngs_modulus": 200e9, "poisson_ratio": 0.28, "density": 7800.0,
                   "yield_strength": 1.9e9},
    "ptfe": {"youngs_modulus": 0.46e9, "poisson_ratio": 0.46, "density": 4302.0,
             "yield_strength": 10e6},
    # PTFE near room temperature as a constant-loss solid (docs/model.md section 14): typical
    # values, not fitted to any measurement of the paper's tubes (none is at hand). tan delta
    # 0.05-0.15 between 1 Hz and 10 kHz (the crystal transitions at about 19 and 30 degC lie
    # close), so 0.1 +- 0.05; storage modulus 0.4-0.6 GPa, so the paper's 0.46 GPa, taken at
    # 10 Hz (near the guides' first mode) so that the elastic and viscoelastic guides share
    # their first mode; the rest as "ptfe"
    "ptfe_viscoelastic": {"youngs_modulus": 0.46e9, "poisson_ratio": 0.46, "density": 4302.0,
                          "yield_strength": 10e6, "loss_factor": 0.1,
                          "loss_band": [1.0, 1e4], "reference_frequency": 10.0},
}


# --- loading ---------------------------------------------------------------------------------

MAX_CONFIG_BYTES = 1_000_000  # a config file or --set value larger than this is refused
MAX_YAML_NODES = 100_000  # YAML nodes a document may expand to through its aliases
MAX_PRONY_ARMS = 50  # materials.<name>.prony: Maxwell arms at most
MAX_LOSS_DECADES = 12  # materials.<name>.loss_band: decades at most (one fitted arm each)


def _fail(source: str, key: str, expected: str, got: Any) -> ConfigError:
    return ConfigError(f"{source}: {excerpt(key, VALUE_EXCERPT)}: expected {expected}, "
                       f"got {shown(got)}")


class _ConfigLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys (YAML keeps the last one silently)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                    seen[key] = key_node.start_mark.line + 1
                except TypeError:  # an unhashable key: SafeLoader says so below
                    continue
                if first is not None:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {excerpt(str(key), 40)!r} (first on line "
                        f"{first})", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


def _expanded_nodes(node: yaml.Node, memo: dict[int, int]) -> int:
    """Nodes the document holds once every alias is replaced by what it points to."""
    if id(node) in memo:
        return memo[id(node)]
    memo[id(node)] = 1  # a node reached again through itself counts once
    if isinstance(node, yaml.MappingNode):
        n = 1 + sum(_expanded_nodes(k, memo) + _expanded_nodes(v, memo) for k, v in node.value)
    elif isinstance(node, yaml.SequenceNode):
        n = 1 + sum(_expanded_nodes(item, memo) for item in node.value)
    else:
        n = 1
    memo[id(node)] = n
    return n


def parse_yaml(text: str, where: str) -> Any:
    """One YAML document, bounded: at most MAX_CONFIG_BYTES of text and MAX_YAML_NODES nodes
    once its aliases are expanded (a billion-laughs document is refused before it is built),
    no duplicate keys. Errors are ConfigError naming ``where``."""
    if len(text) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{where}: {len(text) / 1e6:.3g} MB of YAML, more than a config can "
                          f"be ({MAX_CONFIG_BYTES / 1e6:g} MB)")
    loader = _ConfigLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        nodes = _expanded_nodes(node, {})
        if nodes > MAX_YAML_NODES:
            raise ConfigError(f"{where}: the YAML expands to {nodes:.3g} nodes through its "
                              f"aliases, more than a config can hold ({MAX_YAML_NODES})")
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(f"{where}: not valid YAML{at}: {excerpt(problem, 120)}") from None
    except RecursionError:
        raise ConfigError(f"{where}: YAML nested too deeply for a config") from None
    finally:
        loader.dispose()


CONFIG_FILE = TextFile("config file", MAX_CONFIG_BYTES, sized_as="config",
                       hint=" (give a YAML file, e.g. configs/paper.yaml)",
                       not_text="not a text file")


def read_yaml(path: str | Path) -> dict:
    p = Path(path)
    data = parse_yaml(read_text_file(p, CONFIG_FILE, ConfigError), str(p))
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise _fail(str(p), "<top level>", "a mapping of keys", data)
    return data


def _apply(raw: dict, overrides: Iterable[str]) -> tuple[dict, dict[str, str]]:
    out = copy.deepcopy(raw)
    origins: dict[str, str] = {}
    for item in overrides:
        where = f"--set {excerpt(item, VALUE_EXCERPT)}"
        if "=" not in item:
            raise ConfigError(f"{where}: expected KEY=VALUE")
        key, text = item.split("=", 1)
        key = key.strip()
        if not key or any(not part for part in key.split(".")):
            raise ConfigError(f"{where}: expected a dotted KEY before '='")
        try:
            value = parse_yaml(text, where) if text.strip() else None
        except ConfigError as exc:
            raise ConfigError(f"{exc} (VALUE is read as YAML: quote a value with ':', '#', "
                              "'[' or '{' in it)") from None
        origins[key] = item
        if key.startswith("matrix.") and isinstance(out.get("matrix", {}), dict | None):
            # the rest is one dotted key of the matrix section, not a nested path
            out["matrix"] = dict(out.get("matrix") or {}) | {key[len("matrix."):]: value}
            continue
        _set_raw(out, key, value)
    return out, origins


def _set_raw(out: dict, key: str, value: Any) -> None:
    """``out`` (a raw config) with the dotted ``key`` set to ``value``; a per-role key's
    scalar becomes a map of its roles where one role is set."""
    node = out
    parts = key.split(".")
    for depth, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if not isinstance(nxt, dict):
            # a scalar per-role key set for one role: the scalar stays every other role's
            roles = _roles_of(parts[:depth + 1])
            nxt = {r: nxt for r in roles} if roles and nxt is not None else {}
            node[part] = nxt
        node = nxt
    node[parts[-1]] = value


def _roles_of(parts: list[str]) -> tuple[str, ...]:
    """The roles of the per-role key at dotted ``parts`` (() for any other key)."""
    path = keys.resolve(".".join(parts), indexed=False)
    return path.field.roles if path is not None else ()


def set_items(overrides: Mapping[str, Any] | Iterable[str] | None) -> list[str]:
    """``--set`` items (KEY=VALUE) from the Python API's ``set``: a mapping {dotted key:
    value}, a string value read as YAML as ``--set`` reads it ("2 ms", "[5, 6]"), any other
    value (a number, list, mapping, bool, None; numpy's too) written as YAML for it; or the
    KEY=VALUE strings themselves."""
    if overrides is None:
        return []
    if isinstance(overrides, str):
        return [overrides]
    if not isinstance(overrides, Mapping):
        return list(overrides)
    items = []
    for key, value in overrides.items():
        if not isinstance(value, str):
            plain = value.tolist() if hasattr(value, "tolist") else value
            try:
                value = yaml.safe_dump(plain, default_flow_style=True, width=10**6,
                                       sort_keys=False).strip().removesuffix("...").strip()
            except yaml.YAMLError:
                raise ConfigError(f"set {key}: expected a number, string, bool, None, list or "
                                  f"mapping, got a {type(plain).__name__}") from None
        items.append(f"{key}={value}")
    return items


def config_of(config: str | Path | Mapping[str, Any] | SweepConfig,
              overrides: Iterable[str] = ()) -> SweepConfig:
    """A config as the Python API takes it: a path (``load_config``), a mapping (a YAML
    file's content, named "<config>" in messages) or a SweepConfig already loaded, with
    ``--set`` overrides applied and checked as ``load_config`` checks them."""
    overrides = list(overrides)
    if isinstance(config, (str, Path)):
        return load_config(config, overrides)
    if isinstance(config, SweepConfig):
        if not overrides:
            return config
        raw, source = config.raw, config.source
    elif isinstance(config, Mapping):
        raw, source = dict(config), "<config>"
    else:
        raise ConfigError(f"config: expected a path, a mapping of keys or a loaded config, "
                          f"got a {type(config).__name__}")
    raw, set_by = _apply(raw, overrides)
    return _build_config(raw, Origins(source, set_by), check=True)[0]


def apply_overrides(raw: dict, overrides: Iterable[str]) -> dict:
    """Apply ``KEY=VALUE`` strings (dotted KEY, VALUE parsed as YAML) to a copy of ``raw``."""
    return _apply(raw, overrides)[0]


# A bare integer followed by "<digits> <unit>": [14,1 g] written unquoted, which YAML splits
# at the decimal comma into 14 and "1 g".
_SPLIT_FRACTION = re.compile(r"\s*\d+\s*[^\W\d]")


class _Resolver:
    """Reads raw config values into SI, one key at a time, remembering what the user typed
    (for later messages) and which values are implausible (the scenes' warnings)."""

    def __init__(self, origins: Origins, names: Mapping[str, str] | None = None) -> None:
        self.origins = origins
        # what messages call a key's value where it is not the key itself: a study point's
        # axis value ("matrix.beads.count[2]"), its offset's place in the config's offsets
        self.names = dict(names or {})
        self.typed: dict[str, Any] = {}
        self.warnings: dict[str, str] = {}
        self.failed_key = ""
        self.offsets: list[float] = []  # the matrix's offsets, in the config's order

    def name(self, key: str) -> str:
        """What messages call ``key`` (a sub-key of a renamed key is renamed with it)."""
        if key in self.names:
            return self.names[key]
        head = key
        while "." in head:
            head = head.rsplit(".", 1)[0]
            if head in self.names:
                return self.names[head] + key[len(head):]
        return key

    def fail(self, key: str, expected: str, got: Any) -> ConfigError:
        self.failed_key = key
        shown_key = self.name(key)
        return _fail(self.origins.of(shown_key), shown_key, expected, got)

    def typed_or(self, key: str, value: Any) -> Any:
        return self.typed.get(key, value)

    def convert(self, key: str, field: Field, value: Any, given: bool = True) -> Any:
        if not given:
            out = self.convert(key, field, value)
            if value is not None and not field.many:
                self.typed[key] = Default(format_si(out, field.kind) if field.kind in DIMENSIONS
                                          and out is not None else value)
            return out
        if value is None:
            if field.optional:
                return None
            shown_kind = "str" if field.kind == "material" else field.kind  # a material's name
            raise self.fail(key, f"a value ({shown_kind})", value)
        if field.auto and value == "auto":
            return None
        if field.per_bead and isinstance(value, (list, dict)):
            self.typed[key] = value
            return self._convert_per_bead(key, field, value)
        if field.many:
            items = value if isinstance(value, list) else [value]
            if not items:
                raise self.fail(key, f"a non-empty list of {field.kind} values", value)
            self._refuse_split_decimal(key, field, items)
            single = Field(field.kind, check=field.check, choices=field.choices,
                           plausible=field.plausible)
            out = [self.convert(f"{key}[{i}]", single, v) for i, v in enumerate(items)]
            self._refuse_repeated(key, items, out)
            return out
        if field.roles and isinstance(value, dict):
            return self._convert_roles(key, field, value)
        self.typed[key] = value
        out = self._read(key, field, value)
        if field.check is not None:
            expected = field.check(out)
            if expected is not None:
                raise self.fail(key, expected, value)
        if field.plausible is not None:
            self._check_plausible(key, field, value, out)
        return out

    def _convert_per_bead(self, key: str, field: Field, value: list | dict) -> PerBead:
        """A per-bead key's list or pattern, each value read as the key's own (expanded to
        beads.count values by ``_per_bead``, once the count is known)."""
        single = dataclasses.replace(field, per_bead=False)
        if isinstance(value, list):
            if not value:
                raise self.fail(key, "a value, a list of beads.count values or a pattern "
                                "({repeat: [...]} | {taper: q, first: R})", value)
            # bead k of the list is named key[k], from 1, as the indexed key (keys.py)
            return PerBead("list", tuple(self.convert(f"{key}[{k}]", single, v)
                                         for k, v in enumerate(value, 1)), value)
        if set(value) == {"repeat"} and isinstance(value["repeat"], list) and value["repeat"]:
            cell = value["repeat"]
            return PerBead("repeat", tuple(self.convert(f"{key}.repeat[{i}]", single, v)
                                           for i, v in enumerate(cell)), value)
        if set(value) == {"taper", "first"} and field.kind in DIMENSIONS:
            ratio = self.convert(f"{key}.taper", Field("dimensionless", check=positive),
                                 value["taper"])
            first = self.convert(f"{key}.first", single, value["first"])
            return PerBead("taper", (first, ratio), value)
        shapes = "{repeat: [a, b, ...]}" + (" | {taper: q, first: R}" if field.kind in DIMENSIONS
                                           else "")
        raise self.fail(key, f"a value, a list of beads.count values or a pattern {shapes}",
                        value)

    def _convert_roles(self, key: str, field: Field, value: dict) -> float | RoleValues:
        """A per-role key given as a map: each role's value (a role left out keeps the key's
        default); one float when the roles agree, so the map shares the scalar's run id."""
        value = _role_names(self, value, field.roles, f"{key}.")
        for role in value:
            if role not in field.roles:
                where = excerpt(f"{self.name(key)}.{role}", VALUE_EXCERPT)
                raise ConfigError(f"{self.origins.of(self.name(key))}: {where}: unknown role "
                                  f"of {key}, "
                                  f"expected one of {' | '.join(field.roles)}"
                                  f"{_suggest(str(role), field.roles)}")
        single = dataclasses.replace(field, roles=())
        values = {role: self.convert(f"{key}.{role}", single, value.get(role, field.default),
                                     given=role in value) for role in field.roles}
        if len(set(values.values())) == 1:
            return values[field.roles[0]]
        return RoleValues(**values)

    def _read(self, key: str, field: Field, value: Any) -> Any:
        kind = field.kind
        if kind in ("str", "material"):
            if isinstance(value, str) and value:
                return value
            hint = ""
            if isinstance(value, datetime.date) or isinstance(value, (int, float)) and not (
                    isinstance(value, bool) or abs(value) > 1e15):
                what = "a date" if isinstance(value, datetime.date) else "a number"
                hint = f" (YAML reads it as {what}: quote it, \"{shown(value)}\")"
            raise ConfigError(f"{self.fail(key, 'a non-empty string', value)}{hint}")
        if kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise self.fail(key, "an integer", value)
            return value
        if kind == "bool":
            if not isinstance(value, bool):
                raise self.fail(key, "true or false", value)
            return value
        if kind == "choice":
            if not isinstance(value, str) or value not in field.choices:
                raise self.fail(key, "one of " + " | ".join(field.choices), value)
            return value
        if kind == "prony":
            return self._read_prony(key, value)
        if kind == "frequency_band":
            return self._read_band(key, value)
        if kind == "probes":
            return self._read_probes(key, value)
        if kind == "lengths":
            return self._read_lengths(key, value)
        if kind == "dofs":
            items = value if isinstance(value, (list, tuple)) else [value]
            if any(not isinstance(v, str) or v not in DOFS for v in items):
                raise self.fail(key, "a list drawn from " + ", ".join(DOFS), value)
            return tuple(d for d in DOFS if d in items)
        try:
            return text_si(value, kind) if isinstance(value, str) else to_si(value, kind)
        except UnitError as exc:  # the message names key and value, then what is wrong
            raise ConfigError(f"{self.fail(key, a_kind(kind), value)}: {exc}") from None

    def _read_prony(self, key: str, value: Any) -> tuple[tuple[float, float], ...]:
        """[[E_k, tau_k], ...]: each arm a positive modulus and a positive relaxation time."""
        expected = ("a non-empty list of [E_k, tau_k] Maxwell arms, each a positive modulus "
                    "and a positive relaxation time (e.g. [[120 MPa, 1 ms]])")
        if not isinstance(value, list) or not value or len(value) > MAX_PRONY_ARMS:
            raise self.fail(key, expected if not isinstance(value, list) or not value else
                            f"at most {MAX_PRONY_ARMS} arms", value)
        arms = []
        pair = "[E_k, tau_k] (a modulus and a relaxation time)"
        for i, arm in enumerate(value):
            if not isinstance(arm, list) or len(arm) != 2:
                raise self.fail(f"{key}[{i}]", pair, arm)
            try:
                e, tau = to_si(arm[0], "pressure"), to_si(arm[1], "time")
            except UnitError as exc:
                raise ConfigError(f"{self.fail(f'{key}[{i}]', pair, arm)}: {exc}") from None
            if not (e > 0 and tau > 0 and math.isfinite(e) and math.isfinite(tau)):
                raise self.fail(f"{key}[{i}]", "a positive, finite modulus and relaxation time",
                                arm)
            arms.append((e, tau))
        return tuple(arms)

    def _read_lengths(self, key: str, value: Any) -> tuple[float, ...]:
        """[l_1, l_2, ...]: a non-empty list of lengths, each read as a length key's value
        (a string with its unit, or SI metres) and named key[i]."""
        if not isinstance(value, list) or not value:
            raise self.fail(key, "a non-empty list of lengths (e.g. [120 mm, 240 mm])", value)
        item = Field("length", plausible=("1 mm", "10 m"))
        return tuple(self.convert(f"{key}[{i}]", item, v) for i, v in enumerate(value))

    def _read_probes(self, key: str, value: Any) -> tuple[Probe, ...]:
        """sensors: a non-empty list of places, each wall, {contact: k} or {bead: k} (k an
        integer; its range is checked against beads.count by ``_check_probes``), none twice."""
        place = "wall, {contact: k} or {bead: k} (k an integer)"
        if not isinstance(value, list) or not value:
            raise self.fail(key, f"a non-empty list of places, each {place}", value)
        probes = []
        for i, item in enumerate(value):
            if item == "wall":
                probe = Probe("wall")
            elif (isinstance(item, dict) and len(item) == 1
                  and next(iter(item)) in PROBE_PLACES[1:]
                  and isinstance(next(iter(item.values())), int)
                  and not isinstance(next(iter(item.values())), bool)):
                (where, k), = item.items()
                probe = Probe(where, k)
            else:
                raise self.fail(f"{key}[{i}]", place, item)
            if probe in probes:
                raise self.fail(f"{key}[{i}]", f"a place not listed before (it is "
                                f"{key}[{probes.index(probe)}])", item)
            probes.append(probe)
        return tuple(probes)

    def _read_band(self, key: str, value: Any) -> tuple[float, float]:
        """[f_lo, f_hi]: two positive frequencies, f_lo < f_hi."""
        expected = "[f_lo, f_hi], two frequencies with 0 < f_lo < f_hi (e.g. [1 Hz, 10 kHz])"
        if not isinstance(value, list) or len(value) != 2:
            raise self.fail(key, expected, value)
        try:
            lo, hi = to_si(value[0], "frequency"), to_si(value[1], "frequency")
        except UnitError as exc:
            raise ConfigError(f"{self.fail(key, expected, value)}: {exc}") from None
        if not (0 < lo < hi and math.isfinite(hi)):
            raise self.fail(key, expected, value)
        if math.log10(hi / lo) > MAX_LOSS_DECADES:
            raise self.fail(key, f"a band of at most {MAX_LOSS_DECADES} decades", value)
        return lo, hi

    def _refuse_split_decimal(self, key: str, field: Field, items: list) -> None:
        if field.kind not in DIMENSIONS:
            return
        for i, (a, b) in enumerate(itertools.pairwise(items)):
            if (type(a) is int and 0 < abs(a) < 10**9 and isinstance(b, str)
                    and _SPLIT_FRACTION.match(b)):
                joined = excerpt(f"{shown(a)}.{b.strip()}", VALUE_EXCERPT)
                raise ConfigError(
                    f"{self.origins.of(key)}: {key}: items {i} and {i + 1} ({shown(a)} and "
                    f"{shown(b)}) read like one value with a decimal comma, which YAML splits "
                    f"into two items; write {joined!r} (a decimal point), or give {shown(a)} its "
                    "unit")

    def _refuse_repeated(self, key: str, items: list, values: list) -> None:
        """A value given twice in a list of the matrix's own axes (offsets, striker.masses):
        refused as a study refuses it on an axis (both would be one run)."""
        first: dict[Any, int] = {}
        for i, value in enumerate(values):
            j = first.setdefault(value, i)
            if j != i:
                name = self.name(f"{key}[{i}]")
                raise ConfigError(f"{self.origins.of(name)}: {name}: expected values different "
                                  f"from each other, got {shown(items[i])}, the same as [{j}]")

    def _check_plausible(self, key: str, field: Field, typed: Any, si: float) -> None:
        low, high = field.plausible
        kind = "dimensionless" if field.kind == "int" else field.kind  # a count has no unit
        if text_si(low, kind) <= si <= text_si(high, kind):
            return
        unit = DIMENSIONS[kind][0]
        bare = not isinstance(typed, str) or not split_quantity(typed.strip())[1]
        as_typed = format_si(si, field.kind) if bare else excerpt(typed.strip(), VALUE_EXCERPT)
        note = f"; a bare number is read in SI ({unit})" if bare and unit else ""
        self.warnings[key] = (f"{self.name(key)} = {as_typed} is outside the plausible range "
                              f"{low} - {high} for this key{note}")


@functools.lru_cache(maxsize=4096)
def text_si(text: str, kind: str) -> float:
    """``to_si`` of a quantity string, remembered: a study resolves the same strings once
    per point, and every plausible range is checked per value."""
    return to_si(text, kind)





def _role_names(res: _Resolver, raw: Mapping, known: Iterable[str], prefix: str) -> Mapping:
    """``raw`` with a role's other name (scene.ROLE_ALIASES: bead_bead, bead_guide) as the
    role it names; both names of one role are refused."""
    if not any(k in ROLE_ALIASES and ROLE_ALIASES[k] in known for k in raw):
        return raw
    out = {}
    for k, v in raw.items():
        name = ROLE_ALIASES.get(k, k) if k in ROLE_ALIASES and ROLE_ALIASES[k] in known else k
        if name in out:
            alias = next(a for a, role in ROLE_ALIASES.items() if role == name)
            key = f"{prefix}{alias}"
            raise ConfigError(f"{res.origins.of(key)}: {excerpt(key, VALUE_EXCERPT)}: the "
                              f"role {prefix}{name}, given too: give one of the two")
        out[name] = v
    return out


def _resolve_tree(res: _Resolver, schema: Mapping, raw: Mapping, prefix: str = "") -> dict:
    if not isinstance(raw, Mapping):
        raise res.fail(prefix.rstrip(".") or "<top level>", "a mapping of keys", raw)
    raw = _role_names(res, raw, schema.keys(), prefix)
    for k in raw:
        if k not in schema:
            key = f"{prefix}{k}"
            hint = _suggest(key, KNOWN_KEYS) or _suggest(str(k), schema.keys())
            raise ConfigError(f"{res.origins.of(key)}: {excerpt(key, VALUE_EXCERPT)}: "
                              f"unknown key{hint}")
    out = {}
    for k, spec in schema.items():
        key = f"{prefix}{k}"
        if isinstance(spec, dict):
            out[k] = _resolve_tree(res, spec, raw.get(k, {}) or {}, key + ".")
        else:
            out[k] = res.convert(key, spec, raw.get(k, spec.default), given=k in raw)
    return out


@dataclass(frozen=True)
class SweepConfig:
    """A validated config: its scenes in matrix order, and the raw mapping it came from
    (with a study section: ``study``, its axes and points; granchain.study)."""

    name: str
    source: str
    raw: dict
    # a tuple; a StudyScenes (built on demand) for a study of more than
    # study.FULL_CHECK_POINTS scenes
    scenes: Sequence[Scene]
    study: study.Study | None = None

    @property
    def deferred(self) -> bool:
        """A study too large to build at load: its scenes are built on demand, and the checks
        that need every run are the sweep's (``StudyScenes``)."""
        return isinstance(self.scenes, StudyScenes)

    @property
    def checked_scenes(self) -> Sequence[Scene]:
        """The scenes the load built and checked: all of them, or for a deferred study those
        at the axes' extremes (``study.Study.corners``)."""
        return self.scenes.checked if isinstance(self.scenes, StudyScenes) else self.scenes

    @property
    def warnings(self) -> tuple[str, ...]:
        """Every scene's config warnings, each once, in matrix order (a deferred study: those
        of the scenes built so far)."""
        if isinstance(self.scenes, StudyScenes):
            return self.scenes.warnings
        return tuple(dict.fromkeys(w for scene in self.scenes for w in scene.warnings))


def load_config(path: str | Path, overrides: Iterable[str] = ()) -> SweepConfig:
    """The user's config: the file, its ``--set`` overrides, the scenes (``build_config``)
    and what running them would do (``check_runs``)."""
    source = str(path)
    raw, set_by = _apply(read_yaml(path), overrides)
    return _build_config(raw, Origins(source, set_by), check=True)[0]


def build_config(raw: dict, source: str = "<config>") -> SweepConfig:
    """Scenes from a raw config mapping, every key and the checks between keys applied.

    What a sweep of them would do (``check_runs``: output rates, store size, step counts, the
    analysis window, dt) is checked by ``load_config`` only: tests and stored configs build
    scenes no user asked to run."""
    return _build_config(raw, Origins(source))[0]


def _build_config(raw: dict, origins: Origins,
                  check: bool = False) -> tuple[SweepConfig, _Resolver]:
    res = _Resolver(origins)
    if not isinstance(raw, dict):
        raise res.fail("<top level>", "a mapping of keys", raw)
    body = dict(raw)
    given = {k: body.pop(k) for k in study.SECTIONS if k in body}
    if given or _plain_count(body) > study.FULL_CHECK_POINTS:
        # a plain matrix that large is a study without axes: counted, refused past
        # MAX_POINTS and built on demand as one (the same scenes and run ids)
        return _build_study(raw, body, given, origins, check)
    materials_raw = body.pop("materials", {}) or {}
    tree = _resolve_tree(res, SCHEMA, body)
    _refuse_replicas(res, len(tree["offsets"]) * len(tree["striker"]["masses"]),
                     tree["analysis"]["replicas"])
    materials = _resolve_materials(res, materials_raw)
    scenes = tuple(_expand(res, tree, materials))
    config = SweepConfig(name=tree["name"], source=origins.source, raw=raw, scenes=scenes)
    if check:
        _checked(res, lambda: check_runs(config, res))
    return config, res


def _refuse_replicas(res: _Resolver, scenes: int, replicas: int) -> None:
    """Before any scene is built (study.axes.refuse_replicas)."""
    refuse_replicas(res.origins.of("analysis.replicas"), scenes, replicas)


def _plain_count(body: Mapping[str, Any]) -> int:
    """offsets x striker.masses as the raw config lists them (a value alone: one)."""
    striker = body.get("striker")
    masses = striker.get("masses") if isinstance(striker, Mapping) else None
    return math.prod(len(v) if isinstance(v, list) else 1 for v in (body.get("offsets"), masses))


def _checked(res: _Resolver, run: Callable[[], Any]) -> Any:
    """``run()`` (checks of what the runs would do), its ConfigError noting an implausible
    value elsewhere (a bare number read in SI is often the cause)."""
    try:
        return run()
    except ConfigError as exc:
        others = [w for key, w in res.warnings.items() if key != res.failed_key]
        if not others:
            raise
        raise ConfigError(f"{exc} (note: {others[0]})") from None


# --- studies: any key as an axis (granchain.study) ------------------------------------------

def axis_keys(material_names: Iterable[str] = DEFAULT_MATERIALS) -> list[str]:
    """Every key a study may vary: each leaf key of the schema that enters the run id (not
    offsets and striker.masses, the matrix's own axes), each role of a per-role key, and
    each property of each named material."""
    out = []
    for key, (_, spec) in keys.KEYS.items():
        if spec.hashed and not spec.many:
            out.append(key)
            out.extend(f"{key}.{role}" for role in spec.roles)
    return out + keys.material_keys(material_names, hashed_only=True)


def field_of(res: _Resolver, name: str, key: str, material_names: Iterable[str]) -> Field:
    """The Field of the dotted config ``key`` a study varies; a one-line error naming
    ``name`` for a key that is unknown, a section, or out of the run id."""
    names = list(material_names)
    origin = res.origins.of(name)
    shown_name = excerpt(name, VALUE_EXCERPT)
    parts = key.split(".")
    if parts[0] == keys.MATERIALS and len(parts) != 3:
        raise ConfigError(f"{origin}: {shown_name}: expected a material's property as "
                          "materials.<name>.<property> (one dotted key, e.g. "
                          f"materials.ptfe.youngs_modulus), got {shown(key)}")
    if parts[0] == keys.MATERIALS and parts[1] not in names:
        raise ConfigError(f"{origin}: {shown_name}: unknown material {shown(parts[1])} "
                          f"(materials: {', '.join(names)}){_suggest(parts[1], names)}")
    path = keys.resolve(key, indexed=False)
    if path is None and parts[0] != keys.MATERIALS and keys.is_section(key):
        raise ConfigError(f"{origin}: {shown_name}: expected a config key of one value (such "
                          f"as {keys.first_key_under(key)}), got the section "
                          f"{excerpt(key, VALUE_EXCERPT)}")
    if path is None:
        raise ConfigError(f"{origin}: {shown_name}: unknown key"
                          f"{_suggest(key, axis_keys(names))}")
    if not path.field.hashed:
        raise ConfigError(f"{origin}: {shown_name}: {excerpt(key, VALUE_EXCERPT)} changes no "
                          "run's result (it is not in the run id), so it cannot be an axis")
    return path.field


def resolved_value(scene: Scene, key: str,
                   materials: Mapping[str, Material] | None = None) -> Any:
    """The SI value of the dotted config ``key`` in ``scene`` (``auto`` resolved where the
    config resolves it), as the stored scene holds it (keys.KeyPath.get): offsets and
    striker.masses give the scene's offset and mass, a material key the material's name,
    ``materials.<name>.<property>`` the property of the scene's material of that name (else
    of ``materials[name]``)."""
    path = keys.resolve(key)
    if path is None:
        raise KeyError(key)
    return path.get(scene, materials)


class _StudyBase:
    """A study config's base (study.Base): its body resolved once (every key checked as in a
    plain config), and the scenes of its points, built group by group (the points that set
    the same keys to the same values share one build of offsets x striker.masses)."""

    def __init__(self, body: dict, origins: Origins) -> None:
        self.body = body
        self.origins = origins
        self.source = origins.source
        self.res = _Resolver(origins)
        rest = {k: v for k, v in body.items() if k != "materials"}
        self.tree = _resolve_tree(self.res, SCHEMA, rest)
        self.materials = _resolve_materials(self.res, body.get("materials", {}) or {})
        self.offsets: list[float] = list(self.tree["offsets"])
        self.masses: list[float] = list(self.tree["striker"]["masses"])
        self._built: dict[str, tuple[list[Scene], _Resolver, dict[str, Material]]] = {}
        self._checked: set[str] = set()
        # a point alone is built as its share of the full offsets x striker.masses build, which
        # the points sharing its values reuse; a deferred study builds each point alone
        self.share_full_build = True

    def release(self) -> None:
        """Forget the builds so far (a deferred study builds chunk by chunk)."""
        self._built.clear()
        self._checked.clear()

    # study.Base
    def origin(self, name: str) -> str:
        return self.origins.of(name)

    @property
    def bead_count(self) -> int:
        return int(self.tree["beads"]["count"])

    def fail(self, name: str, expected: str, got: Any) -> ConfigError:
        return self.res.fail(name, expected, got)

    def field(self, name: str, key: str) -> Field:
        return field_of(self.res, name, key, self.materials)

    def convert(self, name: str, key: str, value: Any) -> Any:
        spec = self.field(name, key)
        out = self.res.convert(name, spec, value)
        if spec.kind == "material":
            _material(self.res, name, out, self.materials)
        return out

    def nominal(self, point: study.Point, key: str) -> Any:
        scenes, _, materials = self._group([point])
        return resolved_value(scenes[0], key, materials)

    # building
    def _group(self, points: list[study.Point],
               check: bool = False) -> tuple[list[Scene], _Resolver, dict[str, Material]]:
        """The scenes of ``points`` (one set of overrides), in their order: one build of
        their offsets x striker masses, cached."""
        first = points[0]
        offsets = list(dict.fromkeys((p.offset_index, p.offset) for p in points))
        masses = list(dict.fromkeys((p.mass_index, p.striker_mass) for p in points))
        if self.share_full_build and len(points) == 1 and \
                first.offset == self.offsets[first.offset_index] and \
                first.striker_mass == self.masses[first.mass_index]:
            offsets = list(enumerate(self.offsets))  # the point's share of the full build
            masses = list(enumerate(self.masses))
        cache_key = repr((first.overrides, first.names, offsets, masses))
        if cache_key not in self._built:
            self._built[cache_key] = self._build(first, offsets, masses)
        scenes, res, materials = self._built[cache_key]
        if check and cache_key not in self._checked:
            with _at_point(first, res):
                _checked(res, lambda: check_scenes(scenes, res, self.source, size=False))
            self._checked.add(cache_key)
        at = {(oi, mi): scenes[a * len(masses) + b] for a, (oi, _) in enumerate(offsets)
              for b, (mi, _) in enumerate(masses)}
        return [at[p.offset_index, p.mass_index] for p in points], res, materials

    def _typed(self, key: str, index: int, value: float) -> Any:
        """The config's own spelling of offsets[index] (striker.masses[index]) when the
        point keeps that value, else the SI number."""
        node: Any = self.body
        for part in key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        items = node if isinstance(node, list) else [node]
        own = self.offsets if key == study.OFFSET_KEY else self.masses
        if node is not None and index < len(items) and own[index] == value:
            return items[index]
        return value

    def _build(self, point: study.Point, offsets: list[tuple[int, float]],
               masses: list[tuple[int, float]]
               ) -> tuple[list[Scene], _Resolver, dict[str, Material]]:
        raw = copy.deepcopy(self.body)
        for key, value in point.overrides:
            _set_raw(raw, key, value)
        _set_raw(raw, study.OFFSET_KEY, [self._typed(study.OFFSET_KEY, i, v) for i, v in offsets])
        _set_raw(raw, study.MASS_KEY, [self._typed(study.MASS_KEY, i, v) for i, v in masses])
        names = dict(point.names)
        for key, places in ((study.OFFSET_KEY, offsets), (study.MASS_KEY, masses)):
            names |= {f"{key}[{j}]": f"{key}[{i}]" for j, (i, _) in enumerate(places) if i != j}
        res = _Resolver(self.origins, names)
        with _at_point(point, res):
            rest = {k: v for k, v in raw.items() if k != "materials"}
            tree = _resolve_tree(res, SCHEMA, rest)
            materials = _resolve_materials(res, raw.get("materials", {}) or {})
            scenes = list(_expand(res, tree, materials, replicas=False))
        return scenes, res, materials

    def scenes(self, points: tuple[study.Point, ...], check: bool) -> list[Scene]:
        """One scene per point, in the points' order, each carrying its axes, draws and
        sample."""
        groups: dict[str, list[int]] = {}
        for i, p in enumerate(points):
            # a drawn offset or striker mass is not among the overrides: its own group, so
            # that two samples differing in it alone are not taken for one scene
            groups.setdefault(repr((p.overrides, p.names, p.draws)), []).append(i)
        out: list[Scene | None] = [None] * len(points)
        for members in groups.values():
            chosen = [points[i] for i in members]
            scenes, _, materials = self._group(chosen, check)
            for i, p, scene in zip(members, chosen, scenes, strict=True):
                axes = tuple((key, resolved_value(scene, key, materials)) for key, _ in p.axes)
                out[i] = scene.replace(axes=axes, draws=p.draws, sample=p.sample)
        return out  # type: ignore[return-value]


@contextlib.contextmanager
def _at_point(point: study.Point, res: _Resolver) -> Iterator[None]:
    """A ConfigError raised building ``point`` names the point's values, unless it names
    one of them already."""
    try:
        yield
    except ConfigError as exc:
        own = {name for _, name in point.names}
        if not point.names or res.name(res.failed_key) in own:
            raise
        where = ", ".join(f"{name} = {shown(value)}" for (_, name), (_, value)
                          in zip(point.names, point.overrides, strict=False))
        raise ConfigError(f"{exc} (at the study point {where})") from None


def _build_study(raw: dict, body: dict, given: dict, origins: Origins,
                 check: bool) -> tuple[SweepConfig, _Resolver]:
    """The scenes of a config with a study section: its points (study.expand), each built
    through the resolver with its keys set, then the replicas of every point. With ``check``
    the points at the axes' extremes are built and checked first, and a store that even
    their smallest runs would make too large refused, before the rest is built; a study of
    more than study.FULL_CHECK_POINTS scenes is not built at load (``StudyScenes``)."""
    base = _StudyBase(body, origins)
    plan = study.expand(given, base)
    _refuse_set_axes(origins, plan)
    _refuse_replicas(base.res, plan.count, base.tree["analysis"]["replicas"])
    checked: list[Scene] = []
    if plan.deferred:
        base.share_full_build = False
    if check and (plan.deferred or 0 < len(plan.corner_indices) < plan.count):
        # the axes' extremes (a small study: all its points are, built next); too many of
        # them: the first and the last point
        corners = plan.corners or (plan.points[0], plan.points[-1])
        checked = base.scenes(tuple(corners), check)
        _refuse_store_size(base, plan, checked)
    if plan.deferred:
        base.release()
        config = SweepConfig(name=base.tree["name"], source=origins.source, raw=raw,
                             scenes=StudyScenes(base, plan, check, checked), study=plan)
        return config, base.res
    points = plan.points
    scenes = base.scenes(points, check)
    _refuse_same_runs(origins.source, points, scenes)
    scenes += list(_replicas(scenes))
    config = SweepConfig(name=base.tree["name"], source=origins.source, raw=raw,
                         scenes=tuple(scenes), study=plan)
    if check and scenes:
        unique = {scene.run_id: scene for scene in scenes}.values()
        total = sum(run_plan(scene).output_bytes for scene in unique)
        _check_output_size(base.res, scenes[0].solver, total, len(unique))
    return config, base.res


def least_distinct_runs(plan: study.Study, replicas: int) -> int:
    """How many distinct runs a study makes at least: each point one, except that the
    samples of an ensemble's point may share a run (a straight scene ignores an offset's
    draw); two points of one sample never do (``_refuse_same_runs``). Replicas: of each."""
    points = plan.count if plan.uncertainty is None else plan.count // plan.rows
    return points * (1 + replicas)


def _refuse_store_size(base: _StudyBase, plan: study.Study, checked: list[Scene]) -> None:
    """The store's size refused from the axes' extremes, before the study is built: its
    least distinct runs (``least_distinct_runs``) at the smallest histories of the scenes
    ``checked`` already exceed solver.max_output_size."""
    if not checked:
        return
    smallest = min(run_plan(scene).output_bytes for scene in checked)
    runs = least_distinct_runs(plan, checked[0].analysis.replicas)
    _check_output_size(base.res, checked[0].solver, smallest * runs, runs)


CHUNK_POINTS = 512  # scenes a deferred study builds at a time


class StudyScenes(Sequence[Scene]):
    """The scenes of a study of more than study.FULL_CHECK_POINTS scenes, in order (the
    replicas after the whole study), built CHUNK_POINTS at a time and never held all at once,
    so that its load and dry run take seconds. ``checked``: the scenes the load built and
    checked (the axes' extremes). The first complete iteration (the sweep's ``validate``)
    checks every run as the load checks a smaller study: each point's checks, two points
    giving one run, the store's size; ``run_ids`` then gives every run id in order."""

    def __init__(self, base: _StudyBase, plan: study.Study, check: bool,
                 checked: Sequence[Scene]) -> None:
        self.base = base
        self.plan = plan
        self.points = plan.points
        self.check = check
        self.checked = tuple(checked)
        self._ids: list[str] | None = None
        self.validated = False  # by granchain.sweep.validate, which then need not again
        self._warnings = dict.fromkeys(w for scene in self.checked for w in scene.warnings)
        first = self.checked[0] if self.checked else self._build([0])[0]
        self.replicas = first.analysis.replicas  # the study's: its first scene's (_replicas)

    @property
    def warnings(self) -> tuple[str, ...]:
        """The config warnings of the scenes built so far, each once."""
        return tuple(self._warnings)

    def __len__(self) -> int:
        return len(self.points) * (1 + self.replicas)

    def __getitem__(self, i: int | slice) -> Any:
        if isinstance(i, slice):
            return self.at(range(*i.indices(len(self))))
        n = len(self)
        if not -n <= i < n:
            raise IndexError(i)
        return self.at([i % n])[0]

    def at(self, indices: Iterable[int]) -> list[Scene]:
        """The scenes at ``indices`` (a replica from the scene it replicates), built
        CHUNK_POINTS at a time."""
        n = len(self.points)
        indices = list(indices)
        own = sorted({i % n for i in indices})
        built: dict[int, Scene] = {}
        for start in range(0, len(own), CHUNK_POINTS):
            chunk = own[start:start + CHUNK_POINTS]
            built.update(zip(chunk, self._build(chunk), strict=True))
        return [_replica(built[i % n], i // n) if i >= n else built[i] for i in indices]

    def _build(self, indices: list[int]) -> list[Scene]:
        self.base.release()
        points = tuple(self.points[i] for i in indices)
        scenes = self.base.scenes(points, self.check)
        self._warnings.update(dict.fromkeys(w for scene in scenes for w in scene.warnings))
        return scenes

    def __iter__(self) -> Iterator[Scene]:
        n = len(self.points)
        checking = self._ids is None
        ids: list[str] = [""] * len(self)
        first: dict[str, int] = {}
        total = 0
        for start in range(0, n, CHUNK_POINTS):
            stop = min(n, start + CHUNK_POINTS)
            scenes = self._build(list(range(start, stop)))
            if checking:
                for i, scene in enumerate(scenes, start):
                    rid = ids[i] = scene.run_id
                    j = first.setdefault(rid, i)
                    if j != i:
                        error = _same_run(self.base.source, self.points[j], self.points[i],
                                          i, scene)
                        if error is not None:
                            raise error
                        for k in range(1, self.replicas + 1):  # the same replicas too
                            ids[k * n + i] = ids[k * n + j]
                        continue
                    total += run_plan(scene).output_bytes if self.check else 0
                    for k in range(1, self.replicas + 1):
                        replica = _replica(scene, k)
                        ids[k * n + i] = replica.run_id
                        total += run_plan(replica).output_bytes if self.check else 0
            yield from scenes
        for k in range(1, self.replicas + 1):
            for start in range(0, n, CHUNK_POINTS):
                yield from self.at(range(k * n + start, k * n + min(n, start + CHUNK_POINTS)))
        if checking:
            if self.check and self.checked:
                runs = len(first) * (1 + self.replicas)
                _check_output_size(self.base.res, self.checked[0].solver, total, runs)
            self._ids = ids

    def run_ids(self) -> list[str]:
        """Every scene's run id, in order (the first call builds every scene, checking
        them: see the class)."""
        if self._ids is None:
            for _ in self:
                pass
        return self._ids  # type: ignore[return-value]


def _refuse_set_axes(origins: Origins, plan: study.Study) -> None:
    """``--set KEY=...`` on a key a study axis varies would be silently replaced by each
    axis value: refused, naming the way to set the axis."""
    for axis in plan.axes:
        for key in axis.keys:
            item = origins.overrides.get(key)
            if item is not None:
                how = (f"--set matrix.{key}=[...]" if axis.section == "matrix"
                       else f"--set {axis.section.split('[')[0]}=[...]")
                raise ConfigError(f"--set {excerpt(item, VALUE_EXCERPT)}: {key} is an axis of "
                                  f"this config ({axis.section}.{key}), which gives it its "
                                  f"values: set them with {how}")


def _refuse_same_runs(source: str, points: Sequence[study.Point],
                      scenes: list[Scene]) -> None:
    """Two points of a study that give one run: an axis whose values change nothing."""
    first: dict[str, int] = {}
    for i, scene in enumerate(scenes):
        j = first.setdefault(scene.run_id, i)
        if j != i:
            error = _same_run(source, points[j], points[i], i, scene)
            if error is not None:
                raise error


def _same_run(source: str, a: study.Point, b: study.Point, i: int,
              scene: Scene) -> ConfigError | None:
    """The error of points ``a`` and ``b`` (the ``i``-th, ``scene``) giving one run; None for
    two samples (a straight scene ignores an offset's draw): the sweep runs it once."""
    if a.sample != b.sample:
        return None
    names_a, names_b = dict(a.names), dict(b.names)
    differ = [key for key in names_b if names_a.get(key) != names_b[key]] or list(names_b)
    key = differ[0]
    return ConfigError(f"{source}: {names_a.get(key, key)} and {names_b[key]}: expected values "
                       f"that change the runs, got two giving the same run ({scene.run_id}, "
                       f"{_label(i, scene)}): does {key} enter these scenes?")


def _resolve_materials(res: _Resolver, raw: Any) -> dict[str, Material]:
    if not isinstance(raw, Mapping):
        raise res.fail("materials", "a mapping of material names", raw)
    merged: dict[str, dict] = {k: dict(v) for k, v in DEFAULT_MATERIALS.items()}
    for name, props in raw.items():
        if not isinstance(props, Mapping):
            raise res.fail(f"materials.{name}", "a mapping of material properties", props)
        merged.setdefault(str(name), {}).update(props)
    out = {}
    for name, props in merged.items():
        vals = _resolve_tree(res, MATERIAL_SCHEMA, props, f"materials.{name}.")
        out[name] = Material(name=name, **vals)
        _check_viscoelastic(res, f"materials.{name}.", props, out[name])
    return out


def _check_viscoelastic(res: _Resolver, key: str, props: Mapping, material: Material) -> None:
    """One form of viscoelasticity at most, and the loss factor with its band below 1."""
    typed = res.typed_or
    if material.prony and material.loss_factor is not None:
        raise res.fail(key + "loss_factor", "either prony or loss_factor, not both (prony "
                       f"is given: {shown(typed(key + 'prony', material.prony))})",
                       typed(key + "loss_factor", material.loss_factor))
    if material.loss_factor is None:
        for extra in ("loss_band", "reference_frequency"):
            if extra in props:
                raise res.fail(key + extra, "no value without loss_factor (it shapes the "
                               "constant-loss fit only)", props[extra])
        return
    if material.loss_band is None:
        raise res.fail(key + "loss_band", "[f_lo, f_hi], the band over which loss_factor "
                       "holds (e.g. [1 Hz, 10 kHz])", props.get("loss_band"))
    if material.loss_factor >= 1.0:
        raise res.fail(key + "loss_factor", "a loss factor tan delta below 1",
                       typed(key + "loss_factor", material.loss_factor))


def _check_viscoelastic_use(res: _Resolver, scene: Scene) -> None:
    """Only the guides may be viscoelastic (the beam carries the internal variables; the
    steel contacts have no such law), and a constant-loss guide material's fit must leave a
    positive relaxed modulus (fitted here, for the materials a scene uses only)."""
    from granchain import viscoelastic

    for key, material in (*(("beads.material", m) for m in scene.beads.materials),
                          ("striker.material", scene.striker.material),
                          ("sensor.material", scene.sensor)):
        if material.viscoelastic:
            raise res.fail(key, "an elastic material (only guides.material may have prony or "
                           "loss_factor)", material.name)
    guide = scene.guides.material
    if guide.loss_factor is None:
        return
    try:
        viscoelastic.relaxed_and_arms(guide)
    except viscoelastic.FitError as exc:
        key = f"materials.{guide.name}.loss_factor"
        raise res.fail(key, f"a loss factor a Prony series can fit over loss_band ({exc})",
                       res.typed_or(key, guide.loss_factor)) from None


def _material(res: _Resolver, key: str, name: str, materials: Mapping[str, Material]) -> Material:
    if name not in materials:
        raise ConfigError(
            f"{res.origins.of(key)}: {key}: expected a material defined under materials "
            f"({', '.join(sorted(materials))}), got {shown(name)}{_suggest(name, materials)}")
    return materials[name]


def _check_straight_only(res: _Resolver, solver: Solver, offsets: list[float]) -> None:
    """A straight-only level (solver.model chain1d) with an offset, refused before anything
    runs, as models.base.simulate would refuse each such run."""
    level = registry.LEVELS.get(solver.model)
    if level is None or "curved" in level.capabilities:
        return
    for i, delta in enumerate(offsets):
        if delta != 0.0:
            curved = [lv.name for lv in registry.LEVELS.values() if "curved" in lv.capabilities]
            raise res.fail("solver.model",
                           f"auto or a level that runs a curved chain ({registry.either(curved)}"
                           f"; {level.name} needs a straight chain) for offsets[{i}] = "
                           f"{shown(res.typed_or(f'offsets[{i}]', delta))}", solver.model)


def _check_level(res: _Resolver, solver: Solver, offsets: list[float], rigid: bool) -> None:
    """The integrator must run on the level each offset's scene runs at (models.registry)."""
    expected = registry.refusal_at_level(solver.integrator, solver.model)
    if expected is not None:
        raise res.fail("solver.integrator", expected, solver.integrator)
    for i, delta in enumerate(offsets):
        expected = registry.refusal_for_layout(solver.integrator, delta == 0, rigid)
        if expected is not None:
            raise res.fail("solver.integrator",
                           f"{expected}, and offsets[{i}] is {delta * 1e3:g} mm", solver.integrator)


def _check_sensor(res: _Resolver, scene: Scene) -> None:
    """sensor.stiffness and sensor.cap_mass come together, on an integrator that carries them."""
    stiffness, cap_mass = scene.sensor_stiffness, scene.sensor_cap_mass
    if (stiffness is None) != (cap_mass is None):
        given, missing = (("sensor.stiffness", "sensor.cap_mass") if cap_mass is None
                          else ("sensor.cap_mass", "sensor.stiffness"))
        raise res.fail(given, f"{missing} as well (the transducer is a cap of mass "
                       "sensor.cap_mass on a spring sensor.stiffness), or neither",
                       res.typed_or(given, stiffness if cap_mass is None else cap_mass))
    bandwidth = scene.analysis.sensor_bandwidth
    if bandwidth is not None and scene.analysis.signal != "transducer":
        raise res.fail("analysis.sensor_bandwidth", "null unless analysis.signal is "
                       "transducer (the low-pass is the transducer's)",
                       res.typed_or("analysis.sensor_bandwidth", bandwidth))
    if bandwidth is not None and bandwidth >= 0.5 * scene.solver.sample_rate:
        nyquist = format_si(0.5 * scene.solver.sample_rate, "frequency")
        raise res.fail("analysis.sensor_bandwidth", f"a frequency below half of "
                       f"solver.sample_rate ({nyquist})",
                       res.typed_or("analysis.sensor_bandwidth", bandwidth))
    integrator = scene.solver.integrator
    expected = registry.sensor_cap_refusal(integrator) if scene.sensor_spring else None
    if expected is not None:
        raise res.fail("solver.integrator", expected, integrator)


def _check_far_end(res: _Resolver, scene: Scene) -> None:
    """A free end (far_end: free) has no sensor face: no cap behind it, and no static state
    under gravity or a held precompression (nothing below holds the chain), so no settle
    there."""
    if not scene.free_end:
        return
    if scene.sensor_spring:
        raise res.fail("sensor.stiffness", "null with far_end: free (a free end has no sensor "
                       "face to carry a cap)", res.typed_or("sensor.stiffness",
                                                            scene.sensor_stiffness))
    if scene.solver.settle and scene.gravity > 0:
        raise res.fail("far_end", "wall while solver.settle is on under gravity (a free end "
                       "holds nothing up: the chain has no static state; set gravity: 0 or "
                       "solver.settle: false)", "free")
    if scene.solver.settle and scene.striker.precompression > 0:
        raise res.fail("far_end", "wall while solver.settle is on with striker.precompression "
                       "(a free end holds nothing against the held force: the chain has no "
                       "static state; set solver.settle: false for a step load)", "free")


def _check_striker_shape(res: _Resolver, scene: Scene) -> None:
    """striker.radius is the sphere's, and only a sphere's."""
    striker = scene.striker
    if striker.shape == "sphere" and striker.radius is None:
        raise res.fail("striker.radius", "a length for striker.shape: sphere (the ball's "
                       "radius)", None)
    if striker.shape == "flat" and striker.radius is not None:
        raise res.fail("striker.radius", "null for striker.shape: flat (a flat face has no "
                       "radius; set striker.shape: sphere for a ball)",
                       res.typed_or("striker.radius", striker.radius))


# kg/m^3: a solid ball's plausible density, from polymers (~1000: nylon 1150, PTFE 2200)
# to tungsten and gold (19300); striker.masses on a sphere outside it is likely a slip
SPHERE_DENSITY_RANGE = (1000.0, 20000.0)


def _sphere_density_warning(scene: Scene) -> tuple[str, ...]:
    """striker.shape: sphere keeps striker.masses: warn where mass / (4/3 pi R^3) is not a
    solid's density (SPHERE_DENSITY_RANGE)."""
    striker = scene.striker
    if striker.shape != "sphere" or striker.radius is None:
        return ()
    density = striker.mass / (4.0 / 3.0 * math.pi * striker.radius**3)
    low, high = SPHERE_DENSITY_RANGE
    if low <= density <= high:
        return ()
    return (f"striker.masses = {striker.mass * 1e3:.4g} g on a sphere of striker.radius = "
            f"{striker.radius * 1e3:.4g} mm is a density of {density:.4g} kg/m^3, outside the "
            f"{low:g}-{high:g} kg/m^3 of solid balls (polymers to tungsten)",)


def _check_probes(res: _Resolver, scene: Scene) -> None:
    """Each probe's bead or contact exists: contact k in 1..N - 1, bead k in 1..N."""
    n = scene.beads.count
    chain = f"(beads.count = {n}, numbered from the striker end)"
    for i, probe in enumerate(scene.sensors):
        last = {"contact": n - 1, "bead": n}.get(probe.place)
        if last is None or 1 <= probe.index <= last:
            continue
        if probe.place == "bead":
            what = f"a bead 1..{n} {chain}"
        elif last >= 1:
            what = f"a contact 1..{last} between beads k and k + 1 {chain}"
        else:
            what = "wall or {bead: 1} (a chain of one bead has no contact between beads)"
        raise res.fail(f"sensors[{i}]", what, probe.config_value)


def _check_holder(res: _Resolver, scene: Scene, offsets: list[float]) -> None:
    """The tube holder (docs/model.md section 15): one tube per side lies in the plane, more
    come in pairs at +-tube_angle; and only elastic guides (dem-fe) carry it."""
    guides = scene.guides
    n, angle = guides.tubes_per_side, guides.tube_angle
    typed_angle = res.typed_or("guides.tube_angle", angle)
    if n == 1 and angle != 0.0:
        raise res.fail("guides.tube_angle", "0 with guides.tubes_per_side: 1 (one tube per "
                       "side lies in the bending plane)", typed_angle)
    if n > 1 and n % 2:
        raise res.fail("guides.tubes_per_side", "1 or an even guides.tubes_per_side (tubes in "
                       "pairs at +-guides.tube_angle)", res.typed_or("guides.tubes_per_side", n))
    if n > 1 and angle == 0.0:
        raise res.fail("guides.tube_angle", f"an angle above 0 for guides.tubes_per_side: {n} "
                       "(the tubes of a pair sit at +-tube_angle out of the bending plane)",
                       typed_angle)
    if n > 1:
        _check_elastic_guides(res, scene, offsets, "guides.tubes_per_side", n)
        from granchain.models.dem3d_scope import between_tubes

        escape = between_tubes(scene)  # every level with the tubes: no level models it
        if escape is not None:
            key, expected, given = escape
            raise res.fail(key, f"{expected}, which no level models", res.typed_or(key, given))
    _check_top_plate(res, scene, offsets)
    _check_top_slider(res, scene, offsets)


def _check_holder_3d(res: _Resolver, scene: Scene, offsets: list[float]) -> None:
    """The 3-D holder (dem3d-fe, docs/model.md section 15.11): a scene that leaves the
    bending plane (guides.out_of_plane: free, a negative guides.clearance, beads.out_of_plane)
    runs there, so solver.model must be auto or dem3d-fe; a scene at dem3d-fe has only what
    it models (models.dem3d_scope) and an interference within Hertz's validity; a negative
    clearance nowhere else."""
    from granchain.models import dem3d_scope

    g, model = scene.guides, scene.solver.model
    level = registry.level_named(model, scene.is_straight, g.rigid, leaves_plane(scene))
    if "out_of_plane" not in level.capabilities:
        three_d = [lv.name for lv in registry.LEVELS.values()
                   if "out_of_plane" in lv.capabilities]
        where = f"with solver.model {model} (only {registry.either(three_d)} models it)"
        if g.clearance < 0.0:
            raise res.fail("guides.clearance", f"a clearance >= 0 {where}: a negative one is "
                           "an interference of the 3-D holder",
                           res.typed_or("guides.clearance", g.clearance))
        if g.out_of_plane == "free":
            raise res.fail("guides.out_of_plane", f"fixed {where}", g.out_of_plane)
        if scene.beads.out_of_plane.on:
            key = "beads.out_of_plane.amplitude"
            raise res.fail(key, f"0 {where}", res.typed_or(key, scene.beads.out_of_plane.amplitude))
        return
    integrators = level.integrators
    if scene.solver.integrator not in integrators:
        raise res.fail("solver.integrator", f"{registry.either(integrators)} on {level.name} "
                       "(the 3-D holder's kernel is Verlet's)", scene.solver.integrator)
    for key, expected, given in level.refusals(scene):
        raise res.fail(key, expected, res.typed_or(key, given))
    limit = dem3d_scope.interference_limit(scene)
    if -g.clearance >= limit:
        raise res.fail("guides.clearance", f"an interference shallower than {limit * 1e6:.4g} "
                       "um (solver.max_overlap_ratio of a bead's R_eq on one tube)",
                       res.typed_or("guides.clearance", g.clearance))
    # the profile sin(k pi s / H) is sampled at the bead centres, zero at both end beads
    # (geometry3d.out_of_plane_profile): with no bead between them, or k past the N - 2
    # interior beads' resolution (k = N - 1 is zero at every bead of a straight chain, a
    # higher k repeats a lower one), the chain would start short of the amplitude it is
    # stored under, and out_of_plane_growth divides by that amplitude
    bend = scene.beads.out_of_plane
    count = scene.beads.count
    if bend.on and count <= 2:
        key = "beads.out_of_plane.amplitude"
        raise res.fail(key, f"0 for beads.count: {count} (the profile sin(k pi s / H) is zero "
                       "at both end beads: no bead between them to move out of the plane)",
                       res.typed_or(key, bend.amplitude))
    if bend.on and bend.mode > count - 2:
        key = "beads.out_of_plane.mode"
        waves = "half-waves" if count > 3 else "half-wave"
        raise res.fail(key, f"at most beads.count - 2 = {count - 2} {waves} (sin(k pi s / H) "
                       f"at the {count} bead centres: k = {count - 1} is zero at every bead of a "
                       "straight chain, and a higher k repeats a lower one)",
                       res.typed_or(key, bend.mode))
    # a bead moved out of the plane by A sinks A sin(theta) into the tubes on that side
    amplitude = scene.beads.out_of_plane.amplitude
    reach = (limit + g.clearance) / math.sin(g.tube_angle) if g.tube_angle > 0 else math.inf
    if abs(amplitude) >= reach:
        key = "beads.out_of_plane.amplitude"
        raise res.fail(key, f"an amplitude below {reach * 1e6:.4g} um (a bead moved out of the "
                       "plane by A sinks A sin(guides.tube_angle) - guides.clearance into the "
                       "tubes on that side: past solver.max_overlap_ratio of its R_eq there)",
                       res.typed_or(key, amplitude))


def _check_top_slider(res: _Resolver, scene: Scene, offsets: list[float]) -> None:
    """The top slider (docs/model.md section 16): not with an axially fixed top, Verlet
    only (its return mapping is a step rule), elastic guides."""
    guides = scene.guides
    key = "guides.top_slide_force"
    force = guides.top_slide_force
    if force is None:
        return
    typed = res.typed_or(key, force)
    if "axial" in guides.top_fixed:
        raise res.fail(key, "null with guides.top_fixed holding axial (a slider along the "
                       "guide axis needs a top end free axially: drop axial from top_fixed)",
                       typed)
    if scene.solver.integrator != "verlet":
        raise res.fail(key, f"null with solver.integrator {scene.solver.integrator} (the "
                       "slider's stick-slip rule is applied per Verlet step)", typed)
    _check_elastic_guides(res, scene, offsets, key, force)


def _check_ties(res: _Resolver, scene: Scene, offsets: list[float]) -> None:
    """The ties between a side's tubes (docs/model.md section 15.15): a stiffness with a
    count or positions and none without; only on a 3-D level with guides.out_of_plane: free
    and elastic tubes (in the plane, or on rigid tubes, there is nothing for them to hold);
    each tie on its own interior node (positions: at each offset, on each side's tubes)."""
    g = scene.guides
    ties = g.ties
    if not ties.on:
        if ties.stiffness is not None:
            raise res.fail("guides.ties.stiffness", "null without guides.ties.count or "
                           "guides.ties.positions (the ties are off at count 0)",
                           res.typed_or("guides.ties.stiffness", ties.stiffness))
        return
    key = "guides.ties.count" if ties.positions is None else "guides.ties.positions"
    level = registry.level_named(scene.solver.model, scene.is_straight, g.rigid,
                                 leaves_plane(scene))
    if "out_of_plane" not in level.capabilities or g.out_of_plane != "free" or g.rigid:
        no = "0" if ties.positions is None else "null"
        raise res.fail(key, f"{no} unless the level is dem3d-fe with guides.out_of_plane: free "
                       "and guides.rigid: false (the ties hold a side's tubes out of the plane)",
                       res.typed_or(key, ties.positions or ties.count))
    if ties.stiffness is None:
        what = f"{key} > 0" if ties.positions is None else key
        raise res.fail("guides.ties.stiffness", f"a stiffness (N/m) with {what}", None)
    if ties.positions is None:
        if ties.count >= g.elements:
            raise res.fail(key, f"at most guides.elements - 1 = {g.elements - 1} (each tie on "
                           "its own interior node)", res.typed_or(key, ties.count))
        return
    n = len(ties.positions)
    given = res.typed.get("guides.ties.count")
    if given is not None and not isinstance(given, Default) and ties.count != n:
        raise res.fail("guides.ties.count", f"{n} (len(guides.ties.positions)) or no value "
                       "with guides.ties.positions", res.typed_or("guides.ties.count",
                                                                  ties.count))
    _check_tie_positions(res, scene, offsets)


def _check_tie_positions(res: _Resolver, scene: Scene, offsets: list[float]) -> None:
    """guides.ties.positions at each offset on each side's tubes (the two sides of a curved
    chain differ in length): each inside (0, the tube's length), each on its own interior
    node (core.tie3d.tie_nodes_at: the nearest)."""
    from granchain.core.tie3d import tie_nodes_at, tube_length

    g = scene.guides
    positions = g.ties.positions
    key = "guides.ties.positions"
    for offset in dict.fromkeys(offsets or [scene.offset]):
        flat = geometry.build_geometry(g.shape, offset, scene.beads.count, scene.beads.radius,
                                       g.radius, g.clearance, g.elements, g.tube_cos)
        where = f" at offset {offset * 1e3:g} mm" if offset != 0.0 else ""
        sides = [(f"the {side} tubes' {tube_length(nodes) * 1e3:.4g} mm{where}",
                  tube_length(nodes)) for side, (nodes, _angles) in zip(("left", "right"),
                                                                        flat.guides,
                                                                        strict=True)]
        for tube, length in sides:
            for i, p in enumerate(positions):
                if not 0.0 < p < length:
                    raise res.fail(f"{key}[{i}]", f"a length between 0 and {tube} (measured "
                                   "along the tube from its bottom end)",
                                   res.typed_or(f"{key}[{i}]", p))
        for tube, length in sides:
            nodes = tie_nodes_at(positions, length, g.elements)
            for i, node in enumerate(nodes):
                if not 1 <= node <= g.elements - 1:
                    raise res.fail(f"{key}[{i}]", f"a length nearest an interior node of "
                                   f"{tube} in {g.elements} elements (this one is nearest the "
                                   f"{'bottom' if node < 1 else 'top'} end's; each tie on its "
                                   "own interior node)",
                                   res.typed_or(f"{key}[{i}]", positions[i]))
                j = nodes.index(node)
                if j != i:
                    raise res.fail(f"{key}[{i}]", f"a length nearest another node than "
                                   f"{key}[{j}]'s (both snap to node {node} of {tube} in "
                                   f"{g.elements} elements; each tie on its own node)",
                                   res.typed_or(f"{key}[{i}]", positions[i]))


# the top plate's keys for its motion out of the bending plane (dem3d-fe only)
_PLATE_3D = ("tilt_inertia", "twist_inertia", "out_of_plane_stiffness", "tilt_stiffness",
             "twist_stiffness")


def _check_top_plate(res: _Resolver, scene: Scene, offsets: list[float]) -> None:
    """The top plate (docs/model.md sections 16.1 and 15.13): a mass and an inertia, no
    fixity of the top ends for a DOF the plate carries, lumped guide mass, elastic guides;
    its keys out of the bending plane (_PLATE_3D) only at a 3-D level on free tubes."""
    guides = scene.guides
    plate = guides.top_plate
    key = "guides.top_plate"
    if not plate.on:
        for name in ("inertia", "lateral_stiffness", "rotational_stiffness", *_PLATE_3D):
            value = getattr(plate, name)
            if value is not None and value != 0.0:
                raise res.fail(f"{key}.{name}", f"no value without {key}.mass (the plate is "
                               "off while its mass is null)", res.typed_or(f"{key}.{name}",
                                                                           value))
        return
    if plate.inertia is None:
        raise res.fail(f"{key}.inertia", f"a moment of inertia (kg m^2) with {key}.mass",
                       None)
    level = registry.level_named(scene.solver.model, scene.is_straight, guides.rigid,
                                 leaves_plane(scene))
    if "out_of_plane" not in level.capabilities:  # the plate's 3-D keys: dem3d-fe's
        for name in _PLATE_3D:
            value = getattr(plate, name)
            if value is not None and value != 0.0:
                raise res.fail(f"{key}.{name}", f"{'null' if 'inertia' in name else '0'} on "
                               f"{level.name} (the plate's motion out of the bending plane "
                               "is the 3-D holder's: solver.model dem3d-fe)",
                               res.typed_or(f"{key}.{name}", value))
    elif guides.out_of_plane == "fixed":  # held in the plane with the tubes: no effect
        for name in _PLATE_3D:
            value = getattr(plate, name)
            if value is not None and value != 0.0:
                raise res.fail(f"{key}.{name}", f"{'null' if 'inertia' in name else '0'} with "
                               "guides.out_of_plane: fixed (the plate's z, tilt and twist are "
                               "held in the plane with the tubes)",
                               res.typed_or(f"{key}.{name}", value))
    held = [d for d in ("lateral", "rotation") if d in guides.top_fixed]
    if held:
        raise res.fail("guides.top_fixed", f"no {' or '.join(held)} with {key} (the plate "
                       f"carries the top ends' lateral and rotation DOF through "
                       f"{key}.lateral_stiffness and .rotational_stiffness; its limits are "
                       "those fixities): write top_fixed: [] or [axial]",
                       res.typed_or("guides.top_fixed", list(guides.top_fixed)))
    _check_elastic_guides(res, scene, offsets, f"{key}.mass", plate.mass)


def _check_elastic_guides(res: _Resolver, scene: Scene, offsets: list[float], key: str,
                          typed: Any) -> None:
    """``key`` models the elastic guides' structure: refused for a curved chain at a level
    whose guides are rigid (a straight chain loads no guide, so chain1d runs it as it is)."""
    for i, delta in enumerate(offsets):
        if delta == 0.0:
            continue
        level = registry.level_named(scene.solver.model, False, scene.guides.rigid,
                                     leaves_plane(scene))
        if "out_of_plane" in level.capabilities and key == "guides.tubes_per_side":
            continue  # the 3-D holder's tubes, rigid or bending (_check_holder_3d)
        if "beam_guides" not in level.capabilities or scene.guides.rigid:
            bending = [lv.name for lv in registry.LEVELS.values()
                       if "beam_guides" in lv.capabilities]
            raise res.fail(key, f"its default: it exists only where the guides are elastic "
                           f"({registry.either(bending)}, guides.rigid: false), and offsets[{i}] = "
                           f"{shown(res.typed_or(f'offsets[{i}]', delta))} runs at "
                           f"{level.name}" + (" with rigid guides" if scene.guides.rigid
                                               else ""), res.typed_or(key, typed))


def _lookup(tree: Mapping[str, Any], key: str) -> Any:
    for part in key.split("."):
        tree = tree[part]
    return tree


@dataclass(frozen=True)
class PerBead:
    """A per-bead key's list or pattern as read (``_Resolver._convert_per_bead``)."""

    form: str  # list | repeat | taper
    values: tuple  # the list, the repeated cell, or (first, ratio)
    typed: Any  # what the config gave


def _per_bead(res: _Resolver, key: str, value: Any, count: int) -> Any:
    """A per-bead key's value for ``count`` beads: the scalar as it is; a list of exactly
    ``count`` values, a repeated cell cut where the chain ends, or a taper (bead 1 ``first``,
    each next one ``ratio`` times the one before); one value where every bead's agrees (the
    scalar's run id and histories)."""
    if not isinstance(value, PerBead):
        return value
    if value.form == "list":
        if len(value.values) != count:
            expected = f"one value or a list of beads.count = {count} values"
            raise ConfigError(f"{res.fail(key, expected, value.typed)} "
                              f"({len(value.values)} values)")
        beads = value.values
    elif value.form == "repeat":
        cell = value.values
        beads = tuple(cell[k % len(cell)] for k in range(count))
    else:
        first, ratio = value.values
        beads = [first]
        for _ in range(count - 1):
            beads.append(beads[-1] * ratio)
        beads = tuple(beads)
        _check_taper(res, key, beads, value.typed)
    return beads[0] if all(b == beads[0] for b in beads) else beads


def _check_taper(res: _Resolver, key: str, beads: tuple[float, ...], typed: Any) -> None:
    """A taper's beads: each a positive finite value (q^(N-1) neither overflowing nor
    underflowing), the first outside the key's plausible range warned of (the last bead is
    as much a value of the key as ``first``)."""
    section, leaf = key.split(".")
    field = SCHEMA[section][leaf]
    for k, bead in enumerate(beads, 1):
        if not (math.isfinite(bead) and bead > 0.0):
            raise res.fail(f"{key}.taper", f"a ratio q giving every bead a positive finite "
                           f"{leaf} (first q^(k - 1); bead {k} of beads.count = {len(beads)} "
                           f"is {bead!r})", typed)
    if field.plausible is None:
        return
    low, high = (text_si(t, field.kind) for t in field.plausible)
    for k, bead in enumerate(beads, 1):
        if not low <= bead <= high:
            res.warnings[f"{key}.taper"] = (
                f"{res.name(key)}: bead {k} = {format_si(bead, field.kind)} (first x taper^"
                f"{k - 1}) is outside the plausible range {field.plausible[0]} - "
                f"{field.plausible[1]} for this key")
            return


def _bead_masses(scene_beads: dict, res: _Resolver, key: str) -> dict:
    """Beads whose radii or materials vary and whose mass the config did not give: each
    mass from its material's density, rho (4/3) pi R^3; otherwise as they are."""
    radius, material = scene_beads["radius"], scene_beads["material"]
    if not isinstance(res.typed.get(key), Default) or not (
            isinstance(radius, tuple) or isinstance(material, tuple)):
        return scene_beads
    n = scene_beads["count"]
    radii = radius if isinstance(radius, tuple) else (radius,) * n
    mats = material if isinstance(material, tuple) else (material,) * n
    rkey = key.removesuffix("mass") + "radius"

    def mass(r: float, m: Material) -> float:
        try:
            return m.density * 4.0 / 3.0 * math.pi * r**3
        except OverflowError:  # R^3 past floating range
            return math.inf

    masses = tuple(mass(r, m) for r, m in zip(radii, mats, strict=True))
    if not all(math.isfinite(m) and m > 0.0 for m in masses):
        k = next(k for k, m in enumerate(masses, 1) if not (math.isfinite(m) and m > 0.0))
        raise res.fail(rkey, "radii whose beads' masses rho (4/3) pi R^3 are positive and "
                       f"finite (bead {k}'s is not; or give beads.mass)",
                       res.typed_or(rkey, radius))
    return {**scene_beads, "mass": masses[0] if all(m == masses[0] for m in masses)
            else masses}


def _build(cls: type, res: _Resolver, tree: dict, materials: Mapping[str, Material],
           picks: Mapping[str, Any], key: str = "") -> Any:
    """One scene section from the resolved config, field by field: a setting takes its key's
    value (a matrix key its value in this scene, ``picks``), a material by name."""
    values = {}
    for f in dataclasses.fields(cls):
        spec = f.metadata.get("setting")
        if spec is None:
            if f.name in sections(cls):
                values[f.name] = _build(sections(cls)[f.name], res, tree, materials, picks,
                                        f"{key}{f.name}.")
            continue
        full_key = key + (spec.key or f.name)
        value = picks[full_key] if spec.many else _lookup(tree, full_key)
        if spec.per_bead:
            value = _per_bead(res, full_key, value, values["count"])
        if spec.kind == "material":
            value = (tuple(_material(res, f"{full_key}[{k}]", v, materials)
                           for k, v in enumerate(value, 1)) if isinstance(value, tuple)
                     else _material(res, full_key, value, materials))
            if isinstance(value, tuple) and all(m == value[0] for m in value):
                value = value[0]
        values[f.name] = value
    if cls is Beads:
        values = _bead_masses(values, res, f"{key}mass")
    return cls(**values)


def _resolve_autos(res: _Resolver, scene: Scene) -> Scene:
    """Each ``auto`` that has a rule (Field.resolve) set to the rule's value for the scene."""
    for path, key, spec in settings():
        if spec.resolve is not None and keys.get_path(scene, path) is None:
            try:
                scene = keys.replace_path(scene, path, spec.resolve(scene))
            except Unresolvable as exc:
                raise res.fail(key, str(exc), "auto") from None
    return scene


def _expand(res: _Resolver, t: dict, materials: Mapping[str, Material],
            replicas: bool = True) -> Iterable[Scene]:
    matrix_keys = [key for _, key, spec in settings() if spec.many]
    per_item = {f"{key}[{i}]" for key in matrix_keys for i in range(len(_lookup(t, key)))}
    common = tuple(w for key, w in res.warnings.items() if key not in per_item)
    base = []
    indexed = [list(enumerate(_lookup(t, key))) for key in matrix_keys]
    for combo in itertools.product(*indexed):
        picks = {key: value for key, (_, value) in zip(matrix_keys, combo, strict=True)}
        scene = _check_yield_pressures(res, _resolve_autos(res, _build(Scene, res, t,
                                                                       materials, picks)))
        scene = _convert_restitution(res, scene)
        own = tuple(res.warnings[k] for k in (f"{key}[{i}]" for key, (i, _) in
                                               zip(matrix_keys, combo, strict=True))
                    if k in res.warnings)
        tapered = tuple(w for key, w in res.warnings.items()  # _check_taper's, at _build
                        if key.endswith(".taper") and w not in common)
        base.append(scene.replace(warnings=common + tapered + own
                                  + _scene_warnings(res, scene)))
    res.offsets = t["offsets"]
    _check_scene(res, base[0], t["offsets"])
    for scene in base:
        _check_speed(res, scene)
    yield from base
    if replicas:
        yield from _replicas(base)


def _replicas(base: list[Scene]) -> Iterable[Scene]:
    """The replicas of the configured scenes ``base`` (analysis.replicas of them), after
    the whole matrix: a stopped sweep has every configured scene first."""
    if not base:
        return
    for k in range(1, base[0].analysis.replicas + 1):
        for scene in base:
            yield _replica(scene, k)


def _replica(scene: Scene, k: int) -> Scene:
    """Replica ``k`` of a configured scene: its impact speed perturbed k times."""
    v = scene.striker.impact_velocity * (1.0 + k * scene.analysis.replica_perturbation)
    return scene.replace(striker=dataclasses.replace(scene.striker, impact_velocity=v),
                         replica=k, replica_of=scene.run_id)


# solver.energy_tolerance above this lets a run gain more energy than the impact brought in
# before the guard stops it: the guard is effectively off.
ENERGY_GUARD_OFF_ABOVE = 1.0


def _given(res: _Resolver, key: str, role: str) -> bool:
    """Whether the config gave the per-role ``key`` for ``role`` (as a number or in a map)."""
    typed = [res.typed.get(k) for k in (key, f"{key}.{role}")]
    return any(v is not None and not isinstance(v, Default) for v in typed)


def _convert_restitution(res: _Resolver, scene: Scene) -> Scene:
    """contact.restitution into contact.alpha_n, role by role, by the role's law
    (contact_laws.alpha_for_restitution; docs/model.md section 2.9): Hertz-Tsuji's relation
    is the same at every speed and for every contact; a law whose e depends on the speed
    converts at the scene's impact speed on the role's first contact (steel_steel: the
    striker on bead 1; steel_guide: a bead on one tube). The run id holds the alpha_n."""
    contact = scene.contact
    if contact.restitution is None:
        return scene
    kinds = base.contact_kinds(scene)
    alphas = {}
    for role in CONTACT_ROLES:
        e = role_value(contact.restitution, role)
        alphas[role] = of_role(contact.alpha_n, role)
        if e is None:
            continue
        key = "contact.restitution" + ("" if res.typed.get("contact.restitution") is not None
                                       else f".{role}")
        if _given(res, "contact.alpha_n", role):
            raise res.fail(key, f"no contact.alpha_n for {role} as well (give its damping "
                           "one way)", res.typed_or(key, e))
        law = LAWS[contact.law(role)]
        if not law.needs_yield_pressure:  # speed- and contact-independent: one reference
            args = (1.0, 1.0, 1.0, None, e, 1.0)
        else:
            x = assemble(scene)  # the role's first contact: striker on bead 1, bead 1 on a tube
            kind, m_eff = ((kinds[0], float(x.m_eff[0])) if role == "steel_steel"
                           else (kinds[3], float(x.m_eff[x.count + 1])))
            args = (kind.radius, kind.modulus, m_eff, scene_yield_pressure(scene, role), e,
                    scene.striker.impact_velocity)
        try:
            # 10 digits: the relation's accuracy, and the id robust to scipy's last bits
            alphas[role] = float(f"{alpha_for_restitution(law.name, *args):.10g}")
        except ValueError as exc:
            raise res.fail(key, f"a coefficient of restitution {exc}",
                           res.typed_or(key, e)) from None
    values = set(alphas.values())
    alpha_n = values.pop() if len(values) == 1 else RoleValues(**alphas)
    return scene.replace(contact=dataclasses.replace(contact, alpha_n=alpha_n))


def _check_yield_pressures(res: _Resolver, scene: Scene) -> Scene:
    """Each role whose law needs a yield pressure has one (auto: a material's yield
    strength), checked before anything assembles the scene (the assembly builds the laws'
    rows with it)."""
    for role in CONTACT_ROLES:
        if LAWS[scene.contact.law(role)].needs_yield_pressure:
            try:
                scene_yield_pressure(scene, role)
            except Unresolvable as exc:
                raise res.fail("contact.yield_pressure", str(exc), "auto") from None
    return scene


def _check_laws(res: _Resolver, scene: Scene, offsets: list[float]) -> None:
    """Each role's normal law runs on the scene's level and, on that level's kernel, its
    integrator (the law's twin declares both); its yield pressure is checked at build
    (``_check_yield_pressures``)."""
    for role in CONTACT_ROLES:
        law = LAWS[scene.contact.law(role)]
        shown_law = f"contact.normal_law {law.name} ({role})"
        integrator = scene.solver.integrator
        for i, delta in enumerate(offsets):
            level = registry.level_named(scene.solver.model, delta == 0, scene.guides.rigid,
                                         leaves_plane(scene))
            kernel = histories.kernel_of(level)
            if role == "steel_guide" and kernel != histories.CHAIN1D and (
                    kernel not in law.guide_kernels):  # chain1d has no guide contacts
                raise res.fail("contact.normal_law", f"hertz for steel_guide on {level.name} "
                               f"(its bead-guide contacts run Hertz only; offsets[{i}] is "
                               f"{delta * 1e3:g} mm)", law.name)
            if kernel not in law.kernels:
                runs_on = [lv.name for lv in registry.LEVELS.values()
                           if histories.kernel_of(lv) in law.kernels]
                raise res.fail("contact.normal_law", f"hertz on {level.name} ({law.name} runs "
                               f"on {' and '.join(runs_on)} only; offsets[{i}] is "
                               f"{delta * 1e3:g} mm)", law.name)
            if integrator not in law.integrators[kernel]:
                allowed = " | ".join(sorted(law.integrators[kernel]))
                why = f" ({law.refused[integrator]})" if integrator in law.refused else ""
                raise res.fail("solver.integrator", f"{allowed} with {shown_law} on "
                               f"{level.name}{why}", integrator)


def _law_warnings(scene: Scene) -> tuple[str, ...]:
    """Thornton on the bead-guide role: at what force the guide contact yields (PTFE: a few
    newtons); in a tube holder, each tube's contact and, in the bending-plane model, the
    in-plane force it takes (the assembly's projected row: n cos(theta) times the tube's;
    dem3d-fe has no projected contact: each tube's own, with the exact R_eq)."""
    law = LAWS[scene.contact.law("steel_guide")]
    if not law.needs_yield_pressure:
        return ()
    p_y = scene_yield_pressure(scene, "steel_guide")  # known: _check_yield_pressures
    kind = base.contact_kinds(scene)[3]
    x = assemble(scene)
    p = law.params(kind.radius, kind.modulus, float(x.m_eff[x.count + 1]), 0.0, p_y)
    f_y = law.yield_force(p)
    g = scene.guides
    where, plane = "a bead-guide contact", ""
    if g.tubes_per_side > 1:
        where = (f"each tube's contact ({g.tubes_per_side} per side at "
                 f"{math.degrees(g.tube_angle):g} deg)")
        if not base.tracks_each_tube(scene):
            f_plane = min(law.yield_force(row) for row in x.params[x.guide, NORMAL_LAW])
            plane = f", an in-plane bead-guide force of {f_plane:.3g} N"
    return (f"contact.normal_law thornton on steel_guide: {where} yields at {f_y:.3g} N "
            f"(p_y = {p_y / 1e6:.3g} MPa){plane}, far below the chain's forces (PTFE yields "
            "at a few newtons), so nearly every guide contact is plastic",)


def _scene_warnings(res: _Resolver, scene: Scene) -> tuple[str, ...]:
    laws = _law_warnings(scene) + _sphere_density_warning(scene)
    tolerance = scene.solver.energy_tolerance
    if tolerance <= ENERGY_GUARD_OFF_ABOVE:
        return laws
    typed = res.typed_or("solver.energy_tolerance", tolerance)
    return (f"solver.energy_tolerance = {excerpt(str(typed), VALUE_EXCERPT)} turns the energy "
            f"guard effectively off: a run fails only once its energy has grown by more than "
            f"{tolerance:g} times the impact energy (above {ENERGY_GUARD_OFF_ABOVE:g}, more than "
            "the impact brought in; the default is 0.05)", *laws)


def _check_speed(res: _Resolver, scene: Scene) -> None:
    """The impact speed is derived (auto: sqrt(2 g h)): refuse a non-finite one with the key
    that produced it."""
    v = scene.striker.impact_velocity
    if math.isfinite(v) and v > 0:
        return
    if res.typed.get("striker.impact_velocity", "auto") == "auto":
        raise res.fail("striker.drop_height", "a height whose free-fall speed sqrt(2 g h) is "
                       "finite", res.typed_or("striker.drop_height", scene.striker.drop_height))
    raise res.fail("striker.impact_velocity", "a finite speed", v)


def _check_scene(res: _Resolver, scene: Scene, offsets: list[float]) -> None:
    """Checks between keys, on the first scene of the matrix (every section but the striker
    is the same in all) and each offset."""
    beads, guides, analysis = scene.beads, scene.guides, scene.analysis
    if guides.wall >= guides.radius:
        raise res.fail("guides.wall", f"a wall thinner than guides.radius "
                       f"({shown(res.typed_or('guides.radius', guides.radius))})",
                       res.typed_or("guides.wall", guides.wall))
    _check_level(res, scene.solver, offsets, guides.rigid)
    _check_sensor(res, scene)
    _check_far_end(res, scene)
    _check_striker_shape(res, scene)
    _check_probes(res, scene)
    _check_viscoelastic_use(res, scene)
    _check_holder(res, scene, offsets)
    _check_holder_3d(res, scene, offsets)
    _check_ties(res, scene, offsets)
    _check_laws(res, scene, offsets)
    if analysis.arrival_at >= analysis.window:
        raise res.fail("analysis.arrival_at", f"a time shorter than analysis.window "
                       f"({shown(res.typed_or('analysis.window', analysis.window))})",
                       res.typed_or("analysis.arrival_at", analysis.arrival_at))
    chain_height = geometry.chain_height(guides.shape, 0.0, beads.count, beads.radius)
    for i, delta in enumerate(offsets):
        typed = res.typed_or(f"offsets[{i}]", delta)
        # A half sine of N touching beads cannot bow out further than about a third of its
        # height before consecutive chords fold back; refuse long before that.
        if delta > 0.0 and beads.count < 2:
            raise res.fail(f"offsets[{i}]", "0 for a single bead (beads.count: 1 has no "
                           "chain to curve)", typed)
        if delta > 0.35 * chain_height:
            raise res.fail(f"offsets[{i}]",
                           f"an offset below {0.35 * chain_height * 1e3:.1f} mm for this chain",
                           typed)
        # centre line to the guide line (the tubes' axes, in the plane)
        reach = geometry.guide_reach(beads.largest_radius, guides.radius, guides.clearance,
                                     guides.tube_cos)
        if geometry.surely_unfolded(guides.shape, delta, beads.count, beads.radius, reach):
            continue  # the march's answer is known: no fold
        try:
            excess = geometry.fold_excess(guides.shape, delta, beads.count, beads.radius, reach)
        except (ArithmeticError, ValueError) as exc:  # a chain kilometres high, or more
            raise res.fail("beads.radius", "radii whose chain's curved shape can be computed "
                           f"({type(exc).__name__}: {excerpt(str(exc), VALUE_EXCERPT)} at "
                           f"offsets[{i}]; check the values outside their plausible range)",
                           res.typed_or("beads.radius", beads.radius)) from None
        if excess >= 0.0:
            limit = geometry.folding_offset(guides.shape, delta, beads.count, beads.radius,
                                            reach)
            raise res.fail(f"offsets[{i}]",
                           f"an offset below {limit * 1e3:.3g} mm for this chain (bent further, "
                           f"the {guides.shape} centre line turns tighter than the "
                           f"{reach * 1e3:.3g} mm from it to the guides' axes, and the inner "
                           "guide would fold over itself)", typed)


# --- what running the scenes would do (load_config) --------------------------------------------

# Each level's own dt, t_end, samples and histories: its Level.plan (models/*_plan.py).
SAMPLES_PER_CONTACT = 20  # solver.sample_rate: samples across the shortest contact
SAMPLES_PER_BENDING_PERIOD = 20  # solver.slow_sample_rate: per first guide bending period


def shortest_contact(scene: Scene) -> tuple[float, str]:
    """(duration, what) of the shortest contact the scene can have: the Hertz impact time
    (assembly.hertz_contact_time) of its striker on the top bead at the impact speed v, and of
    a bead on the next bead or on the sensor at the top bead's largest speed 2 M v / (M + m)
    (an elastic impact of the striker M on a free bead m)."""
    b, striker = scene.beads, scene.striker
    if not b.uniform:
        return _shortest_contact_of_rows(scene)
    v = striker.impact_velocity
    u = 2.0 * striker.mass / (striker.mass + b.mass) * v
    bead_pair = effective_modulus(b.material, b.material)
    candidates = [
        # R* of the assembly's striker row: R_1 for the flat face, R_s R_1 / (R_s + R_1)
        (hertz_contact_time(reduced_mass(striker.mass, b.mass), float(assemble(scene).r_eff[0]),
                            effective_modulus(b.material, striker.material), v),
         f"the {striker.mass * 1e3:g} g striker on the top bead at {v:.3g} m/s"),
        (hertz_contact_time(0.5 * b.mass, 0.5 * b.radius, bead_pair, u),
         f"a bead on the next at {u:.3g} m/s"),
        (hertz_contact_time(b.mass, b.radius, effective_modulus(b.material, scene.sensor), u),
         f"a bead on the sensor at {u:.3g} m/s"),
    ]
    return min(candidates)


def _shortest_contact_of_rows(scene: Scene) -> tuple[float, str]:
    """``shortest_contact`` of a chain of unequal beads, row by row of its assembly: the
    striker on bead 1 at v, every other chain contact at bead 1's largest speed."""
    x = assemble(scene)
    v = scene.striker.impact_velocity
    u = 2.0 * scene.striker.mass / (scene.striker.mass + float(x.mass[1])) * v
    out = []
    for row in range(x.count + 1):
        speed = v if row == 0 else u
        what = (f"the {scene.striker.mass * 1e3:g} g striker on the top bead at {v:.3g} m/s"
                if row == 0 else f"bead {row} on the sensor at {u:.3g} m/s" if row == x.count
                else f"bead {row} on bead {row + 1} at {u:.3g} m/s")
        out.append((hertz_contact_time(float(x.m_eff[row]), float(x.r_eff[row]),
                                       float(x.e_eff[row]), speed), what))
    return min(out)


def _as_tuple(value: Any) -> tuple:
    return value if isinstance(value, tuple) else (value,)


def minimum_sample_rate(scene: Scene) -> float:
    """Hz: SAMPLES_PER_CONTACT samples across the scene's shortest contact."""
    return SAMPLES_PER_CONTACT / shortest_contact(scene)[0]


def _label(i: int, scene: Scene) -> str:
    axes = "".join(f", {key} = {value:.4g}" if isinstance(value, float) else
                   f", {key} = {value}" for key, value in scene.axes)
    return (f"scene {i}: offset {scene.offset * 1e3:g} mm, striker "
            f"{scene.striker.mass * 1e3:g} g{axes}")


def check_runs(config: SweepConfig, res: _Resolver | None = None) -> None:
    """Refuse, before anything is built, a config whose runs would be wrong or wasteful: an
    output rate too low for its contacts, an explicit t_end before the analysis window's end,
    a dt past the output interval or the contact's stability limit, more steps than
    solver.max_steps, a store larger than solver.max_output_size."""
    if res is None:
        res = _Resolver(Origins(config.source))
        res.offsets = list(dict.fromkeys(scene.offset for scene in config.scenes))
    check_scenes(list(config.scenes), res, config.source)


def check_scenes(scenes: list[Scene], res: _Resolver, source: str, size: bool = True) -> int:
    """``check_runs`` on ``scenes`` (of one resolved config: ``res``); ``size``: the store
    size against solver.max_output_size too. Returns the histories' bytes."""
    scenes = list({scene.run_id: scene for scene in scenes}.values())
    if not scenes:
        return 0
    try:
        return _check_runs(scenes, res, size)
    except ConfigError:
        raise
    except (ArithmeticError, ValueError) as exc:  # a derived value out of floating range
        raise ConfigError(f"{source}: the scenes' time scales cannot be computed "
                          f"({type(exc).__name__}: {excerpt(str(exc), VALUE_EXCERPT)}); check "
                          "the values outside their plausible range") from None


def _check_runs(scenes: list[Scene], res: _Resolver, size: bool = True) -> int:
    solver = scenes[0].solver
    typed = res.typed_or
    _check_straight_only(res, solver, res.offsets)
    # an explicit dt
    if solver.dt is not None and solver.dt_check:
        interval = 1.0 / solver.sample_rate
        off = " (or solver.dt_check: off)"
        if solver.dt > interval * (1 + 1e-9):
            raise res.fail("solver.dt", f"at most the output interval 1 / solver.sample_rate = "
                           f"{si_text(interval, 's')}{off}", typed("solver.dt", solver.dt))
        if not registry.INTEGRATORS[solver.integrator].adaptive:
            limit, i = min((2.0 / base.max_contact_frequency(sc), i)
                           for i, sc in enumerate(scenes))
            if solver.dt > limit:
                raise res.fail("solver.dt", f"at most {limit:.3g} s, the stability limit "
                               f"2 / omega_max of {solver.integrator} on the stiffest contact "
                               f"oscillator ({_label(i, scenes[i])}){off}",
                               typed("solver.dt", solver.dt))
    # output rates
    need, i = max((minimum_sample_rate(sc), i) for i, sc in enumerate(scenes))
    if solver.sample_rate < need * (1 - 1e-12):
        duration, what = shortest_contact(scenes[i])
        raise res.fail("solver.sample_rate",
                       f"at least {si_text(need, 'Hz')} ({SAMPLES_PER_CONTACT} samples across "
                       f"the shortest contact, {si_text(duration, 's')}: {what}; "
                       f"{_label(i, scenes[i])})", typed("solver.sample_rate", solver.sample_rate))
    # the state histories: on the force samples, every k-th (models.base.state_every)
    state_rate = solver.state_sample_rate
    if state_rate is not None:
        if state_rate > solver.sample_rate * (1 + 1e-12):
            raise res.fail("solver.state_sample_rate", "at most solver.sample_rate "
                           f"({si_text(solver.sample_rate, 'Hz')}): the state is sampled on "
                           "the force samples", typed("solver.state_sample_rate", state_rate))
        if solver.integrator == "takahashi_imada":
            raise res.fail("solver.state_sample_rate", "null with solver.integrator: "
                           "takahashi_imada (its processed output holds no state record; "
                           "verlet or dopri5 record it)",
                           typed("solver.state_sample_rate", state_rate))
    # each scene's level's own dt, t_end, samples and histories (models/*_plan.py)
    plans = []
    for i, sc in enumerate(scenes):
        try:
            plans.append(run_plan(sc))
        except (ArithmeticError, ValueError) as exc:
            raise res.fail("solver.dt", f"a step this scene can be given ({_label(i, sc)}: "
                           f"{exc})", typed("solver.dt", "auto")) from None
    periods = [plan.guide_period for plan in plans if plan.guide_period > 0]
    if periods:
        slow_need = max(SAMPLES_PER_BENDING_PERIOD / period for period in periods)
        if min(solver.slow_sample_rate, solver.sample_rate) < slow_need * (1 - 1e-12):
            raise res.fail("solver.slow_sample_rate",
                           f"at least {si_text(slow_need, 'Hz')} ({SAMPLES_PER_BENDING_PERIOD} "
                           "samples per first bending period of the guides, estimated "
                           f"{si_text(SAMPLES_PER_BENDING_PERIOD / slow_need, 's')})",
                           typed("solver.slow_sample_rate", solver.slow_sample_rate))
    _check_state_rows(res, scenes, plans)
    _check_stable_step(res, scenes, plans)
    # the analysis window against an explicit t_end (a free end has no sensor force to
    # analyse: any record length)
    if solver.t_end is not None and not scenes[0].free_end:
        end, i = max((force_window_end(sc), i) for i, sc in enumerate(scenes))
        if solver.t_end < end:
            raise res.fail("solver.t_end",
                           f"at least {end * 1e3:.3g} ms, where the force analysis window closes "
                           f"(1.5 x the wave's transit estimate + analysis.window - "
                           f"analysis.arrival_at + 0.1 ms; {_label(i, scenes[i])})",
                           typed("solver.t_end", solver.t_end))
    # steps and store size
    total = 0
    largest = (-1, 0)  # (bytes, index) of the largest run
    for i, (sc, plan) in enumerate(zip(scenes, plans, strict=True)):
        if not (math.isfinite(plan.dt) and plan.dt > 0):
            raise res.fail(plan.dt_rule, f"a value giving a finite, positive dt "
                           f"({_label(i, sc)}: dt = {plan.dt:g} s)", _typed_rule(res, plan, sc))
        if plan.budgeted and plan.steps > solver.max_steps:
            hint = {"solver.dt": "set a larger solver.dt or a shorter solver.t_end",
                    "guides.elements": "the guides' finest element sets dt: use fewer "
                                       "guides.elements",
                    "solver.dt_safety": "set a larger solver.dt_safety or a shorter "
                                        "solver.t_end"}[plan.dt_rule]
            if solver.t_end is None and plan.dt_rule == "solver.dt_safety":
                hint = _t_end_cause(sc, plan)  # the physics makes the run long, not the step
            raise res.fail(plan.dt_rule, f"a value giving at most solver.max_steps = "
                           f"{solver.max_steps:,} steps ({_label(i, sc)} needs about "
                           f"{plan.steps:.3g}: t_end = {plan.t_end * 1e3:.4g} ms at dt = "
                           f"{plan.dt:.3g} s; {hint})", _typed_rule(res, plan, sc))
        total += plan.output_bytes
        largest = max(largest, (plan.output_bytes, i))
    if size:
        one_too_long = solver.t_end is None and largest[0] > solver.max_output_size
        _check_output_size(res, solver, total, len(scenes),
                           (scenes[largest[1]], plans[largest[1]]) if one_too_long else None)
    return total


def _check_state_rows(res: _Resolver, scenes: list[Scene], plans: list[RunPlan]) -> None:
    """solver.state_sample_rate so low that t_state holds the state at t = 0 alone (one
    row over the force record it samples: 10 Hz on the paper's 2 ms): a record of nothing
    that moved, refused with the rate that gives every scene two rows (rounded up, so that
    the rate as shown gives them)."""
    solver = scenes[0].solver
    if solver.state_sample_rate is None:
        return
    short = [(plan.samples["t"], i) for i, plan in enumerate(plans)
             if plan.samples.get("t_state", 2) < 2 and plan.samples["t"] >= 2]
    if not short:
        return
    samples, i = min(short)
    need = solver.sample_rate / (samples - 1)
    scale = 10.0 ** (math.floor(math.log10(need)) - 2)
    record = (samples - 1) * plans[i].strides["t"] * plans[i].dt
    raise res.fail("solver.state_sample_rate",
                   f"at least {si_text(math.ceil(need / scale) * scale, 'Hz')}, two state "
                   f"samples over the {si_text(record, 's')} force record the state is "
                   f"sampled on ({_label(i, scenes[i])}; below it the state at t = 0 alone)",
                   res.typed_or("solver.state_sample_rate", solver.state_sample_rate))


def _check_stable_step(res: _Resolver, scenes: list[Scene], plans: list[RunPlan]) -> None:
    """dt: auto of a fixed-step integrator past its stability limit 2 / omega_max on the
    stiffest contact oscillator, as an explicit solver.dt is refused: a solver.dt_safety so
    large that neither the output interval nor the guides hold the step (a stiff sensor cap,
    which the contact times behind the sample rate leave out) would run unstable; the slow
    phase's step (slow_multiple x dt) too."""
    solver = scenes[0].solver
    if solver.dt is not None or registry.INTEGRATORS[solver.integrator].adaptive:
        return
    for i, (sc, plan) in enumerate(zip(scenes, plans, strict=True)):
        limit = 2.0 / base.max_contact_frequency(sc)
        step = plan.dt * plan.slow_multiple
        if step <= limit:
            continue
        which = (f"the slow phase's step {plan.slow_multiple} x dt = {step:.3g} s"
                 if plan.slow_multiple > 1 else f"dt = {step:.3g} s")
        raise res.fail("solver.dt_safety",
                       f"a smaller value: {which} passes the stability limit 2 / omega_max = "
                       f"{limit:.3g} s of {solver.integrator} on the stiffest contact "
                       f"oscillator ({_label(i, sc)}; the default 1 keeps dt at most 1/200 "
                       "of its period, chain1d's 1/1000)", _typed_rule(res, plan, sc))


def _t_end_cause(scene: Scene, plan: RunPlan) -> str:
    """models.base.auto_t_end_cause with the guides' period of the scene's plan."""
    return base.auto_t_end_cause(scene, plan.guide_period)


def _check_output_size(res: _Resolver, solver: Solver, total: int, runs: int,
                       longest: tuple[Scene, RunPlan] | None = None) -> None:
    """``longest``: under t_end: auto, a scene whose run alone passes the limit: the refusal
    says what makes its t_end so long."""
    if total > solver.max_output_size:
        why = f"; {_t_end_cause(*longest)}" if longest is not None else ""
        raise res.fail("solver.max_output_size",
                       f"at least {si_text(total, 'B')}, the histories this sweep would store "
                       f"({runs} runs at solver.sample_rate = "
                       f"{si_text(solver.sample_rate, 'Hz')}, solver.slow_sample_rate = "
                       f"{si_text(solver.slow_sample_rate, 'Hz')}; raise it, or lower the rates "
                       f"or solver.t_end{why})", res.typed_or("solver.max_output_size", "1 GB"))


def _typed_rule(res: _Resolver, plan: RunPlan, scene: Scene) -> Any:
    if plan.dt_rule == "solver.dt":
        return res.typed_or("solver.dt", scene.solver.dt)
    if plan.dt_rule == "guides.elements":
        return res.typed_or("guides.elements", scene.guides.elements)
    return res.typed_or("solver.dt_safety", scene.solver.dt_safety)
