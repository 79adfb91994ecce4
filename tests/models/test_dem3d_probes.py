"""Force probes at dem3d-fe (config ``sensors:``; granchain/probes.py; docs/model.md sections
15.11 and 18): the level's probe history ``probe_force``, its probe table and the store's,
from the kernel's every-contact normal force (``contact_forces``), as the other levels.

The reductions: the in-plane four-tube scene against dem-fe (the reduction of
tests/models/test_dem3d.py::test_the_level_in_the_plane_is_dem_fe_within_the_projections_error),
and the straight chain in four rigid tubes against chain1d."""

from __future__ import annotations

import functools

import numpy as np

from granchain import probes, quantities
from granchain.config import build_config, run_plan
from granchain.executors import SerialExecutor
from granchain.models.dem3d_setup import tube_lambda
from granchain.store import Store, check_store
from granchain.sweep import execute, run_sweep
from tests.scenes import FRICTIONLESS, LIGHT, REDUCED_BEADS, reduced_scene

N = REDUCED_BEADS
# every kind of probe: contacts along the chain, inner beads, and the end beads whose
# outer contact is the striker's (bead 1) and the wall's (bead N)
SENSORS = ["wall", {"contact": 1}, {"contact": 2}, {"contact": 3}, {"contact": N - 1},
           {"bead": 1}, {"bead": 3}, {"bead": N}]
# each probe's window inside the reduced scene's 0.6 ms run, so its Ψ̄ and ∫F dt are numbers
WINDOW = {"analysis__window": "0.2 ms", "analysis__arrival_at": "0 s"}


def _named(contact_forces: np.ndarray, probe: dict) -> np.ndarray:
    """The force a probe names: contact k's column, or bead k's two contacts' mean."""
    (place, k), = probe.items()
    if place == "contact":
        return contact_forces[:, k]
    return 0.5 * (contact_forces[:, k - 1] + contact_forces[:, k])


def _misses(ref, got, rows: int | None = None) -> list[float]:
    """Each probe's max |F_got - F_ref| over the first ``rows`` samples (None: all of
    ``got``'s), over its reference peak over the run."""
    f, g = ref.histories["probe_force"], got.histories["probe_force"]
    assert f.shape[1] == g.shape[1] == len(SENSORS) - 1
    assert g.shape[0] == got.histories["t"].size <= f.shape[0] == ref.histories["t"].size
    rows = g.shape[0] if rows is None else rows
    return [float(np.abs(g[:rows, j] - f[:rows, j]).max() / f[:, j].max())
            for j in range(f.shape[1])]


@functools.cache
def _in_plane_pair() -> tuple:
    """dem-fe and dem3d-fe (tubes held in their planes) on the reduced four-tube scene with
    every probe, frictionless, settled, the light striker (tests/models/test_dem3d.py's
    in-plane pair), each run through sweep.execute (the probe table too)."""
    scene = reduced_scene("dem3d-fe", mass=LIGHT, guides__out_of_plane="fixed", **FRICTIONLESS,
                          **WINDOW, sensors=SENSORS)
    flat = reduced_scene("dem-fe", mass=LIGHT, guides__tubes_per_side=2,
                         guides__tube_angle="45 deg",
                         contact__sphere_cylinder_lambda=tube_lambda(scene), **FRICTIONLESS,
                         **WINDOW, sensors=SENSORS)
    return execute(flat), execute(scene)


def test_in_the_plane_every_probe_is_dem_fes_within_the_projections_error():
    """issue 26 item 4: on the symmetric in-plane scene with the tubes held in their planes,
    every probe's history at dem3d-fe is dem-fe's within the bound the reduction holds for
    the sensor force (tests/models/test_dem3d.py), 1e-6 of the probe's peak, over the
    leading pulse: up to the wall contact's opening after its peak (0.278 ms, half the
    force record; measured 3.6e-7 at most, contact 3). Over the whole force record (to
    0.555 ms) 2e-5 (measured 5.6e-6, contact 2 at the record's end, closing again after
    the chain has parted): the rattle amplifies any difference of the holder, 16 times
    from the leading pulse here, 8 times for dem-fe against dem-fe with lambda moved by
    1e-6 (measured 4.2e-10 and 3.4e-9). Each probe-table row is dem-fe's:
    the same place, history and Hertz coefficient, the peak to 1e-6, the arrival within one
    sample, Ψ̄ and ∫F dt to 1e-5 (measured 2.5e-8, 2e-7 of a sample, 2.2e-7, 2e-7)."""
    flat, solid = _in_plane_pair()
    assert (flat.model, solid.model) == ("dem-fe", "dem3d-fe") and flat.dt == solid.dt
    np.testing.assert_array_equal(flat.histories["t"], solid.histories["t"])
    wall = flat.histories["sensor_force"]
    peak = int(wall.argmax())
    parted = peak + int(np.flatnonzero(wall[peak:] == 0.0)[0])  # the wall contact opens
    assert 0.3 < parted / wall.size < 0.6  # the leading pulse, not the whole run
    misses = _misses(flat, solid, parted)
    assert max(misses) <= 1e-6, misses
    misses = _misses(flat, solid)
    assert max(misses) <= 2e-5, misses
    a, b = flat.probe_table, solid.probe_table
    assert a.dtype == b.dtype == quantities.PROBE_TABLE_DTYPE and a.size == len(SENSORS)
    for name in ("place", "index", "history", "hertz_coefficient"):
        assert np.array_equal(a[name], b[name]), name
    np.testing.assert_allclose(b["peak_force_N"], a["peak_force_N"], rtol=1e-6)
    sample = solid.histories["t"][1] - solid.histories["t"][0]
    assert np.abs(b["arrival_s"] - a["arrival_s"]).max() <= sample
    for name in ("energy_J", "impulse_Ns"):
        assert np.isfinite(a[name]).all(), name
        np.testing.assert_allclose(b[name], a[name], rtol=1e-5, err_msg=name)


@functools.cache
def _free_runs() -> tuple:
    """The reduced curved scene in four free tubes (friction and damping on), with every
    probe and without."""
    with_probes = execute(reduced_scene("dem3d-fe", sensors=SENSORS))
    plain = execute(reduced_scene("dem3d-fe"))
    return with_probes, plain


def test_a_bead_probe_is_the_mean_of_its_two_contacts_and_probes_change_nothing_else():
    """issue 26 item 4: in free tubes (friction, damping, the settle on), a contact probe's
    column is its contact's column of contact_forces and a bead probe's the mean
    0.5 (F_{k-1} + F_k), bit for bit (bead 1 with the striker's contact, bead N with the
    wall's); the wall row reads sensor_force. The probes change no other history, bit for
    bit, and the default [wall] writes neither probe_force nor a table."""
    run, plain = _free_runs()
    h = run.histories
    p, forces = h["probe_force"], h["contact_forces"]
    for j, probe in enumerate(SENSORS[1:]):
        assert np.array_equal(p[:, j], _named(forces, probe)), probe
    # columns: contacts 1, 2, 3, N - 1, then beads 1, 3, N
    assert np.array_equal(p[:, 4], 0.5 * (h["striker_force"] + p[:, 0]))
    assert np.array_equal(p[:, 5], 0.5 * (p[:, 1] + p[:, 2]))
    assert np.array_equal(p[:, 6], 0.5 * (p[:, 3] + h["sensor_force"]))
    assert p.min(axis=0).min() >= 0.0 and (p.max(axis=0) > 0.0).all()
    assert run.units["probe_force"] == "N" and run.time_bases["probe_force"] == "t"
    assert "probe_force" not in plain.histories and plain.probe_table is None
    assert set(h) == {*plain.histories, "probe_force"}
    for name, values in plain.histories.items():
        assert np.array_equal(h[name], values), name
    row = run.probe_table[0]
    assert row["history"] == b"sensor_force"
    assert row["peak_force_N"] == quantities.derive(
        h, quantities.AnalysisInputs.of_scene(reduced_scene("dem3d-fe")),
        run.model)["peak_force_N"]


@functools.cache
def _straight_pair() -> tuple:
    """dem3d-fe (four rigid tubes, free out of the plane) and chain1d on the same straight
    reduced chain, unsettled, at one dt (their auto dt differ), every probe."""
    keys = {"solver__dt": "50 ns", "solver__settle": False, **WINDOW, "sensors": SENSORS}
    solid = execute(reduced_scene("dem3d-fe", offset=0.0, guides__rigid=True, **keys))
    line = execute(reduced_scene("chain1d", **keys))
    return solid, line


def test_on_a_straight_chain_in_rigid_tubes_every_probe_is_chain1ds():
    """issue 26 item 4: a straight chain in four rigid tubes is chain1d (the level's
    straight-chain reduction, as for the sensor force: tests/models/test_dem3d.py::
    test_a_straight_chain_on_the_cap_in_rigid_tubes_is_chain1d): every contact and bead
    probe's history is chain1d's for the same contact or bead to 1e-11 of its peak at the
    same dt (round-off; measured 6.5e-12 at most), and each probe-table row's values are
    chain1d's (the peak, the arrival, Ψ̄ and ∫F dt to 1e-10; measured 2.8e-12, 1.8e-12,
    2.3e-12, 1.1e-12)."""
    solid, line = _straight_pair()
    assert (solid.model, line.model) == ("dem3d-fe", "chain1d") and solid.dt == line.dt
    rows = solid.histories["t"].size  # dem3d-fe's force record ends at force_record_end
    np.testing.assert_allclose(solid.histories["t"], line.histories["t"][:rows], rtol=1e-12,
                               atol=0)
    misses = _misses(line, solid, rows)
    assert max(misses) <= 1e-11, misses
    a, b = line.probe_table, solid.probe_table
    for name in ("place", "index", "history", "hertz_coefficient"):
        assert np.array_equal(a[name], b[name]), name
    for name in ("peak_force_N", "arrival_s", "energy_J", "impulse_Ns"):
        assert np.isfinite(a[name]).all(), name
        np.testing.assert_allclose(b[name], a[name], rtol=1e-10, err_msg=name)


STORE_CONFIG = {"name": "probes3d", "beads": {"count": N},
                "striker": {"masses": ["14.1 g"]},
                "offsets": ["4 mm"],
                "guides": {"tubes_per_side": 2, "tube_angle": "45 deg", "elements": 8},
                "solver": {"t_end": "0.3 ms", "model": "dem3d-fe"},
                "sensors": ["wall", {"contact": 2}, {"bead": 3}]}


def test_the_store_keeps_a_dem3d_fe_runs_probe_history_and_table(tmp_path):
    """issue 26 item 4: a dem3d-fe sweep with probes stores probe_force (N, on t) and the
    run's probe table (``probes``, covered by the run digest) as computed from the stored
    histories, the store intact; the run plan's output estimate counts probe_force,
    one float64 per sample per probe other than the wall."""
    path = tmp_path / "probes3d.h5"
    config = build_config(STORE_CONFIG)
    run_sweep(config, path, SerialExecutor())
    assert check_store(path).intact
    with Store(path) as s:
        rid, = s.run_ids()
        run = s.run(rid)
    assert run.attrs["model"] == "dem3d-fe"
    assert run.units["probe_force"] == "N" and run.time_base("probe_force") == "t"
    assert run.arrays["probe_force"].shape == (run.arrays["t"].size, 2)
    scene = config.scenes[0]
    again = quantities.probe_table(scene, run.arrays)
    assert again.tobytes() == run.probes.astype(quantities.PROBE_TABLE_DTYPE).tobytes()
    assert run.attrs[probes.PROBE_TABLE_DIGEST] == probes.table_digest(run.probes)
    plain = build_config({k: v for k, v in STORE_CONFIG.items() if k != "sensors"}).scenes[0]
    grown = run_plan(scene).output_bytes - run_plan(plain).output_bytes
    assert grown == run.arrays["probe_force"].nbytes == 8 * run.arrays["t"].size * 2
