"""Force probes anywhere (config ``sensors:``; docs/model.md, "Force probes"): each probe's
history on every level, its derived values, the refusals, and the store's probe table."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from granchain import analysis, probes, quantities
from granchain.assembly import effective_modulus
from granchain.config import ConfigError, build_config
from granchain.executors import SerialExecutor
from granchain.models import chain1d, dem
from granchain.store import Store, check_store
from granchain.sweep import execute, run_sweep
from granchain_cli.main import cli
from tests.scenes import make_scene

N = 5
SENSORS = ["wall", {"contact": 1}, {"contact": 4}, {"bead": 1}, {"bead": 3}, {"bead": N}]
# a straight chain, one explicit dt for every level, rigid guides on the 2-D levels
STRAIGHT = {"beads.count": N, "solver.t_end": "0.6 ms", "solver.dt": "5 ns",
            "guides.rigid": True, "sensors": SENSORS}
MASS = 56.5e-3


def _scene(**over):
    return make_scene({**STRAIGHT, **over}, mass=MASS)


@pytest.fixture(scope="module")
def runs() -> dict[str, dict[str, np.ndarray]]:
    """The straight chain's histories on each level (chain1d, dem2d, dem-fe)."""
    out = {"chain1d": chain1d.simulate(_scene()).histories}
    for level in ("dem2d", "dem-fe"):
        out[level] = dem.simulate(_scene(**{"solver.model": level}), level).histories
    return out


def _named(contact_forces: np.ndarray, probe: dict) -> np.ndarray:
    """The chain1d force a probe names: contact k's column, or bead k's two contacts' mean."""
    (place, k), = probe.items()
    if place == "contact":
        return contact_forces[:, k]
    return 0.5 * (contact_forces[:, k - 1] + contact_forces[:, k])


def test_chain1d_probes_are_its_contact_forces(runs):
    """issue 23 item 8: chain1d's probe_force holds each probe's contact force, a bead's the
    mean of its two contacts', bit for bit."""
    h = runs["chain1d"]
    forces = h["contact_forces"]
    assert h["probe_force"].shape == (h["t"].size, len(SENSORS) - 1)
    for j, probe in enumerate(SENSORS[1:]):
        assert np.array_equal(h["probe_force"][:, j], _named(forces, probe)), probe


@pytest.mark.parametrize("level", ["dem2d", "dem-fe"])
def test_every_probe_on_the_2d_levels_agrees_with_the_chain1d_force_it_names(runs, level):
    """issue 23 item 8: on a straight chain in rigid guides at chain1d's dt, every probe of
    dem2d and dem-fe reads the chain1d contact force it names, within 1e-9 of its peak."""
    ref, got = runs["chain1d"], runs[level]
    np.testing.assert_allclose(got["t"], ref["t"], rtol=1e-12, atol=0)  # same samples
    for j, probe in enumerate(SENSORS[1:]):
        want = _named(ref["contact_forces"], probe)
        error = np.abs(got["probe_force"][:, j] - want).max()
        assert error < 1e-9 * want.max(), (probe, error / want.max())


@pytest.mark.parametrize("level, integrator, curved", [
    ("dem2d", "verlet", False), ("dem2d", "dopri5", False), ("dem-fe", "verlet", True)])
def test_a_bead_probe_is_the_mean_of_its_two_contact_probes_on_the_2d_levels(
        level, integrator, curved):
    """issue 23 item 8: a 2-D level's bead k probe is 0.5 (F_{k-1,k} + F_{k,k+1}) of the same
    run's forces, bit for bit, with either integrator and in curved elastic guides; bead 1's
    first contact is the striker's, bead N's last the wall's."""
    over = {"solver.model": level, "solver.integrator": integrator,
            "sensors": [{"contact": 1}, {"contact": 2}, {"contact": 3}, {"contact": 4},
                        {"bead": 3}, {"bead": 1}, {"bead": N}]}
    if integrator == "dopri5":
        over |= {"solver.dt": "auto", "solver.t_end": "0.3 ms"}
    if curved:
        over |= {"guides.rigid": False, "guides.elements": 8, "solver.dt": "auto"}
    sc = make_scene({**STRAIGHT, **over}, mass=MASS, offset=4e-3 if curved else 0.0)
    h = dem.simulate(sc, level).histories
    p = h["probe_force"]
    assert np.array_equal(p[:, 4], 0.5 * (p[:, 1] + p[:, 2]))
    assert np.array_equal(p[:, 5], 0.5 * (h["striker_force"] + p[:, 0]))
    assert np.array_equal(p[:, 6], 0.5 * (p[:, 3] + h["sensor_force"]))
    assert p[:, 5].max() > 0 and p[:, 6].max() > 0


@pytest.mark.parametrize("level", ["chain1d", "dem2d"])
def test_the_wall_probe_is_sensor_force_and_adds_no_dataset(runs, level):
    """issue 23 item 8: the default sensors: [wall] writes no probe history nor table and
    keeps the run id; probes added change no other history, bit for bit; the wall row of a
    probe table names sensor_force and holds the run's own derived values."""
    plain = make_scene({k: v for k, v in STRAIGHT.items() if k != "sensors"}, mass=MASS)
    wall = _scene(sensors=["wall"])
    assert plain.run_id == wall.run_id and plain.sensors == wall.sensors
    assert _scene().run_id != plain.run_id
    model = {"solver.model": level}
    result = execute(make_scene({**{k: v for k, v in STRAIGHT.items() if k != "sensors"},
                                 **model}, mass=MASS))
    assert "probe_force" not in result.histories and result.probe_table is None
    probed = runs[level]
    for name, values in result.histories.items():
        if name.startswith("step_") or name == "max_overlap":
            continue
        assert np.array_equal(probed[name], values), name
    table = execute(_scene(**model)).probe_table
    row = table[0]
    assert row["place"] == b"wall" and row["history"] == b"sensor_force"
    for name in quantities.PROBE_TABLE_QUANTITIES:
        assert row[name] == result.derived[name] or (
            math.isnan(row[name]) and math.isnan(result.derived[name])), name


def test_probe_derived_values_are_analysis_functions_of_the_probe_force(runs):
    """issue 23 item 8: each probe's row is analysis.py's peak, arrival, window, ∫F dt and Ψ̄
    on that probe's own force (window on its own arrival), exactly."""
    sc = _scene(**{"solver.t_end": "2 ms"})
    h = chain1d.simulate(sc).histories
    table = quantities.probe_table(sc, h)
    an = sc.analysis
    t = h["t"]
    for j, probe in enumerate(probes.extra_probes(sc)):
        row = table[j + 1]
        force = h["probe_force"][:, j]
        peak = analysis.peak_force(force)
        arrival = analysis.arrival_time(t, force, an.arrival_fraction, peak)
        t_i, t_f = analysis.analysis_window(arrival, an.window, an.arrival_at)
        assert row["history"].decode() == f"probe_force[{j}]"
        assert (row["place"].decode(), int(row["index"])) == (probe.place, probe.index)
        assert row["peak_force_N"] == peak
        assert row["peak_time_s"] == t[int(np.argmax(force))]
        assert row["arrival_s"] == arrival and 0 < arrival < row["peak_time_s"]
        assert (row["window_start_s"], row["window_end_s"]) == (t_i, t_f)
        assert row["impulse_Ns"] == analysis.impulse(t, force, t_i, t_f)
        assert row["energy_J"] == analysis.transmitted_energy(t, force, t_i, t_f,
                                                              row["hertz_coefficient"])
        assert row["preload_N"] == force[0]
        assert math.isfinite(row["energy_J"]) and row["energy_J"] > 0
    # the wave passes contact 1 before contact 4, bead 1 before bead 3
    arrival = {(r["place"].decode(), int(r["index"])): r["arrival_s"] for r in table}
    assert arrival["contact", 1] < arrival["contact", 4] < arrival["wall", 0]
    assert arrival["bead", 1] < arrival["bead", 3]


def test_psi_of_a_contact_probe_uses_its_own_contacts_hertz_coefficient():
    """issue 23 item 8: the A of a probe's Ψ̄ is its contact's closed form (4/3) √R_ij E_ij:
    two beads (R_ij = R/2) for a contact or an inner bead, the bead on the sensor face
    (R_ij = R) for the wall and bead N."""
    sc = _scene()
    r, steel = sc.beads.radius, sc.beads.material
    e_bb = 1.0 / (2 * (1 - steel.poisson_ratio**2) / steel.youngs_modulus)
    bead_bead = 4.0 / 3.0 * math.sqrt(r / 2) * e_bb
    bead_wall = 4.0 / 3.0 * math.sqrt(r) * effective_modulus(steel, sc.sensor)
    want = {"wall": bead_wall, "contact": bead_bead}
    for probe in sc.sensors:
        a = quantities.probe_hertz(sc, probe)
        expected = bead_wall if probe.place == "bead" and probe.index == N else \
            want.get(probe.place, bead_bead)
        assert a == pytest.approx(expected, rel=1e-13), probe
    assert bead_bead == pytest.approx(bead_wall / math.sqrt(2), rel=1e-13)


@pytest.mark.parametrize("sensors, key, message", [
    ([{"contact": N}], "sensors[0]", f"expected a contact 1..{N - 1} between beads k and "
     f"k + 1 (beads.count = {N}, numbered from the striker end), got {{contact: {N}}}"),
    (["wall", {"contact": 0}], "sensors[1]", "got {contact: 0}"),
    ([{"bead": N + 1}], "sensors[0]", f"expected a bead 1..{N} (beads.count = {N}, "
     f"numbered from the striker end), got {{bead: {N + 1}}}"),
    ([{"bead": 0}], "sensors[0]", "expected a bead 1..5"),
    ([{"beads": 2}], "sensors[0]", "expected wall, {contact: k} or {bead: k} (k an "
     "integer), got {beads: 2}"),
    ([{"contact": 1.5}], "sensors[0]", "expected wall, {contact: k}"),
    ([{"contact": 1, "bead": 2}], "sensors[0]", "expected wall"),
    (["wall", {"bead": 2}, {"bead": 2}], "sensors[2]", "expected a place not listed "
     "before (it is sensors[1]), got {bead: 2}"),
    ("wall", "sensors", "expected a non-empty list of places"),
    ([], "sensors", "expected a non-empty list of places"),
])
def test_a_wrong_probe_is_refused_in_one_line_naming_it(sensors, key, message):
    """issue 23 item 8: a probe out of the chain or malformed: one line naming sensors[i]."""
    with pytest.raises(ConfigError) as exc:
        build_config({"beads": {"count": N}, "sensors": sensors})
    text = str(exc.value)
    assert "\n" not in text and f": {key}: " in text and message in text, text


def test_a_contact_probe_on_a_one_bead_chain_is_refused():
    """issue 23 item 8: one bead has no contact between beads; its bead probe is accepted."""
    with pytest.raises(ConfigError, match=r"sensors\[0\]: expected wall or \{bead: 1\} \(a "
                       r"chain of one bead has no contact between beads\), got \{contact: 1\}"):
        build_config({"beads": {"count": 1}, "sensors": [{"contact": 1}]})
    one = build_config({"beads": {"count": 1}, "sensors": [{"bead": 1}]}).scenes[0]
    assert probes.contacts_of(one.sensors[0], 1) == (0, 1)  # the striker's and the wall's


def test_a_wrong_probe_on_the_command_line_exits_2_in_one_line(tmp_path):
    """issue 23 item 8: the CLI's refusal of a probe past the chain: exit 2, one line."""
    config = tmp_path / "c.yaml"
    config.write_text("beads: {count: 3}\nsensors: [{contact: 3}]\n")
    result = CliRunner().invoke(cli, ["sweep", str(config), "-o", str(tmp_path / "s.h5")])
    assert result.exit_code == 2, result.output
    assert result.output.count("\n") == 1 and "sensors[0]: expected a contact 1..2" in \
        result.output and "Traceback" not in result.output


def _shard(store: Path) -> Path:
    """The store's one shard (one sweep, one commit)."""
    shard, = (store.parent / f"{store.name}.shards").glob("*.h5")
    return shard


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("probes") / "probes.h5"
    config = build_config({"name": "probes", "beads": {"count": N},
                           "striker": {"masses": ["56.5 g"]},
                           "solver": {"t_end": "2 ms", "model": "chain1d"},
                           "sensors": ["wall", {"contact": 2}, {"bead": 3}]})
    run_sweep(config, path, SerialExecutor())
    return path


def test_the_probe_table_and_history_round_trip_through_the_store(store):
    """issue 23 item 8: the store keeps the probe table (the run's ``probes`` dataset, out of
    the histories) as computed, and probe_force with its unit and time base."""
    with Store(store) as s:
        rid = s.run_ids()[0]
        run = s.run(rid)
        scene = run.scene
    assert "probes" not in run.arrays and run.probes.dtype.names == \
        quantities.PROBE_TABLE_DTYPE.names
    assert run.units["probe_force"] == "N" and run.time_base("probe_force") == "t"
    assert run.arrays["probe_force"].shape == (run.arrays["t"].size, 2)
    assert [p for p in scene["sensors"]] == [{"place": "wall", "index": 0},
                                             {"place": "contact", "index": 2},
                                             {"place": "bead", "index": 3}]
    sc = build_config({"name": "probes", "beads": {"count": N},
                       "striker": {"masses": ["56.5 g"]},
                       "solver": {"t_end": "2 ms", "model": "chain1d"},
                       "sensors": ["wall", {"contact": 2}, {"bead": 3}]}).scenes[0]
    assert sc.run_id == rid
    again = quantities.probe_table(sc, run.arrays)
    assert again.tobytes() == run.probes.astype(quantities.PROBE_TABLE_DTYPE).tobytes()
    assert run.attrs["probes_sha256"] == probes.table_digest(run.probes)
    with h5py.File(_shard(store), "r") as f:
        units = json.loads(f["runs"][rid]["probes"].attrs["units"])
    assert units["energy_J"] == "J" and units["hertz_coefficient"] == "N/m^1.5"


def test_a_probe_table_of_another_analysis_version_is_recomputed(store, monkeypatch):
    """issue 23 item 8: recomputed from the stored histories and scene, a stored probe table
    is the same bit for bit; show and report use the recomputed one for a run of another
    analysis version (here with Ψ̄'s definition swapped, so the change shows)."""
    with Store(store) as s:
        run = s.run(s.run_ids()[0])
    again = quantities.rederive_probe_table(run.probes, run.arrays, run.attrs["scene"])
    assert again.tobytes() == run.probes.astype(quantities.PROBE_TABLE_DTYPE).tobytes()
    assert quantities.current_probe_table(run) is run.probes
    monkeypatch.setattr(quantities, "ANALYSIS_VERSION", quantities.ANALYSIS_VERSION + 1)
    monkeypatch.setattr(analysis, "transmitted_energy", lambda *args: -1.0)
    recomputed = quantities.current_probe_table(run)
    assert (recomputed["energy_J"] == -1.0).all()
    assert np.array_equal(recomputed["impulse_Ns"], run.probes["impulse_Ns"])
    shown = CliRunner().invoke(cli, ["show", str(store), run.run_id])
    assert shown.exit_code == 0, shown.output
    assert shown.output.split("probes:\n")[1].splitlines()[1].split()[7] == "-1000000.000"


def test_show_and_report_print_the_probe_table(store, tmp_path):
    """issue 23 item 8: ``granchain show RUN`` and report.md give each probe's row."""
    with Store(store) as s:
        rid = s.run_ids()[0]
    shown = CliRunner().invoke(cli, ["show", str(store), rid])
    assert shown.exit_code == 0, shown.output
    lines = shown.output.split("probes:\n")[1].splitlines()
    assert lines[0].split()[:3] == ["probe", "history", "A"]
    assert lines[1].split()[:2] == ["wall", "sensor_force"]
    assert lines[2].split()[:3] == ["contact", "2", "probe_force[0]"]
    assert lines[3].split()[:3] == ["bead", "3", "probe_force[1]"]
    as_json = json.loads(CliRunner().invoke(cli, ["show", str(store), rid, "--format",
                                                  "json"]).output)
    assert [r["place"] for r in as_json["probes"]] == ["wall", "contact", "bead"]
    report = CliRunner().invoke(cli, ["report", str(store), "-o", str(tmp_path / "r")])
    assert report.exit_code == 0, report.output
    md = (tmp_path / "r" / "report.md").read_text()
    assert "## Force probes" in md and f"### Run `{rid}`" in md
    assert "| contact 2 | probe_force[0] |" in md


def test_a_flipped_bit_in_a_probe_table_is_found_by_store_check(store, tmp_path):
    """issue 23 item 8: the run digest covers the probe table (probes_sha256): a table
    rewritten with one bit flipped (its checksums then valid) is a damaged run."""
    copy = tmp_path / "flip.h5"
    shutil.copy(store, copy)
    shutil.copytree(store.parent / "probes.h5.shards", tmp_path / "flip.h5.shards")
    assert check_store(copy).intact
    shard = _shard(copy)
    with h5py.File(shard, "r+") as f:
        rid = next(iter(f["runs"]))
        g = f["runs"][rid]
        table = g["probes"][()]
        units = g["probes"].attrs["units"]
        raw = table.view(np.uint8).copy()
        raw[table.dtype.fields["energy_J"][1] + table.dtype.itemsize] ^= 1  # row 1's Ψ̄
        del g["probes"]
        d = g.create_dataset("probes", data=raw.view(table.dtype), chunks=True,
                             fletcher32=True)
        d.attrs["units"] = units
    report = check_store(copy)
    assert not report.intact
    assert "its probe table does not match its digest" in report.damaged[rid]


@pytest.mark.parametrize("level", ["chain1d", "dem2d"])
def test_the_run_plan_counts_the_probe_history(runs, level):
    """issue 23 item 8: the output-size estimate grows by probe_force's size, exactly: one
    float64 per sample per probe other than the wall."""
    from granchain.config import run_plan

    plain = make_scene({**{k: v for k, v in STRAIGHT.items() if k != "sensors"},
                        "solver.model": level}, mass=MASS)
    probed = _scene(**{"solver.model": level})
    grown = run_plan(probed).output_bytes - run_plan(plain).output_bytes
    assert grown == runs[level]["probe_force"].nbytes == 8 * runs[level]["t"].size * 5
