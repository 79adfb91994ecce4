"""The state histories (solver.state_sample_rate, issue 24 item 1): every level stores the
beads' positions, velocities (and spins), every contact's forces and dem-fe's guide
displacements on t_state, every k-th force sample; they agree with what the run stores
already, leave the run's other histories bit for bit as they are, and the estimate counts
them. Off (null, the default): no dataset, and the run id of today."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from granchain import histories
from granchain.assembly import assemble
from granchain.config import ConfigError, build_config, check_runs
from granchain.core.structs import MONITOR_DOF
from granchain.models.base import run_plan, simulate
from granchain.models.chain1d import build_chain, build_laws, initial_state
from granchain.models.dem import setup
from granchain.scene import level_for
from granchain.store import StoreWriter
from granchain.sweep import scene_meta
from tests.scenes import reduced_scene

STATE = ("bead_position", "bead_velocity", "bead_spin", "contact_normal_force",
         "contact_tangential_force", "guide_displacement")
RATE = "100 kHz"  # every 10th force sample at the default 1 MHz
CASES = {"chain1d": ("chain1d", "verlet"), "chain1d-dopri5": ("chain1d", "dopri5"),
         "dem2d": ("dem2d", "verlet"), "dem2d-dopri5": ("dem2d", "dopri5"),
         "dem-fe": ("dem-fe", "verlet")}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """case -> (scene on, its result, its stored datasets' bytes, the result with it off)."""
    path = tmp_path_factory.mktemp("state") / "runs.h5"
    out = {}
    with StoreWriter(path) as writer:
        for case, (level, integrator) in CASES.items():
            scene = reduced_scene(level, integrator, solver__state_sample_rate=RATE)
            result = simulate(scene)
            writer.write(result, scene.to_json(), json.dumps({"case": case}), scene_meta(scene))
            off = simulate(reduced_scene(level, integrator))
            out[case] = [scene, result, None, off]
    with h5py.File(path, "r") as f:
        for case in out:
            g = f["runs"][out[case][0].run_id]
            out[case][2] = {name: (g[name].size * g[name].dtype.itemsize,
                                   g[name].attrs.get("time_base")) for name in g}
    return out


def _common(result) -> np.ndarray:
    """The rows of t at the state's sample times (t_state is every k-th of them)."""
    t, ts = result.histories["t"], result.histories["t_state"]
    rows = np.searchsorted(t, ts)
    assert np.array_equal(t[rows], ts)  # the same floats: each t_state a sample of t
    return rows


@pytest.mark.parametrize("case", CASES)
def test_state_histories_are_stored_on_t_state_and_counted_by_the_estimate(runs, case):
    """issue 24 item 1: the declared state histories of the level, on t_state (every 10th
    force sample at 100 kHz), with their layout (chain1d: bead; 2-D: bead x axis, contact,
    dem-fe's guides: guide x node x axis); the dry run's estimate is the bytes stored."""
    scene, result, stored, _off = runs[case]
    h, n = result.histories, scene.beads.count
    rows = len(h["t_state"])
    assert rows == (len(h["t"]) - 1) // 10 + 1
    two_d = not case.startswith("chain1d")
    want = {"bead_position": (rows, n, 2) if two_d else (rows, n),
            "bead_velocity": (rows, n, 2) if two_d else (rows, n),
            "contact_normal_force": (rows, n + 1)}
    if two_d:
        want |= {"bead_spin": (rows, n), "contact_tangential_force": (rows, n + 1)}
    if case == "dem-fe":
        want["guide_displacement"] = (rows, 2, scene.guides.elements + 1, 2)
    assert {k: h[k].shape for k in STATE if k in h} == want
    assert all(stored[k][1] == "t_state" for k in want)
    assert run_plan(scene).output_bytes == sum(b for b, _base in stored.values())


@pytest.mark.parametrize("case", CASES)
def test_state_sampling_leaves_every_other_history_bit_for_bit(runs, case):
    """issue 24 item 1: a run with state sampling on stores, besides t_state and the state
    histories, exactly the histories of the same run with it off, bit for bit (the record
    does not move a step: DOPRI5 lands on no extra time); off, none of them is written."""
    _scene, on, _stored, off = runs[case]
    assert not set(off.histories) & {"t_state", *STATE}
    assert set(on.histories) - set(off.histories) <= {"t_state", *STATE}
    for name, value in off.histories.items():
        assert np.array_equal(on.histories[name], value, equal_nan=True), name


@pytest.mark.parametrize("case", CASES)
def test_the_contacts_forces_are_the_sampled_forces_at_common_times(runs, case):
    """issue 24 item 1: contact_normal_force at t_state is the force the run stores at the
    same sample: contact_forces (every contact, every level; issue 24 item 2), bit for bit;
    the 2-D tangential force is
    Coulomb-capped by mu times that normal force, the cap reached at every contact."""
    _scene, result, _stored, _off = runs[case]
    h = result.histories
    rows = _common(result)
    force = h["contact_normal_force"]
    assert np.array_equal(force, h["contact_forces"][rows])
    if not case.startswith("chain1d"):
        # Coulomb's cap: |f_t| <= mu f_n on every contact, reached (sliding) on each in
        # this rattling chain; none on an open contact
        mu = _scene.contact.mu_steel_steel
        tangential = np.abs(h["contact_tangential_force"])
        assert np.all(tangential <= mu * force * (1 + 1e-12))
        assert np.all(tangential[force == 0.0] == 0.0)
        ratio = np.max(tangential / np.where(force > 0, force, np.inf), axis=0)
        np.testing.assert_allclose(ratio, mu, rtol=1e-9)


@pytest.mark.parametrize("case", ["chain1d", "chain1d-dopri5"])
def test_chain1d_bead_state_starts_settled_and_obeys_newton(runs, case):
    """issue 24 item 1: chain1d's bead positions at t = 0 are the settled chain
    (initial_state) exactly, at rest; each bead's momentum change (z up) is the impulse of
    its two contacts less its weight, m_i (v_i(t) - v_i(0)) = int (F_i - F_{i-1}) dt - m_i g t,
    from contact_forces at 1 MHz (trapezoid rule): within 1e-3 of the striker's impulse."""
    scene, result, _stored, _off = runs[case]
    h = result.histories
    chain = build_chain(scene)
    settled = initial_state(scene, chain, build_laws(scene)).height[1:]
    assert np.array_equal(h["bead_position"][0], settled)
    assert np.array_equal(h["bead_velocity"][0], np.zeros(scene.beads.count))
    t, forces, rows = h["t"], h["contact_forces"], _common(result)
    net = forces[:, 1:] - forces[:, :-1]  # on bead i: contact i below pushes it up
    impulse = np.concatenate([np.zeros((1, net.shape[1])), np.cumsum(
        0.5 * (net[1:] + net[:-1]) * np.diff(t)[:, None], axis=0)])[rows]
    mass = assemble(scene).mass[1:]
    momentum = mass * (h["bead_velocity"] - h["bead_velocity"][0])
    expected = impulse - mass * scene.gravity * h["t_state"][:, None]
    scale = np.max(np.abs(impulse))
    assert np.max(np.abs(momentum - expected)) < 1e-3 * scale


def test_the_2d_beads_start_settled(runs):
    """issue 24 item 1: the 2-D beads' positions at t = 0 are those the settle leaves
    (setup's bead centres moved by the settle: the run's initial state), at rest, spin 0."""
    for case in ("dem2d", "dem-fe"):
        scene, result, _stored, _off = runs[case]
        h = result.histories
        assert np.array_equal(h["bead_velocity"][0], np.zeros((scene.beads.count, 2)))
        assert np.array_equal(h["bead_spin"][0], np.zeros(scene.beads.count))
        # the chain hangs in its guides, beads a diameter apart (settled overlaps: < 1 um)
        gap = np.hypot(*np.diff(h["bead_position"][0], axis=0).T)
        np.testing.assert_allclose(gap, 2 * scene.beads.radius, rtol=0, atol=1e-6)


def test_dem_fe_guide_displacement_gives_the_stored_guide_deflection(runs):
    """issue 24 item 1: guide_displacement's x at the deflection's node (the right guide's
    mid-height node, structs MONITOR_DOF), less its first value, is guide_deflection at
    the common sample times (t_state and t_guide)."""
    scene, result, _stored, _off = runs["dem-fe"]
    h = result.histories
    node = int(setup(scene, "dem-fe").monitor[MONITOR_DOF]) // 3
    nodes = scene.guides.elements + 1
    x = h["guide_displacement"][:, node // nodes, node % nodes, 0]
    common, on_state, on_guide = np.intersect1d(h["t_state"], h["t_guide"],
                                                return_indices=True)
    assert len(common) >= 3
    deflection = h["guide_deflection"][on_guide]
    np.testing.assert_allclose(x[on_state] - x[0], deflection, rtol=0,
                               atol=1e-9 * np.max(np.abs(deflection)))
    assert np.max(np.abs(deflection)) > 0.0


def test_off_keeps_the_run_id_and_the_config_refuses_what_it_cannot_record():
    """issue 24 item 1: state_sample_rate null (the default) keeps the run id of today
    (the key left out at its neutral value); on, it enters the id; a rate above
    solver.sample_rate and takahashi_imada are refused in one line naming the key."""
    base = {"name": "s", "offsets": [0.0], "beads": {"count": 5}}
    plain = build_config(base).scenes[0]
    off = build_config({**base, "solver": {"state_sample_rate": None}}).scenes[0]
    on = build_config({**base, "solver": {"state_sample_rate": "100 kHz"}}).scenes[0]
    assert off.run_id == plain.run_id != on.run_id
    assert histories.written(off, level_for(off)) == histories.written(plain, level_for(plain))
    with pytest.raises(ConfigError, match=r"^<config>: solver\.state_sample_rate: expected at "
                       r"most solver\.sample_rate \(1 MHz\): the state is sampled on the "
                       r"force samples, got 2000000\.0$"):
        check_runs(build_config({**base, "solver": {"state_sample_rate": "2 MHz"}}))
    with pytest.raises(ConfigError, match=r"^<config>: solver\.state_sample_rate: expected "
                       r"null with solver\.integrator: takahashi_imada \(its processed output "
                       r"holds no state record; verlet or dopri5 record it\), got 100000\.0$"):
        check_runs(build_config({**base, "solver": {"state_sample_rate": "100 kHz",
                                                    "integrator": "takahashi_imada"}}))


def test_the_dataset_names_the_state_dimensions(runs):
    """issue 24 item 1: granchain.simulate's Dataset puts the state histories on t_state
    with their declared dimensions: bead (1..N), axis (x, y) on the 2-D levels, contact
    (0..N), guide (left, right) x node x axis for dem-fe's guides; chain1d's one-axis
    positions take bead alone."""
    from granchain.api import run_dataset

    dims = {}
    for case in ("chain1d", "dem-fe"):
        scene, result, _stored, _off = runs[case]
        ds = run_dataset(scene, result, "{}")
        dims[case] = {name: ds[name].dims for name in STATE if name in ds}
        assert list(ds["bead"].values) == list(range(1, scene.beads.count + 1))
        assert ds["t_state"].attrs["units"] == "s"
    assert dims["chain1d"] == {"bead_position": ("t_state", "bead"),
                               "bead_velocity": ("t_state", "bead"),
                               "contact_normal_force": ("t_state", "contact")}
    assert dims["dem-fe"] == {
        "bead_position": ("t_state", "bead", "axis"), "bead_velocity": ("t_state", "bead", "axis"),
        "bead_spin": ("t_state", "bead"), "contact_normal_force": ("t_state", "contact"),
        "contact_tangential_force": ("t_state", "contact"),
        "guide_displacement": ("t_state", "guide", "node", "axis")}
    assert list(ds["axis"].values) == ["x", "y"] and list(ds["guide"].values) == ["left", "right"]


def test_the_2d_velocities_are_the_positions_rates():
    """issue 24 item 1: on dem2d, sampled at every force sample (1 MHz), each bead's
    position change is the time integral of its stored velocity (trapezoid rule), in x and
    y, within 2e-4 of the largest displacement (measured 3.3e-5)."""
    scene = reduced_scene("dem2d", solver__state_sample_rate="1 MHz")
    h = simulate(scene).histories
    t, x, v = h["t_state"], h["bead_position"], h["bead_velocity"]
    assert np.array_equal(t, h["t"])
    moved = x - x[0]
    travelled = np.concatenate([np.zeros((1, *v.shape[1:])), np.cumsum(
        0.5 * (v[1:] + v[:-1]) * np.diff(t)[:, None, None], axis=0)])
    assert np.max(np.abs(moved - travelled)) < 2e-4 * np.max(np.abs(moved))


def test_the_dry_run_counts_the_state_histories(tmp_path):
    """issue 24 item 1: the dry run's level line gives the histories' bytes, the state
    histories counted (the same run_plan estimate the stored bytes equal), more than off."""
    from click.testing import CliRunner

    from granchain.config import load_config, si_text
    from granchain_cli.main import cli

    lines = {}
    for rate in ("null", "100kHz"):
        config = tmp_path / f"{rate}.yaml"
        config.write_text("name: s\noffsets: [0 mm]\nstriker: {masses: [28.2 g]}\n"
                          f"beads: {{count: 5}}\nsolver: {{state_sample_rate: {rate}}}\n")
        r = CliRunner().invoke(cli, ["sweep", str(config), "-o", str(tmp_path / "s.h5"),
                                     "--dry-run"])
        assert r.exit_code == 0, r.output
        size = run_plan(load_config(config).scenes[0]).output_bytes
        lines[rate] = (size, [ln for ln in r.stdout.splitlines() if ln.startswith("  chain1d")])
        assert f", {si_text(size, 'B')} of histories, " in lines[rate][1][0]
    assert lines["100kHz"][0] > lines["null"][0]
