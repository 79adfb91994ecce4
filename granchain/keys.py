"""Key paths: the one map between a dotted config key and where a scene holds its value.

A config key (``contact.alpha_n``, ``materials.ptfe.youngs_modulus``) resolves to a
``KeyPath``: the scene's dotted field path, the key's declaration (``scene.Field``: its kind,
so its SI unit), its contact role (``contact.alpha_n.steel_guide``: one role of a per-role
key), the material it names (``materials.<name>.<property>``: every scene material of that
name) and a per-bead index. A KeyPath gets a value from a ``Scene`` or from a stored run's
scene JSON (as a dict) in the same form, the JSON's (a material as its name, a per-role value
whose roles differ as a role -> value map, a tuple as a list), and sets a value on a Scene
(``dataclasses.replace`` down the path). ``stored_keys`` turns a stored scene dict into its
config keys. Everything that maps keys, paths, units, roles or materials asks this module.

Indexed keys: ``beads.radius[k]`` is bead ``k`` of the beads numbered 1 to N from the striker
end, as the issue, the probes (``contact: k``, ``bead: k``) and a per-bead list's messages
number them (``[0]`` is refused); a position in any other list (``offsets[0]``) counts from 0.
Only the per-bead keys take an index (``PER_BEAD``: the settings declared ``per_bead``); a
scalar per-bead value is every bead's, and setting one bead of it gives a list (a list whose
values are all equal is the scalar again).

Layer: above units, errors and scene's declarations; below config, study, report and store.
"""

from __future__ import annotations

import dataclasses
import functools
import re
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from granchain.errors import GranchainError
from granchain.roles import RoleValues, role_value
from granchain.scene import (
    Field,
    Material,
    Scene,
    settings,
)
from granchain.units import DIMENSIONS, excerpt

MATERIALS = "materials"  # materials.<name>.<property>
_INDEXED = re.compile(r"(?P<key>[^\[\]]*)\[(?P<index>[^\[\]]*)\]")


_RAISE: Any = object()


class KeyPathError(GranchainError, ValueError):
    """An index the key does not take or the scene does not have; one line naming the key."""


# config key -> (dotted field path, Field), in declaration order (materials aside)
KEYS: dict[str, tuple[str, Field]] = {key: (path, spec) for path, key, spec in settings()}
# dotted field path -> config key
KEY_OF_PATH: dict[str, str] = {path: key for key, (path, _) in KEYS.items()}
# the scene's material fields (their paths) and the properties of a material
MATERIAL_PATHS: tuple[str, ...] = tuple(path for path, spec in KEYS.values()
                                        if spec.kind == "material")
# The config keys holding one value per bead (declared per_bead: a value, or a list of
# beads.count values in bead order); only these take an index.
PER_BEAD: tuple[str, ...] = tuple(key for key, (_, spec) in KEYS.items() if spec.per_bead)
MATERIAL_FIELDS: dict[str, Field] = {key: spec for _, key, spec in settings(Material)}


def get_path(obj: Any, path: str) -> Any:
    """The field at the dotted ``path`` of ``obj``, through nested sections."""
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def replace_path(obj: Any, path: str, value: Any) -> Any:
    """``obj`` with the field at the dotted ``path`` (through nested sections) set."""
    head, _, rest = path.partition(".")
    if rest:
        value = replace_path(getattr(obj, head), rest, value)
    return dataclasses.replace(obj, **{head: value})


def _stored_node(scene: Mapping[str, Any], path: str) -> Any:
    node: Any = scene
    for part in path.split("."):
        node = node[part]
    return node


def _as_stored(value: Any) -> Any:
    """A Scene's value in its stored JSON form."""
    if isinstance(value, Material):
        return value.name
    if isinstance(value, RoleValues) or (dataclasses.is_dataclass(value)
                                         and not isinstance(value, type)):
        return dataclasses.asdict(value)  # a per-role map, a force probe (scene.Probe)
    if isinstance(value, tuple):
        return [_as_stored(v) for v in value]
    return value


@dataclass(frozen=True)
class KeyPath:
    """Where a scene holds one config key's value, and what kind of value it is."""

    key: str  # as given: contact.alpha_n.steel_guide, beads.radius[3]
    field: Field  # its declaration (one role of a per-role key: without roles)
    path: str | None = None  # the scene's dotted field path; None: a material's property
    role: str | None = None  # one role of a per-role key
    material: str | None = None  # materials.<name>.<prop>: the name
    prop: str | None = None  # materials.<name>.<prop>: the property
    index: int | None = None  # a per-bead key's bead, numbered from 1 at the striker end

    @property
    def kind(self) -> str:
        return self.field.kind

    def _of_role(self, value: Any, role: str) -> Any:
        """A per-role value's entry for ``role``: a number as a float; a name (a normal law)
        or None (auto) as it is."""
        entry = role_value(value, role)
        return float(entry) if self.kind in DIMENSIONS and entry is not None else entry

    @property
    def unit(self) -> str:
        """The SI unit of the key's values ("" for a number, a count, a name)."""
        return DIMENSIONS.get(self.kind, ("",))[0]

    @property
    def base(self) -> str:
        """The key without its index."""
        return self.key.partition("[")[0]

    # --- a Scene ---

    def get(self, scene: Scene, materials: Mapping[str, Material] | None = None) -> Any:
        """The key's value in ``scene``, in the stored JSON's form. A material's property:
        of the scene's material of that name, else of ``materials[name]``; KeyError when
        neither has it."""
        if self.path is None:
            found = [m for m in _scene_materials(scene) if m.name == self.material]
            material = found[0] if found else (materials or {}).get(self.material)
            if material is None:
                raise KeyError(self.key)
            return _as_stored(getattr(material, self.prop))
        value = get_path(scene, self.path)
        if self.role is not None:
            return self._of_role(value, self.role)
        if self.index is not None:
            value = self._entry(value, scene.beads.count)
        return _as_stored(value)

    def set(self, scene: Scene, value: Any) -> Scene:
        """``scene`` with the key set to ``value`` (SI, as the Scene holds it: a Material
        for a material key). A material's property is set on every scene material of that
        name (KeyError when there is none); one role of a per-role key or one bead of a
        per-bead key keeps the others, and collapses to one value when all agree."""
        if self.path is None:
            if not any(m.name == self.material for m in _scene_materials(scene)):
                raise KeyError(self.key)
            for path in MATERIAL_PATHS:
                scene = replace_path(scene, path, _each(
                    get_path(scene, path),
                    lambda m: dataclasses.replace(m, **{self.prop: value})
                    if m.name == self.material else m))
            return scene
        if self.role is not None:
            roles = KEYS[self.base.rpartition(".")[0]][1].roles
            current = get_path(scene, self.path)
            values = {r: self._of_role(value, r) if r == self.role
                      else self._of_role(current, r) for r in roles}
            value = values[roles[0]] if len(set(values.values())) == 1 else RoleValues(**values)
        elif self.index is not None:
            count = scene.beads.count
            current = get_path(scene, self.path)
            self._entry(current, count)
            entries = list(current) if isinstance(current, tuple) else [current] * count
            entries[self.index - 1] = value
            value = entries[0] if all(e == entries[0] for e in entries) else tuple(entries)
        return replace_path(scene, self.path, value)

    # --- a stored scene (its JSON as a dict) ---

    def get_stored(self, scene: Mapping[str, Any], missing: Any = _RAISE) -> Any:
        """The key's value in a stored scene dict (``json.loads`` of a run's scene); equal
        to ``get`` on the Scene it was stored from. A material's property where the scene
        has no material of that name: ``missing`` (KeyError without it)."""
        if self.path is None:
            for path in MATERIAL_PATHS:
                for m in _each_stored(_stored_node(scene, path)):
                    if m.get("name") == self.material:
                        return m[self.prop]
            if missing is _RAISE:
                raise KeyError(self.key)
            return missing
        value = _stored_node(scene, self.path)
        if self.role is not None:
            return value[self.role] if isinstance(value, Mapping) else value
        if self.index is not None:
            value = self._entry(value, scene["beads"]["count"])
        if self.kind == "material":  # a material by its name, as in get
            return [m["name"] for m in value] if isinstance(value, list) else value["name"]
        return value

    def _entry(self, value: Any, count: int) -> Any:
        """Bead ``index``'s entry of a per-bead value (a scalar is every bead's)."""
        if not 1 <= self.index <= count:
            raise KeyPathError(f"{excerpt(self.key)}: expected a bead from 1 to {count} "
                               f"(beads.count is {count}; bead 1 is at the striker end), got "
                               f"{self.index}")
        return value[self.index - 1] if isinstance(value, (tuple, list)) else value


def _each(value: Any, change) -> Any:
    return tuple(change(v) for v in value) if isinstance(value, tuple) else change(value)


def _each_stored(node: Any) -> list[Mapping]:
    return list(node) if isinstance(node, list) else [node]


def _scene_materials(scene: Scene) -> Iterator[Material]:
    for path in MATERIAL_PATHS:
        value = get_path(scene, path)
        yield from value if isinstance(value, tuple) else (value,)


@functools.cache
def resolve(key: str, indexed: bool = True) -> KeyPath | None:
    """The KeyPath of dotted config ``key``; None when no config key is called so (or, with
    ``indexed`` false, when it has an index). A one-line KeyPathError for an index that is
    not a whole number or on a key without one value per bead."""
    base, index = key, None
    if "[" in key or "]" in key:
        m = _INDEXED.fullmatch(key)
        if not indexed or m is None or resolve(m["key"], indexed=False) is None:
            return None
        base, given = m["key"], f"[{excerpt(m['index'], 20)}]"
        if base not in PER_BEAD:
            raise KeyPathError(f"{excerpt(key)}: expected {base} without an index ({base} "
                               f"holds one value, not one per bead; per-bead keys: "
                               f"{', '.join(PER_BEAD)}), got {given}")
        if not re.fullmatch(r"0*[1-9][0-9]*", m["index"].strip()):
            raise KeyPathError(f"{excerpt(key)}: expected a bead number from 1 as the index "
                               f"(bead 1 is at the striker end), got {given}")
        index = int(m["index"])
    parts = base.split(".")
    if parts[0] == MATERIALS:
        if len(parts) != 3 or parts[2] not in MATERIAL_FIELDS:
            return None
        return KeyPath(key, _resolved(MATERIAL_FIELDS[parts[2]]), material=parts[1],
                       prop=parts[2])
    if base in KEYS:
        path, spec = KEYS[base]
        return KeyPath(key, _resolved(spec), path=path, index=index)
    head, _, role = base.rpartition(".")
    if head in KEYS and role in KEYS[head][1].roles:
        path, spec = KEYS[head]
        return KeyPath(key, _resolved(dataclasses.replace(spec, roles=())), path=path,
                       role=role)
    return None


def _resolved(spec: Field) -> Field:
    """``spec`` with a registry's choices listed (they are known once it is importable)."""
    if callable(spec.choices):
        return dataclasses.replace(spec, choices=spec.choices())
    return spec


def unit_of(key: str) -> str:
    """The SI unit of a dotted config key's values ("Pa" for materials.ptfe.youngs_modulus;
    "" for a number, a count, a name or an unknown key)."""
    try:
        kp = resolve(key)
    except KeyPathError:
        return ""
    return kp.unit if kp is not None else ""


def is_section(key: str) -> bool:
    """Whether ``key`` names a section of config keys (``contact``, ``guides.top_plate``)."""
    return first_key_under(key) is not None


def first_key_under(section: str) -> str | None:
    """The first config key under ``section``, in declaration order; None if none."""
    return next((k for k in KEYS if k.startswith(section + ".")), None)


def role_keys() -> list[str]:
    """Each role of each per-role key: contact.alpha_n.steel_steel, ..."""
    return [f"{key}.{role}" for key, (_, spec) in KEYS.items() for role in spec.roles]


def material_keys(names: Iterable[str], hashed_only: bool = False) -> list[str]:
    """materials.<name>.<property> of each of ``names``."""
    return [f"{MATERIALS}.{name}.{prop}" for name in names
            for prop, spec in MATERIAL_FIELDS.items() if spec.hashed or not hashed_only]


# --- a stored scene as config keys -----------------------------------------------------------


def flat_stored(scene: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Each leaf of a stored scene dict by its dotted path (sections, materials and per-role
    maps walked; a list is one leaf)."""
    out: dict[str, Any] = {}
    for k, v in scene.items():
        if isinstance(v, Mapping):
            out.update(flat_stored(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def stored_key(path: str, flat: Mapping[str, Any]) -> str:
    """The config key of the stored scene's leaf at ``path`` (``flat``: ``flat_stored``):
    a material's name is its material key (beads.material), its property
    materials.<name>.<property>; a role of a per-role map is that role's key; a field that
    no key sets keeps its path (replica)."""
    head, _, leaf = path.rpartition(".")
    if head in MATERIAL_PATHS:
        return KEY_OF_PATH[head] if leaf == "name" else \
            f"{MATERIALS}.{flat.get(f'{head}.name')}.{leaf}"
    return KEY_OF_PATH.get(path, path)


def stored_keys(scene: Mapping[str, Any],
                skip_paths: Iterable[str] = ()) -> dict[str, tuple[str, Any]]:
    """config key -> (path, value) of every leaf of a stored scene dict (``stored_key``),
    but those at ``skip_paths``; two materials of one name give one key (the first's)."""
    flat = flat_stored(scene)
    skip = set(skip_paths)
    out: dict[str, tuple[str, Any]] = {}
    for path, value in flat.items():
        if path not in skip:
            out.setdefault(stored_key(path, flat), (path, value))
    return out
