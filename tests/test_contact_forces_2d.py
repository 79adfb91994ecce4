"""Every contact's normal force on the 2-D levels (issue 24 item 2): dem2d and dem-fe store
``contact_forces`` (samples x contacts 0..N, N, on t) as chain1d does, on Verlet and DOPRI5;
sensor_force, striker_force and the probes are its columns, and the state histories'
contact_normal_force, recorded apart, is its rows at the state samples."""

from __future__ import annotations

import numpy as np
import pytest

from granchain.quantities import AnalysisInputs, wave_profile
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
    assert state.shape[0] == -(-forces.shape[0] // STATE_EVERY)
    wave = wave_profile(h, AnalysisInputs.of_scene(scene))
    assert np.all(np.isfinite(wave.arrival)) and np.all(np.diff(wave.arrival) > 0)
    assert np.isfinite(run.derived["wave_speed_m_s"])
