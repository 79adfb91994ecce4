"""The key-path service (granchain.keys): config key <-> scene path <-> kind and unit <-> role
<-> material, get and set on a Scene and get on a stored scene dict, per-bead indices."""

from __future__ import annotations

import dataclasses
import json

import pytest

from granchain import keys
from granchain.config import KNOWN_KEYS, SCHEMA, ConfigError, build_config
from granchain.keys import PER_BEAD, KeyPathError, resolve, stored_keys, unit_of
from granchain.roles import CONTACT_ROLES, RoleValues
from granchain.scene import (
    Material,
    Probe,
    settings,
)
from granchain.store import Store
from granchain.units import DIMENSIONS
from granchain.validation.compare import scene_differences
from tests.helpers_store import make_store
from tests.scenes import make_scene

BASE = make_scene({"beads.count": 4}, mass=14.1e-3)
OTHER = dataclasses.replace(BASE.beads.material, name="other", density=5000.0)


def _leaf_keys(schema, prefix=""):
    for k, v in schema.items():
        yield from _leaf_keys(v, f"{prefix}{k}.") if isinstance(v, dict) else [prefix + k]


def every_key() -> list[str]:
    """Each config key of config.SCHEMA, each role of a per-role key and each property of
    the scene's materials."""
    out = list(_leaf_keys(SCHEMA))
    out += [f"{k}.{role}" for k in out for role in resolve(k).field.roles]
    names = {m.name for m in keys._scene_materials(BASE)}
    return out + keys.material_keys(sorted(names))


def _another(kp, value):
    """A value of ``kp``'s kind, as a Scene holds it, that differs from ``value``."""
    kind = kp.kind
    if kind == "material":
        return OTHER
    if kind in ("choice",):
        return next(c for c in kp.field.choices if c != value)
    if kind == "bool":
        return not value
    if kind == "int":
        return value + 1
    if kind == "str":
        return value + "x"
    if kind == "dofs":
        return ("axial",) if tuple(value) != ("axial",) else ("lateral",)
    if kind == "prony":
        return ((1e6, 1e-3),)
    if kind == "frequency_band":
        return (1.0, 10.0)
    if kind == "probes":
        return (Probe("wall", 0), Probe("contact", 1))
    if kind == "lengths":
        return (0.1, 0.25)
    assert kind in DIMENSIONS, kind
    return 1.0 if value is None else 1.5 * value + 1.0


def _stored(value):
    if isinstance(value, Material):
        return value.name
    if isinstance(value, tuple):
        return json.loads(json.dumps(value, default=dataclasses.asdict))
    return value


@pytest.mark.parametrize("key", every_key())
def test_every_config_key_round_trips_through_its_path(key):
    """issue 23 item 5: every config key of config.SCHEMA (each role of a per-role key, each
    property of the scene's materials) resolves to a path whose key is itself; get, set a
    different value, get it back, set the old value back: the scene and its run id again."""
    kp = resolve(key)
    assert kp is not None and kp.key == key
    if kp.path is not None:
        assert keys.KEY_OF_PATH[kp.path] == kp.base if kp.role is None else \
            f"{keys.KEY_OF_PATH[kp.path]}.{kp.role}" == key
    old = kp.get(BASE)
    new = _another(kp, old)
    changed = kp.set(BASE, new)
    assert kp.get(changed) == _stored(new)
    assert changed != BASE
    # the old value as the Scene holds it (a Material, a tuple), not in the stored form
    held = getattr(next(m for m in keys._scene_materials(BASE) if m.name == kp.material),
                   kp.prop) if kp.path is None else keys.get_path(BASE, kp.path)
    back = kp.set(changed, held if kp.role is None else old)
    assert back == BASE and back.run_id == BASE.run_id


def test_the_stored_dict_get_equals_the_scene_get_for_a_stored_run(tmp_path):
    """issue 23 item 5: for runs read back from a store (a per-role key whose roles differ,
    a viscoelastic guide material), every key's value from the stored scene JSON equals its
    value from the Scene the run was built from; and stored_keys names every leaf by its
    config key, a material's property as materials.<name>.<property>."""
    extra = {"contact": {"alpha_n": {"steel_steel": 0.02, "steel_guide": 0.5}},
             "guides": {"material": "ptfe_viscoelastic"}}
    path = make_store(tmp_path / "s.h5", offsets_mm=(0.0,), masses_g=(14.1, 113.0),
                      extra=extra)
    scenes = {s.run_id: s for s in build_config({
        "name": "synthetic", "offsets": ["0.0 mm"], "striker": {"masses": ["14.1 g", "113.0 g"]},
        **extra}).scenes}
    store = Store(path)
    checked = 0
    for run_id in store.run_attrs():
        stored, scene = store.run(run_id).scene, scenes[run_id]
        names = {m.name for m in keys._scene_materials(scene)}
        for key in [*_leaf_keys(SCHEMA), *keys.role_keys(), *keys.material_keys(names)]:
            kp = resolve(key)
            assert kp.get_stored(stored) == kp.get(scene), key
            checked += 1
        assert resolve("contact.alpha_n").get_stored(stored) == {"steel_steel": 0.02,
                                                                 "steel_guide": 0.5}
        flat = stored_keys(stored)
        assert flat["materials.ptfe_viscoelastic.loss_factor"][1] == 0.1
        assert flat["contact.alpha_n.steel_guide"] == ("contact.alpha_n.steel_guide", 0.5)
        assert flat["guides.material"] == ("guides.material.name", "ptfe_viscoelastic")
        assert flat["striker.masses"][0] == "striker.mass"
    assert checked == 2 * len([*_leaf_keys(SCHEMA), *keys.role_keys(), *keys.material_keys(
        ["steel_440c", "ptfe_viscoelastic"])])


def test_units_agree_with_the_schema_kinds():
    """issue 23 item 5: each key's SI unit is its declared kind's (units.DIMENSIONS), a role
    of a per-role key and an indexed per-bead key the unit of their key; a material property
    its property's; a count, a name or an unknown key none."""
    for key in KNOWN_KEYS:
        if key.startswith("materials.<name>."):
            continue
        kind = resolve(key).kind
        assert unit_of(key) == DIMENSIONS.get(kind, ("",))[0], key
    assert [unit_of(k) for k in ("offsets", "striker.masses", "beads.radius[3]",
                                 "materials.ptfe.youngs_modulus", "materials.x.density",
                                 "contact.alpha_n.steel_guide", "solver.sample_rate",
                                 "beads.count", "beads.material", "no.such.key",
                                 "solver.dt[3]")] == \
        ["m", "kg", "m", "Pa", "kg/m**3", "", "Hz", "", "", "", ""]


def test_a_per_role_key_sets_one_role_and_collapses_when_they_agree():
    """issue 23 item 5: setting one role keeps the other; equal roles are one float again,
    the scalar's run id (as the config reads a map of equal values); the config's own
    reading of that role gives the same scene."""
    kp = resolve("contact.alpha_n.steel_guide")
    assert (kp.role, kp.path, kp.field.roles) == ("steel_guide", "contact.alpha_n", ())
    changed = kp.set(BASE, 0.5)
    assert changed.contact.alpha_n == RoleValues(steel_steel=0.01, steel_guide=0.5)
    assert changed.run_id == make_scene({"beads.count": 4, "contact.alpha_n.steel_guide": 0.5},
                                        mass=14.1e-3).run_id
    assert [resolve(f"contact.alpha_n.{r}").get(changed) for r in CONTACT_ROLES] == [0.01, 0.5]
    again = kp.set(changed, 0.01)
    assert again.contact.alpha_n == 0.01 and again.run_id == BASE.run_id


def test_a_material_property_is_set_on_every_material_of_that_name():
    """issue 23 item 5: materials.<name>.<property> sets the property of every scene material
    of that name (beads, striker, sensor: steel_440c), as the config's override does."""
    kp = resolve("materials.steel_440c.density")
    changed = kp.set(BASE, 7900.0)
    assert {changed.beads.material.density, changed.striker.material.density,
            changed.sensor.density, changed.guides.material.density} == {7900.0, 4302.0}
    config = make_scene({"beads.count": 4, "materials.steel_440c.density": 7900.0},
                        mass=14.1e-3)
    assert changed == config and changed.run_id == config.run_id
    missing = resolve("materials.nothing.density")
    with pytest.raises(KeyError):
        missing.get(BASE)
    with pytest.raises(KeyError):
        missing.set(BASE, 1.0)
    assert missing.get_stored(json.loads(BASE.to_json()), missing=None) is None
    assert missing.get(BASE, {"nothing": OTHER}) == OTHER.density


def test_an_indexed_per_bead_key_gets_and_sets_one_bead():
    """issue 23 item 5: beads.radius[k] is bead k, numbered from 1 at the striker end (as
    probes number them): a scalar is every bead's; setting one bead gives a list of
    beads.count values in bead order, stored as a JSON list that the stored get reads the
    same; setting it back to the others' value is the scalar again, the same run id."""
    r = BASE.beads.radius
    kp = resolve("beads.radius[3]")
    assert (kp.base, kp.index, kp.path, kp.unit) == ("beads.radius", 3, "beads.radius", "m")
    assert [resolve(f"beads.radius[{k}]").get(BASE) for k in range(1, 5)] == [r] * 4
    changed = kp.set(BASE, 5e-3)
    assert changed.beads.radius == (r, r, 5e-3, r)  # bead 3 is the third from the striker
    stored = json.loads(changed.to_json())
    assert stored["beads"]["radius"] == [r, r, 5e-3, r]
    assert [resolve(f"beads.radius[{k}]").get_stored(stored) for k in range(1, 5)] == \
        [resolve(f"beads.radius[{k}]").get(changed) for k in range(1, 5)] == [r, r, 5e-3, r]
    assert resolve("beads.radius").get(changed) == [r, r, 5e-3, r]
    back = kp.set(changed, r)
    assert back.beads.radius == r and back == BASE and back.run_id == BASE.run_id
    material = resolve("beads.material[1]").set(BASE, OTHER)
    assert material.beads.material == (OTHER, *[BASE.beads.material] * 3)
    assert resolve("beads.material[1]").get(material) == "other"
    assert resolve("beads.material[2]").get_stored(json.loads(material.to_json())) == \
        "steel_440c"
    assert resolve("beads.material").get_stored(json.loads(material.to_json())) == \
        resolve("beads.material").get(material) == ["other", *["steel_440c"] * 3]


def test_indexed_keys_round_trip_bead_by_bead_from_1():
    """issue 23 item 5: every bead k = 1..N of every per-bead key round-trips set -> get ->
    stored get, and bead k of the list a config gives is beads.radius[k] (the config's own
    message for a bad entry names the same k)."""
    radii = (1e-3, 2e-3, 3e-3, 4e-3)
    scene = BASE
    for k, value in enumerate(radii, 1):
        scene = resolve(f"beads.radius[{k}]").set(scene, value)
    assert scene.beads.radius == radii
    stored = json.loads(scene.to_json())
    assert [resolve(f"beads.radius[{k}]").get(scene) for k in range(1, 5)] == \
        [resolve(f"beads.radius[{k}]").get_stored(stored) for k in range(1, 5)] == list(radii)
    config = build_config({"beads": {"count": 4, "radius": ["1 mm", "2 mm", "3 mm", "4 mm"]}},
                          "<t>")
    assert [resolve(f"beads.radius[{k}]").get(config.scenes[0]) for k in range(1, 5)] == \
        pytest.approx(list(radii))
    with pytest.raises(ConfigError) as exc:
        build_config({"beads": {"count": 4, "radius": ["1 mm", "2 mm", "-3 mm", "4 mm"]}},
                     "<t>")
    assert str(exc.value) == "<t>: beads.radius[3]: expected a positive value, got '-3 mm'"


def test_per_bead_keys_are_the_settings_declared_per_bead():
    """issue 23 item 5: keys.PER_BEAD follows from the scene's declarations (Field.per_bead),
    not a list kept by hand."""
    assert PER_BEAD == tuple(key for _, key, spec in settings() if spec.per_bead) == \
        ("beads.radius", "beads.mass", "beads.material")


@pytest.mark.parametrize(("key", "message"), [
    ("solver.dt[3]", "solver.dt[3]: expected solver.dt without an index (solver.dt holds one "
                     "value, not one per bead; per-bead keys: beads.radius, beads.mass, "
                     "beads.material), got [3]"),
    ("contact.alpha_n.steel_guide[0]", "contact.alpha_n.steel_guide[0]: expected "
     "contact.alpha_n.steel_guide without an index (contact.alpha_n.steel_guide holds one "
     "value, not one per bead; per-bead keys: beads.radius, beads.mass, beads.material), "
     "got [0]"),
    ("beads.radius[x]", "beads.radius[x]: expected a bead number from 1 as the index (bead 1 "
                        "is at the striker end), got [x]"),
    ("beads.radius[-1]", "beads.radius[-1]: expected a bead number from 1 as the index (bead "
                         "1 is at the striker end), got [-1]"),
    ("beads.radius[0]", "beads.radius[0]: expected a bead number from 1 as the index (bead 1 "
                        "is at the striker end), got [0]"),
])
def test_an_index_a_key_does_not_take_is_one_line_naming_the_key(key, message):
    """issue 23 item 5: an index on a key of one value, or an index that is not a whole
    number, is refused in one line naming the key."""
    with pytest.raises(KeyPathError) as exc:
        resolve(key)
    assert str(exc.value) == message


@pytest.mark.parametrize("index", [5, 40])
def test_an_index_past_the_last_bead_is_one_line_naming_the_key(index):
    """issue 23 item 5: an index the scene's chain does not have is refused in one line
    naming the key and the beads it has, on a Scene and on a stored scene alike."""
    kp = resolve(f"beads.mass[{index}]")
    message = (f"beads.mass[{index}]: expected a bead from 1 to 4 (beads.count is 4; bead 1 is "
               f"at the striker end), got {index}")
    for call in (lambda: kp.get(BASE), lambda: kp.set(BASE, 1.0),
                 lambda: kp.get_stored(json.loads(BASE.to_json()))):
        with pytest.raises(KeyPathError) as exc:
            call()
        assert str(exc.value) == message


def test_unknown_keys_resolve_to_none():
    """issue 23 item 5: a key no config key is called so resolves to None (each caller
    words its own refusal), a section too; without ``indexed`` an indexed key is unknown."""
    for key in ("beads", "contact.friction", "no.such", "materials.ptfe", "materials.ptfe.name",
                "materials.ptfe.density.x", "contact.alpha_n.steel_wood", "beads.radius[",
                "beads.radius[1][2]"):
        assert resolve(key) is None, key
    assert resolve("beads.radius[1]", indexed=False) is None
    assert keys.is_section("contact.friction") and not keys.is_section("contact.alpha_n")
    assert keys.first_key_under("contact") == "contact.alpha_n"


def test_scene_differences_name_a_material_property_by_its_config_key():
    """issue 23 item 5: two stored scenes that differ in a material's property differ in
    materials.<name>.<property>, the column a data file would add (before the key service
    the validation's flattener named the field path, beads.material.density, which is no
    config key); a material of another name differs in its material keys."""
    a = json.loads(BASE.to_json())
    denser = json.loads(resolve("materials.steel_440c.density").set(BASE, 7900.0).to_json())
    assert scene_differences(a, denser) == ["materials.steel_440c.density"]
    other = dataclasses.replace(BASE, guides=dataclasses.replace(BASE.guides, material=OTHER))
    assert set(scene_differences(a, json.loads(other.to_json()))) == {
        "guides.material", *(f"materials.ptfe.{p}" for p in (
            "density", "youngs_modulus", "poisson_ratio", "yield_strength"))}
