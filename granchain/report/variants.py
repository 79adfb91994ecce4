"""Parameter variants: runs of one store that differ in more than offset and striker mass.

Two sweeps of one matrix into one store (say the default and ``contact.alpha_n=0.05``)
give two runs per (offset, mass) cell. Their stored scenes differ in some other config
key; each distinct set of values of those keys is a *variant*, reported on its own and
labelled by its values ("contact.alpha_n = 0.05"). The comparison is on the stored scene
JSON (SI), the keys that enter the run id only (``granchain.scene.canonical``): leaving out
the matrix axes (offset, striker mass), the replica number and every unhashed field (name,
solver.max_steps, analysis.replicas, the warnings ...). A replica (its impact speed
perturbed) belongs to the variant of the scene it replicates.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from dataclasses import dataclass, field
from typing import Any

from granchain.keys import flat_stored, stored_key, unit_of
from granchain.scene import Probe, Scene, is_hashed, sections

# Field paths a variant never differs in: the run matrix's axes and the replica number.
MATRIX_PATHS = ("offset", "striker.mass", "replica")
# Perturbed in a replica; a replica's variant is its configured scene's.
REPLICA_PERTURBED = "striker.impact_velocity"


def _unhashed_paths(cls: type = Scene, prefix: str = "") -> set[str]:
    out = set()
    for f in dataclasses.fields(cls):
        if not is_hashed(f):
            out.add(prefix + f.name)
        elif f.name in sections(cls):
            out |= _unhashed_paths(sections(cls)[f.name], f"{prefix}{f.name}.")
    return out


EXCLUDED = frozenset(MATRIX_PATHS) | _unhashed_paths()
Signature = tuple[tuple[str, Any], ...]  # sorted (config key, value)


def _item(value: Any) -> Any:
    """A list item as a hashable value: a force probe ({place, index}: scene.Probe) by its
    label, another mapping as its sorted items."""
    if isinstance(value, dict):
        if set(value) == {"place", "index"}:
            return Probe(**value).label
        return tuple(sorted(value.items()))
    return value


def signature(scene: dict, replica: bool = False) -> Signature:
    """What makes a stored scene (its JSON, as a dict) one variant: config key -> value of
    every field that enters the run id, but the matrix axes and the replica number.
    ``replica``: also leave out the impact speed its replica perturbs."""
    skip = EXCLUDED | {REPLICA_PERTURBED} if replica else EXCLUDED
    flat = flat_stored(scene)
    out: dict[str, Any] = {}
    for path, value in flat.items():
        if path not in skip:  # two materials of one name: one key
            out.setdefault(stored_key(path, flat), tuple(_item(x) for x in value)
                           if isinstance(value, list) else value)
    return tuple(sorted(out.items()))


def format_value(value: Any, unit: str = "") -> str:
    """A value as a label shows it: numbers short but distinct, with their SI unit."""
    if isinstance(value, bool) or value is None:
        text = str(value).lower() if value is not None else "auto"
    elif isinstance(value, float):
        text = f"{value:.6g}" if float(f"{value:.6g}") == value else repr(value)
    elif isinstance(value, tuple):
        text = "[" + ", ".join(str(v) for v in value) + "]"
    else:
        text = str(value)
    return f"{text} {unit}" if unit and isinstance(value, (int, float)) and \
        not isinstance(value, bool) else text


def _order(value: Any) -> tuple:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (0, float(value) if math.isfinite(value) else math.inf, "")
    return (1, 0.0, "" if value is None else str(value))


@dataclass(frozen=True)
class Variants:
    """The variants of a set of runs: the keys they differ in and each run's label."""

    keys: tuple[str, ...]  # dotted config keys whose values differ, sorted
    labels: dict[str, str]  # run_id -> its variant's label ("" when there is one variant)
    order: tuple[str, ...]  # the labels, in order of their values
    # label -> its values of ``keys`` (SI, as the stored scenes hold them)
    values: dict[str, tuple] = field(default_factory=dict)

    @property
    def many(self) -> bool:
        return len(self.order) > 1

    def label(self, sig: Signature) -> str:
        """The label of any scene's signature: its values of the differing keys."""
        return label_of(self.keys, sig)

    def rank(self, label: str) -> int:
        return self.order.index(label) if label in self.order else len(self.order)

    def note(self) -> str:
        """The one line that says the runs are not one parameter set (empty if they are)."""
        if not self.many:
            return ""
        return (f"this store holds {len(self.order)} parameter variants, differing in "
                f"{', '.join(self.keys)}: each is reported on its own")


def label_of(keys: tuple[str, ...], sig: Signature) -> str:
    """"contact.alpha_n = 0.05": the values of ``keys`` in ``sig`` ("" without keys)."""
    values = dict(sig)
    return ", ".join(f"{k} = {format_value(values.get(k), unit_of(k))}" for k in keys)


# In a stored scene's JSON (Scene.to_json: compact, keys sorted), the values of fields a
# signature leaves out: top-level keys that occur once in a scene, and the striker's own
# (flat) fields before its material. A pattern that stops matching (a changed layout) only
# blanks less; a key found twice (a nested field of that name) blanks nothing.
_TOP_LEVEL_EXCLUDED = tuple(re.compile(rf'"{name}":(?:"[^"]*"|[^,}}]*)')
                            for name in ("offset", "replica", "replica_of"))
_STRIKER_MASS = re.compile(r'("striker":\{[^{}]*?"mass":)[^,}]*')
_STRIKER_SPEED = re.compile(r'("striker":\{[^{}]*?"impact_velocity":)[^,}]*')


def grouping_key(scene_json: str, replica: bool = False) -> str:
    """A key of a stored scene's JSON, without parsing it, that two scenes share only if
    their ``signature`` is the same: the text with the values of the matrix axes, the replica
    number and (``replica``) the perturbed impact speed blanked. Scenes of one sweep differ
    in those only, so a variant's runs share one key, and one parse serves them all."""
    key = scene_json
    for pattern in _TOP_LEVEL_EXCLUDED:
        key, found = pattern.subn("#", key)
        if found > 1:
            return scene_json
    key = _STRIKER_MASS.sub(r"\1#", key, count=1)
    return _STRIKER_SPEED.sub(r"\1#", key, count=1) if replica else key


def _signatures(attrs: dict[str, dict]) -> dict[str, tuple[bool, Signature]]:
    """run_id -> (is a replica, signature of its scene), one scene parsed per grouping key."""
    by_key: dict[tuple[bool, str], Signature] = {}
    out = {}
    for rid, a in attrs.items():
        replica = int(a.get("replica", 0) or 0) > 0
        text = a.get("scene") or ""
        key = (replica, grouping_key(text, replica))
        if key not in by_key:
            by_key[key] = signature(json.loads(text) if text else {}, replica=replica)
        out[rid] = (replica, by_key[key])
    return out


def find_variants(attrs: dict[str, dict]) -> Variants:
    """The variants among stored runs (run_id -> attributes with their ``scene`` JSON)."""
    base: dict[str, Signature] = {}
    replicas: dict[str, tuple[str, Signature]] = {}
    for rid, (replica, sig) in _signatures(attrs).items():
        if replica:
            replicas[rid] = (str(attrs[rid].get("replica_of", "")), sig)
        else:
            base[rid] = sig
    # a replica whose configured scene is not stored: matched on everything but its speed
    without_speed = {tuple(kv for kv in sig if kv[0] != REPLICA_PERTURBED): sig
                     for sig in base.values()}
    for rid, (of, sig) in replicas.items():
        base_sig = base.get(of) or without_speed.get(sig)
        if base_sig is None:
            base_sig = sig
        base[rid] = base_sig
    # Runs of a study (a matrix axis, an uncertainty draw) differ in the keys of their study
    # point, and in whatever those resolve (a drop height: the impact speed): variants are
    # the keys that differ among runs of one study point.
    by_point: dict[str, set[Signature]] = {}
    for rid, sig in base.items():
        by_point.setdefault(study_point(attrs.get(rid, {})), set()).add(sig)
    keys: set[str] = set()
    for sigs in by_point.values():
        keys |= _differing(sigs)
    distinct = set(base.values())
    differing = tuple(sorted(keys))
    by_sig = {sig: label_of(differing, sig) for sig in distinct}
    values = {label: tuple(_order(dict(sig).get(k)) for k in differing)
              for sig, label in by_sig.items()}
    order = tuple(sorted(set(by_sig.values()), key=lambda label: values[label]))
    return Variants(differing, {rid: by_sig[sig] for rid, sig in base.items()}, order,
                    {label: tuple(dict(sig).get(k) for k in differing)
                     for sig, label in by_sig.items()})


def _differing(sigs: set[Signature]) -> set[str]:
    """The keys whose values differ among ``sigs`` (a key absent from one of them too)."""
    if len(sigs) < 2:
        return set()
    every = {k for sig in sigs for k, _ in sig}
    return {k for k in every if len({dict(sig).get(k, "<absent>") for sig in sigs}) > 1}


def study_point(attrs: dict) -> str:
    """The study point of a stored run as text: its ``axes`` and ``draws`` attributes and
    its ``sample`` (empty strings outside a study)."""
    return "|".join(str(attrs.get(name, "") or "") for name in ("axes", "draws", "sample"))


def scene_signature(scene: Scene) -> Signature:
    """``signature`` of a configured scene expanded from a config (a planned run; a
    replica takes the label of the scene it replicates)."""
    return signature(json.loads(scene.to_json()))
