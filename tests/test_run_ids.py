"""Run ids survive new keys: the id hashes the resolved scene without the keys at their
neutral value, so a key added at its neutral value changes no id, while every setting that
changes a run's result still tells two scenes apart (docs/store.md, "Run ids")."""

from __future__ import annotations

import dataclasses
import math

import pytest

from granchain import scene as scene_module
from granchain.config import build_config, load_config
from granchain.scene import (
    NO_NEUTRAL,
    NOT_HASHED,
    NUMERICS_VERSION,
    RUN_ID_VERSION,
    canonical,
    settings,
)
from tests.test_config import PAPER, with_declaration

NEW_KEY_PROBE = """
import json
from granchain.config import load_config
paper, on = load_config(PAPER), load_config(PAPER, [{override!r}])
print(json.dumps({{"ids": [s.run_id for s in paper.scenes],
                  "ids_set": [s.run_id for s in on.scenes],
                  "value": getattr(paper.scenes[0].{section}, "probe")}}))
"""


@pytest.mark.parametrize("section, line, override, value", [
    ("Solver", 'probe: bool = setting("bool", False)', "solver.probe=true", False),
    # a key whose default is an ``auto`` the config resolves: its neutral is that rule
    ("Guides", 'probe: int = setting("int", "auto", auto=True, '
               'resolve=lambda scene: 2 * scene.beads.count)', "guides.probe=7", 42),
])
def test_a_key_added_at_its_neutral_value_keeps_every_paper_id(tmp_path, section, line,
                                                              override, value):
    got = with_declaration(tmp_path, section, line, NEW_KEY_PROBE.format(
        override=override, section=section.lower()))
    paper = [s.run_id for s in load_config(PAPER).scenes]
    assert got["value"] == value  # the key reached the scene, at its default
    assert got["ids"] == paper
    assert len(set(got["ids_set"])) == len(paper) and not set(got["ids_set"]) & set(paper)


def _scene(**keys):
    """The paper's scene at 113 g, straight, with config ``keys`` (``a__b`` for a.b) set; the
    first of its replicas."""
    raw: dict = {"striker": {"masses": ["113 g"]}}
    for key, v in keys.items():
        node = raw
        *parents, leaf = key.split("__")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = v
    return build_config(raw).scenes[0]


def _other(key: str, value, kind: str):
    """A valid value of the key other than ``value`` (the default scene's)."""
    others = {"solver.model": "chain1d", "solver.integrator": "dopri5", "solver.dt": 1e-7,
              "solver.t_end": 5e-3, "solver.max_wall_time": 10.0, "guides.elements": 40,
              "striker.impact_velocity": 0.5, "guides.bottom_fixed": ["axial", "lateral"],
              "guides.top_fixed": ["lateral", "rotation"], "guides.wall": 1e-3,
              "guides.clearance": 1e-5, "guides.rayleigh_alpha": 10.0,
              "guides.rayleigh_beta": 1e-7, "beads.material": "ptfe",
              "striker.material": "ptfe", "sensor.material": "ptfe", "guides.material":
              "steel_440c", "analysis.arrival_fraction": 0.1,
              "sensor.stiffness": 1e9, "sensor.cap_mass": 5.2e-3,
              "analysis.sensor_bandwidth": 36e3, "analysis.signal": "transducer",
              "sensors": ["wall", {"contact": 3}],
              "contact.yield_pressure": 2e9, "solver.state_sample_rate": 1e5,
              # issue 24 item 5
              "far_end": "free", "striker.shape": "sphere", "striker.radius": 9.4e-3,
              "gravity_angle": 0.5, "striker.precompression": 10.0}
    others.update({"guides.top_plate.mass": 0.2, "guides.top_plate.inertia": 1e-4,
                   "guides.tube_angle": 0.7, "guides.top_plate.lateral_stiffness": 1e4,
                   "guides.top_plate.rotational_stiffness": 10.0,
                   "guides.top_slide_force": 5.0, "guides.top_slide_stiffness": 1e7})
    # issue 26: the 3-D holder's keys
    others.update({"guides.out_of_plane": "free", "beads.out_of_plane.amplitude": 1e-6})
    # issue 26 item 1: the top plate's keys out of the plane (dem3d-fe)
    others.update({"guides.top_plate.tilt_inertia": 2e-4, "guides.top_plate.twist_inertia": 3e-4,
                   "guides.top_plate.out_of_plane_stiffness": 1e4,
                   "guides.top_plate.tilt_stiffness": 10.0,
                   "guides.top_plate.twist_stiffness": 10.0})
    others["guides.ties.stiffness"] = 1e5  # issue 26 item 1: the ties between a side's tubes
    others["guides.ties.positions"] = [0.1, 0.25]
    if key in others:
        return others[key]
    if kind == "bool":
        return not value
    if kind == "choice":
        return {"sine": "arc", "lumped": "consistent", "incremental": "total",
                "keep": "subtract", "hertz": "thornton"}[value]
    if kind == "int":
        return value + 1
    return value * 1.5


# keys valid only together with others (issue 15: a holder's tubes and angle; a top plate's
# mass, inertia and free top ends; the sensor's spring and cap; a transducer's bandwidth)
_PLATE = {"guides__top_plate__mass": 0.2, "guides__top_plate__inertia": 1e-4,
          "guides__top_fixed": []}
COMPANIONS = {"guides.tube_angle": {"guides__tubes_per_side": 2},
              "guides.tubes_per_side": {"guides__tube_angle": 0.5},
              "guides.top_plate": _PLATE,
              "guides.top_slide_force": {"guides__top_fixed": []},
              "sensor.stiffness": {"sensor__cap_mass": 5.2e-3},
              "sensor.cap_mass": {"sensor__stiffness": 1e9},
              "analysis.sensor_bandwidth": {"analysis__signal": "transducer"},
              # issue 23 item 2: p_y is in the id only where a Thornton law uses it
              "contact.yield_pressure": {"contact__normal_law": "thornton"},
              # issue 24 item 5: a free end settles nothing; a sphere has a radius
              "far_end": {"solver__settle": False},
              "striker.shape": {"striker__radius": 9.4e-3},
              "striker.radius": {"striker__shape": "sphere"},
              # issue 26: the 3-D holder is four tubes
              "guides.out_of_plane": {"guides__tubes_per_side": 2, "guides__tube_angle": 0.5},
              "beads.out_of_plane.amplitude": {"guides__tubes_per_side": 2,
                                               "guides__tube_angle": 0.5}}
# issue 26 item 1: the plate's keys out of the plane are dem3d-fe's (the 3-D holder)
COMPANIONS.update({f"guides.top_plate.{name}": {
    **_PLATE, "guides__tubes_per_side": 2, "guides__tube_angle": 0.5,
    "guides__out_of_plane": "free"} for name in ("tilt_inertia", "twist_inertia",
                                                 "out_of_plane_stiffness", "tilt_stiffness",
                                                 "twist_stiffness")})
# issue 26 item 1: the ties are dem3d-fe's on free tubes, a count with a stiffness
_FREE = {"guides__tubes_per_side": 2, "guides__tube_angle": 0.5, "guides__out_of_plane": "free"}
COMPANIONS.update({"guides.ties.count": {**_FREE, "guides__ties__stiffness": 1e5},
                   "guides.ties.stiffness": {**_FREE, "guides__ties__count": 1},
                   "guides.ties.positions": {**_FREE, "guides__ties__stiffness": 1e5}})

HASHED_KEYS = [(key, spec.kind) for path, key, spec in settings()
               if spec.hashed and not spec.many and key != "name"]


@pytest.mark.parametrize("key, kind", HASHED_KEYS)
def test_every_setting_tells_two_scenes_apart_and_its_default_written_out_does_not(key, kind):
    base = _scene()
    path, spec = next((p, f) for p, k, f in settings() if k == key)
    value = base
    for part in path.split("."):
        value = getattr(value, part)
    other = _other(key, value, kind)
    companions = COMPANIONS.get(key, COMPANIONS.get(key.rsplit(".", 1)[0] if key.startswith(
        "guides.top_plate.") else key, {}))
    assert _scene(**{**companions, key.replace(".", "__"): other}).run_id != base.run_id, key
    written = {tuple: lambda v: [p.config_value for p in v] if key == "sensors" else list(v),
               type(None): lambda _: "auto" if spec.auto else None,
               type(base.sensor): lambda material: material.name}
    explicit = written.get(type(value), lambda v: v)(value)  # as a config would write it
    assert _scene(**{key.replace(".", "__"): explicit}).run_id == base.run_id, key


def test_auto_and_the_value_it_resolves_to_share_an_id():
    base = _scene()
    assert base.guides.elements == 60
    assert _scene(guides__elements=60).run_id == _scene(guides__elements="auto").run_id == \
        base.run_id
    assert _scene(guides__elements=40).run_id != base.run_id
    v0 = math.sqrt(2 * 9.81 * 0.01)
    assert _scene(striker__impact_velocity=v0).run_id == base.run_id
    assert _scene(striker__impact_velocity=v0 * (1 + 1e-15)).run_id != base.run_id
    # without gravity the auto rule does not apply: an explicit speed is always in the id
    weightless = _scene(gravity=0.0, striker__impact_velocity=v0)
    assert "striker.impact_velocity" in canonical(weightless)
    # dt and t_end are resolved by the models: the id holds the rule "auto", not its value
    assert "solver.dt" not in canonical(base)
    assert _scene(solver__dt=1e-7).run_id != base.run_id


def test_a_paper_scene_hashes_its_matrix_axes_materials_and_versions_only():
    scene = load_config(PAPER).scenes[20]
    form = canonical(scene)
    assert form["offset"] == scene.offset and form["striker.mass"] == scene.striker.mass
    assert (form["numerics"], form["run_id_version"]) == (NUMERICS_VERSION, RUN_ID_VERSION) \
        == (NUMERICS_VERSION, 2)
    materials = {k for k in form if k.split(".")[-1] in ("name", "youngs_modulus",
                                                         "poisson_ratio", "density")}
    assert len(materials) == 16  # beads, striker, sensor, guides: name and three properties
    assert set(form) - materials == {"offset", "striker.mass", "numerics", "run_id_version"}


def test_the_paper_matrix_offsets_integrators_and_replicas_stay_apart():
    paper = load_config(PAPER).scenes
    assert len({s.run_id for s in paper}) == 52
    assert _scene(offsets=[0.0114]).run_id != _scene(offsets=[0.0241]).run_id
    ids = {i: _scene(solver__integrator=i).run_id for i in ("verlet", "dopri5",
                                                             "takahashi_imada")}
    assert len(set(ids.values())) == 3
    cfg = build_config({"striker": {"masses": ["14.1 g", "113 g"]},
                        "analysis": {"replicas": 2}})
    assert len({s.run_id for s in cfg.scenes}) == 6
    replica = cfg.scenes[2]
    assert replica.replica == 1 and replica.replica_of == cfg.scenes[0].run_id
    # the replica number is hashed as well as the perturbed speed
    same_speed = dataclasses.replace(cfg.scenes[0], replica=1)
    assert same_speed.run_id != cfg.scenes[0].run_id


@pytest.mark.parametrize("key, value", [("name", "other"), ("solver__max_steps", 1000),
                                        ("solver__dt_check", False),
                                        ("solver__max_output_size", 1e12),
                                        ("solver__max_overlap_ratio", 0.2),
                                        ("analysis__replicas", 3),
                                        ("analysis__replica_perturbation", 1e-6)])
def test_keys_that_shape_a_sweep_leave_the_id(key, value):
    """Guards and sweep shape: changing them re-runs nothing."""
    assert _scene(**{key: value}).run_id == _scene().run_id
    assert set(NOT_HASHED) == {"name", "solver.max_steps", "solver.dt_check",
                               "solver.max_output_size", "solver.max_overlap_ratio",
                               "analysis.replicas", "analysis.replica_perturbation",
                               # issue 23 item 2: the id holds the alpha_n it converts into
                               "contact.restitution"}


# The neutral values of the keys of run id version 2, frozen: they are the defaults these keys
# had then. Changing a default leaves the key's neutral value here (write it as ``neutral=``
# beside the key) and bumps NUMERICS_VERSION; a new key adds its own.
FROZEN_NEUTRALS = {
    "gravity": 9.81, "beads.count": 21, "beads.radius": 0.00953, "beads.mass": 0.0282,
    "striker.diameter": 0.0191, "striker.drop_height": 0.01, "striker.impact_velocity": "auto",
    "guides.radius": 0.00635, "guides.wall": 0.0, "guides.elements": "auto",
    "guides.shape": "sine", "guides.clearance": 0.0, "guides.rigid": False,
    "guides.mass_matrix": "lumped", "guides.rayleigh_alpha": 0.0, "guides.rayleigh_beta": 0.0,
    "guides.bottom_fixed": ("axial", "lateral", "rotation"), "guides.top_fixed": ("lateral",),
    "contact.alpha_n": 0.01, "contact.alpha_t_ratio": 10.0,
    "contact.friction.steel_steel": 0.099, "contact.friction.steel_guide": 0.04,
    "contact.sphere_cylinder_lambda": 0.656, "contact.tangential": "incremental",
    "solver.model": "auto", "solver.integrator": "verlet", "solver.dt": "auto",
    "solver.dt_safety": 1.0, "solver.t_end": "auto", "solver.sample_rate": 1e6,
    "solver.settle": True, "solver.rtol": 1e-8, "solver.atol": 1e-12,
    "solver.energy_tolerance": 0.05, "solver.max_wall_time": None,
    "solver.slow_sample_rate": 20e3, "solver.guide_periods": 1.0, "analysis.window": 1.2e-3,
    "analysis.arrival_at": 0.45e-3, "analysis.arrival_fraction": 0.05,
    "analysis.preload": "keep",
}
ALWAYS_HASHED = {"offsets", "striker.masses", "beads.material", "striker.material",
                 "sensor.material", "guides.material"}


def test_neutral_values_stay_frozen():
    neutral = {key: spec.neutral for _, key, spec in settings() if spec.hashed}
    moved = {k: (v, neutral.get(k)) for k, v in FROZEN_NEUTRALS.items() if neutral.get(k) != v}
    assert not moved, f"neutral values changed (was, now): {moved}; keep the old one as neutral="
    assert {k for k, v in neutral.items() if v is NO_NEUTRAL} == ALWAYS_HASHED


def test_the_run_id_version_is_recorded_with_every_store_and_run():
    from granchain.store import versions

    assert versions()["run_id_version"] == RUN_ID_VERSION == 2


# configs/paper.yaml's 52 run ids as e2f98d4 computed them, by (offset mm, striker mass g):
# a change that moves any of them re-runs every stored paper run, so it must be deliberate
# (a NUMERICS_VERSION bump) and this table updated with it.
PAPER_RUN_IDS = {
    (0, 14.1): "93fabdb3b262d37f",
    (0, 21.2): "fbac07f625d2657d",
    (0, 28.2): "aa432cd8e89f485d",
    (0, 35.3): "8bbb0a2ad6d49241",
    (0, 42.3): "2bd95505f33cfa14",
    (0, 49.4): "b63e4b0efce2290d",
    (0, 56.5): "c09151668dcbd6a0",
    (0, 113): "ccdf9404eea31fcc",
    (0, 226): "666afdd2a6acc134",
    (0, 339): "f84b0fc526402dc8",
    (0, 452): "2103d57b5bd99530",
    (0, 565): "4b616cd088291e30",
    (0, 678): "dbdb99407e36a63e",
    (11.4, 14.1): "fc01f1ff39c8ebad",
    (11.4, 21.2): "f324d96323dbcb4e",
    (11.4, 28.2): "f9d3cff1e4eba15b",
    (11.4, 35.3): "d703c7d6e553a04c",
    (11.4, 42.3): "61ffa12845d588bb",
    (11.4, 49.4): "4111e3f3b8790820",
    (11.4, 56.5): "31418f102beab477",
    (11.4, 113): "861821b39c5b801a",
    (11.4, 226): "60b26c4978efff97",
    (11.4, 339): "a36df944e0e9462a",
    (11.4, 452): "365d1b1e443bbbb3",
    (11.4, 565): "2e493c9eadb19ba0",
    (11.4, 678): "7bcdc3e1b32a7960",
    (24.1, 14.1): "748efe36af68b240",
    (24.1, 21.2): "89c5168a407df66c",
    (24.1, 28.2): "43b6470d71e3557f",
    (24.1, 35.3): "ec75330c115c7595",
    (24.1, 42.3): "c6af4c6c0a3c7a86",
    (24.1, 49.4): "36748bb10f6aff39",
    (24.1, 56.5): "172ebd0e7eda7e06",
    (24.1, 113): "0627707714ea87be",
    (24.1, 226): "65d6e849fd9716b9",
    (24.1, 339): "86d6a6342a6da164",
    (24.1, 452): "7cf35d932a834ec5",
    (24.1, 565): "3a2cddc3df4d15e8",
    (24.1, 678): "aa8dc76b41314b41",
    (40.5, 14.1): "6473e4fca8b3f45d",
    (40.5, 21.2): "90f0856e77800e49",
    (40.5, 28.2): "00a0631eafc0a558",
    (40.5, 35.3): "b6fc53136a58c475",
    (40.5, 42.3): "2419c1c7c2db64d5",
    (40.5, 49.4): "13d25018795ed492",
    (40.5, 56.5): "5900ea6885735bc0",
    (40.5, 113): "46031e5dd617950f",
    (40.5, 226): "33ce5df9e11f08eb",
    (40.5, 339): "beb4ee07559b2b19",
    (40.5, 452): "f9d015d2f9d7c664",
    (40.5, 565): "1d259cfd831e68d7",
    (40.5, 678): "9437b3dd02d70b3a",
}


def test_the_paper_run_ids_are_those_of_e2f98d4(monkeypatch):
    """Issue 22 must-show: the 52 paper run ids pinned, not only recomputed. Numerics version
    5 (the slow phase's step) changed every id, by its entry alone: under version 4 the ids
    are e2f98d4's, and under 5 none is."""
    def ids() -> dict:
        return {(round(s.offset * 1e3, 4), round(s.striker.mass * 1e3, 4)): s.run_id
                for s in load_config(PAPER).scenes}

    now = ids()
    assert not set(now.values()) & set(PAPER_RUN_IDS.values())
    monkeypatch.setattr(scene_module, "NUMERICS_VERSION", 4)
    assert ids() == PAPER_RUN_IDS


def test_a_copy_changing_unhashed_fields_keeps_the_id_and_one_changing_a_hashed_one_hashes_anew():
    """``Scene.replace`` carries the run id over where every change is to an unhashed field
    (a study's axes, draws and sample: the same run) and it is the id the copy would hash
    itself; a change to a hashed field hashes the copy anew, and the ids differ."""
    scene = load_config(PAPER).scenes[7]
    copy = scene.replace(axes=(("offset", 1.0),), draws=(("x", 2.0),), sample=3,
                         warnings=("w",))
    assert "run_id" in copy.__dict__ and copy.run_id == scene.run_id
    fresh = dataclasses.replace(copy)  # nothing carried: hashed from its fields
    assert "run_id" not in fresh.__dict__ and fresh.run_id == scene.run_id
    moved = scene.replace(offset=scene.offset + 1e-3)
    assert "run_id" not in moved.__dict__ and moved.run_id != scene.run_id
    assert moved.run_id == dataclasses.replace(moved).run_id


def test_what_a_scene_keeps_is_its_own_and_a_pickle_leaves_it_out():
    """``Scene.derived`` values (the assembly, the wave's transit time) are those a fresh
    copy computes; a copy changing unhashed fields shares them, one changing a hashed field
    computes its own; a pickle carries the fields and the run id only."""
    import pickle

    import numpy as np

    from granchain.assembly import _assemble, assemble
    from granchain.scene import _transit_time, transit_time_estimate

    scene = load_config(PAPER).scenes[30]
    asm, transit = assemble(scene), transit_time_estimate(scene)
    fresh = dataclasses.replace(scene)
    assert transit == _transit_time(fresh)
    assert all(np.array_equal(getattr(asm, f.name), getattr(_assemble.__wrapped__(fresh),
                                                           f.name))
               for f in dataclasses.fields(asm))
    copy = scene.replace(axes=(("offset", 1.0),), sample=2)
    assert assemble(copy) is asm and copy.__dict__["transit_time"] == transit
    heavier = scene.replace(striker=dataclasses.replace(scene.striker,
                                                        mass=2 * scene.striker.mass))
    assert "assembly" not in heavier.__dict__ and "transit_time" not in heavier.__dict__
    assert float(assemble(heavier).mass[0]) == 2 * float(asm.mass[0])
    back = pickle.loads(pickle.dumps(scene))
    assert back == scene and back.run_id == scene.run_id
    assert "assembly" not in back.__dict__ and "transit_time" not in back.__dict__
