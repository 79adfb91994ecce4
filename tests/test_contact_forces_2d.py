"""Every contact's normal force on the 2-D levels (issue 24 item 2): dem2d and dem-fe store
``contact_forces`` (samples x contacts 0..N, N, on t) as chain1d does, on Verlet and DOPRI5;
sensor_force, striker_force and the probes are its columns, and the state histories'
contact_normal_force, recorded apart, is its rows at the state samples."""

from __future__ import annotations

import numpy as np
import pytest

from granchain.assembly import contact_positions
from granchain.quantities import (
    AnalysisInputs,
    state_contact_forces,
    stored_scene,
    wave_profile,
)
from granchain.sweep import execute
from tests.conftest import CONSERVATIVE, make_scene

BEADS = 12  # contacts 5..7 the fits' interior (analysis.WAVE_END_CONTACTS)
CONTACT_PROBES = (1, 3, 4, 7)  # contacts k (between beads k and k + 1)
BEAD_PROBE = 5  # the mean of contacts 4 and 5
STATE_EVERY = 4  # samples of t per state sample


@pytest.mark.parametrize(("model", "integrator"), [
    ("dem2d", "verlet"), ("dem2d", "dopri5"), ("dem-fe", "verlet"), ("dem-fe", "dopri5")])
def test_contact_forces_are_every_contacts_force_and_the_other_forces_its_columns(
        model, integrator):
    """issue 24 item 2: a short 12-bead run at dem2d (rigid guides) and at dem-fe (elastic
    guides, Δ = 10 mm), Verlet and DOPRI5, with probes on contacts 1, 3, 4, 7 and bead 5
    and state sampling every 4th sample: contact_forces is (samples of t) x 13 contacts in
    N on t; its last column is sensor_force and its first striker_force, the same floats;
    each contact probe's probe_force column is its contact's column bit for bit and the
    bead probe's the mean of its two contacts'; the state histories' contact_normal_force
    (written by the kernel's own state record) is its every 4th row bit for bit; and the
    wave reached the sensor: every contact's leading pulse arrives, in chain order, and the
    fitted speed is a number."""
    scene = make_scene({**CONSERVATIVE, "beads.count": BEADS, "solver.model": model,
                        "solver.integrator": integrator, "solver.t_end": "0.7 ms",
                        "guides.rigid": model == "dem2d",
                        "solver.state_sample_rate": f"{1e6 / STATE_EVERY:g} Hz",
                        "sensors": [*({"contact": k} for k in CONTACT_PROBES),
                                    {"bead": BEAD_PROBE}]},
                       mass=14.1e-3, offset=0.0 if model == "dem2d" else 0.01)
    run = execute(scene)
    assert run.status == "ok", run.error
    h = run.histories
    forces = h["contact_forces"]
    assert forces.shape == (h["t"].size, BEADS + 1)
    assert (run.units["contact_forces"], run.time_bases["contact_forces"]) == ("N", "t")
    np.testing.assert_array_equal(forces[:, -1], h["sensor_force"])
    np.testing.assert_array_equal(forces[:, 0], h["striker_force"])
    probed = h["probe_force"]
    for j, k in enumerate(CONTACT_PROBES):
        np.testing.assert_array_equal(probed[:, j], forces[:, k])
    np.testing.assert_array_equal(probed[:, -1], 0.5 * (forces[:, BEAD_PROBE - 1]
                                                        + forces[:, BEAD_PROBE]))
    state = h["contact_normal_force"]
    np.testing.assert_array_equal(state, forces[::STATE_EVERY][:state.shape[0]])
    np.testing.assert_array_equal(state_contact_forces(h), state)  # what animate colours
    assert state.shape[0] == -(-forces.shape[0] // STATE_EVERY)
    wave = wave_profile(h, AnalysisInputs.of_scene(scene))
    assert np.all(np.isfinite(wave.arrival)) and np.all(np.diff(wave.arrival) > 0)
    assert np.isfinite(run.derived["wave_speed_m_s"])


def test_the_state_samples_forces_are_contact_forces_rows_else_the_state_history():
    """issue 24 item 2: ``state_contact_forces`` (granchain animate's bead colours) takes
    contact_forces at the rows of t that t_state's values are; a run stored without
    contact_forces (a 2-D run stored before item 2) gets its contact_normal_force; t_state
    values that are not t's are not matched to rows."""
    t = np.arange(10) * 1e-6
    forces = np.arange(30.0).reshape(10, 3)
    state = -forces[::4]
    h = {"t": t, "contact_forces": forces, "t_state": t[::4].copy(),
         "contact_normal_force": state}
    np.testing.assert_array_equal(state_contact_forces(h), forces[[0, 4, 8]])
    older = {k: v for k, v in h.items() if k != "contact_forces"}
    assert state_contact_forces(older) is state
    assert state_contact_forces({**h, "t_state": t[::4] + 1e-7}) is state
    assert state_contact_forces({"t": t, "contact_forces": forces}) is None


def test_the_2d_space_time_diagram_starts_at_the_strikers_contact(tmp_path):
    """issue 24 item 2: `granchain plot --space-time` of a stored dem2d run (12 beads in
    rigid guides, no probes) draws its contact_forces exactly, contacts 0..N: the cells span
    c = -0.5..N + 0.5 (the striker's contact 0 included), with the fitted arrival line of
    its stored wave speed."""
    from granchain.report.figures import pyplot
    from granchain.report.runs import space_time_run_figure
    from granchain.store import Store
    from tests.helpers_compare import chain1d_store

    path = chain1d_store(tmp_path / "dem2d.h5", "[14.1 g]", f"beads.count={BEADS}",
                         "solver.model=dem2d", "guides.rigid=true", t_end="solver.t_end=1.6 ms")
    with Store(path) as s:
        (rid,) = s.run_ids()
        fig = space_time_run_figure(s, [rid])
        run = s.run(rid)
    assert run.attrs["model"] == "dem2d"
    forces = run.arrays["contact_forces"]
    assert forces.shape == (run.arrays["t"].size, BEADS + 1)
    (mesh,) = fig.axes[0].collections
    np.testing.assert_array_equal(np.asarray(mesh.get_array()).reshape(forces.shape), forces)
    x_edges = mesh.get_coordinates()[0, :, 0]
    np.testing.assert_array_equal(x_edges, np.arange(BEADS + 2) - 0.5)
    (line,) = fig.axes[0].get_lines()  # over the interior contacts 5..N - 5
    np.testing.assert_array_equal(line.get_xdata(), np.arange(5, BEADS - 5 + 1))
    position = contact_positions(stored_scene(run.attrs["scene"]))[line.get_xdata()]
    slope = np.polyfit(position, np.asarray(line.get_ydata()) / 1e3, 1)[0]
    assert slope == pytest.approx(1.0 / run.attrs["wave_speed_m_s"], rel=1e-9)
    pyplot().close(fig)


def test_a_2d_run_of_analysis_version_4_gets_the_wave_of_version_5(tmp_path):
    """issue 24 item 2: a 2-D run stored under version 4 with a wave speed from contact
    probes (here a stored 600 m/s) and no contact_forces is reported with version 5's value
    (and every later version's), recomputed from its histories: NaN (the probes are no longer
    read), the report noting one run recomputed from version 4."""
    import h5py

    from granchain import quantities, report
    from granchain.store import _group_attrs, run_digest
    from tests.helpers_store import make_store

    assert quantities.ANALYSIS_VERSION >= 5  # 6: the bead-guide pressure (test_validity)
    path = make_store(tmp_path / "v4.h5", offsets_mm=(40.5,), masses_g=(14.1,))
    with h5py.File(path, "r+") as f:
        (rid,) = f["runs"]
        g = f["runs"][rid]
        assert "contact_forces" not in g
        g.attrs["wave_speed_m_s"] = 600.0
        g.attrs["analysis_version"] = 4
        g.attrs["digest"] = run_digest(rid, _group_attrs(g))
    with pytest.warns(UserWarning, match="no straight run"):  # a curved run only
        table = report.load(path).table
    assert table.attrs["recomputed"] == {4: 1}
    assert np.isnan(table["wave_speed_m_s"].iloc[0])
