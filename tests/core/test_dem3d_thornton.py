"""Thornton's normal law on the dem3d-fe kernel's pair contacts (striker, bead-bead, sensor;
granchain/core/dem3d.py ``laws``; docs/model.md section 15.11; issue 26 item 4): the yielding
steel of issue 26.

Kernel-level, on tests/core/test_dem3d.py's holder model (its scenes' beads and laws in four
tubes at 45 deg): five beads, a fraction of a millisecond."""

from __future__ import annotations

import numpy as np

from granchain.core.dem3d import integrate_dem3d
from granchain.core.normal_law import PARAM_TSUJI
from granchain.core.status import STATUS_OK
from granchain.core.structs import OVERLAP_BEAD_GUIDE, chain_laws_state, hertz_laws_state
from granchain.core.structs3d import (
    ENERGY3_BEAD_TRANSLATION,
    ENERGY3_DISSIPATED_NORMAL,
    ENERGY3_DISSIPATED_SLIDING,
    ENERGY3_ERROR,
    ENERGY3_GRAVITY,
    ENERGY3_HERTZ,
    ENERGY3_STRIKER,
    LAW3_HERTZ,
    LAW3_TSUJI,
    Dem3dRun,
    dem3d_histories,
    dem3d_state,
)
from granchain.models import chain1d
from granchain.models.base import chain_laws
from tests.core.test_dem3d import _all_on, _holder_model
from tests.scenes import reduced_scene

HEAVY = 0.2  # kg: the striker whose impact at the paper's speed yields every contact


def _scene(mass: float = HEAVY):
    return reduced_scene("chain1d", mass=mass, contact__normal_law__steel_steel="thornton",
                         contact__friction__steel_steel=0.3, contact__friction__steel_guide=0.3)


def _run(model, args, dt, n_steps, every, laws, tube_laws=None, tolerance=1e-3):
    if laws is not None and tube_laws is None:  # Hertz rows on the tubes, as models.dem3d
        tube_laws = hertz_laws_state(model.tube_pairs[:, LAW3_HERTZ],
                                     model.tube_pairs[:, LAW3_TSUJI])
    state = dem3d_state(*args)
    out = dem3d_histories(n_steps // every + 1, n_steps // every + 1, state.pos.shape[0])
    run = Dem3dRun(dt, n_steps, every, every, 0.5 * model.striker_mass * args[3][1] ** 2,
                   tolerance, 0, 1)
    assert integrate_dem3d(model, state, run, out, laws, tube_laws) == (
        STATUS_OK, n_steps, out.time.size, out.energy.shape[0])
    return out, state


def _straight(s, rigid=True, damping=True):
    """The chain1d level's run of ``s`` and the same straight chain, settled start, dt and
    laws in four tubes that no bead touches (clearance 1 mm), as the kernel's arguments."""
    ref = chain1d.simulate(s)
    z = chain1d.initial_state(s, chain1d.build_chain(s)).height
    n = s.beads.count
    positions = np.column_stack([np.zeros(n), z[1:], np.zeros(n)])
    model, args = _holder_model(s, clearance=1e-3, rigid=rigid, friction=True,
                                damping=damping, positions=positions)
    args = (args[0], args[1], args[2], np.array([z[0], -s.striker.impact_velocity]),
            *args[4:])
    return ref, model, args


def test_a_straight_yielding_chain_in_four_rigid_tubes_is_chain1d_with_thornton():
    """issue 26 item 4: tests/core/test_dem3d.py's straight chain in four rigid tubes, with
    Thornton's law on its pair contacts and a striker heavy enough that they yield, is the
    chain1d level with Thornton on the same scene: the same scheme, law rows and states, so
    the sensor force agrees to round-off (asserted 1e-12 of the peak; measured 1e-16) and so
    do the energy terms: kinetic, the law's stored elastic energy, gravity, the normal
    damping's work and the work of yielding (asserted 1e-12 of the impact energy; the last
    two measured exactly equal); the work of yielding is a sizeable part of the impact
    energy (asserted > 1 %; measured 23 %)."""
    s = _scene()
    ref, model, args = _straight(s)
    laws = chain_laws_state(chain_laws(s))
    out, state = _run(model, args, ref.dt, ref.n_steps, ref.meta["sample_every"], laws)
    force = ref.histories["sensor_force"]
    assert np.abs(out.contact_force[:, -1] - force).max() <= 1e-12 * force.max()
    h, e = ref.histories, out.energy
    scale = 0.5 * s.striker.mass * s.striker.impact_velocity**2
    for mine, theirs in ((e[:, ENERGY3_BEAD_TRANSLATION] + e[:, ENERGY3_STRIKER],
                          h["energy_kinetic"]),
                         (e[:, ENERGY3_HERTZ], h["energy_contact"]),
                         (e[:, ENERGY3_GRAVITY] - e[0, ENERGY3_GRAVITY], h["energy_gravity"]),
                         (e[:, ENERGY3_DISSIPATED_NORMAL], h["energy_dissipated"]),
                         (out.dissipated_plastic, h["energy_dissipated_plastic"])):
        assert np.abs(mine - theirs).max() <= 1e-12 * scale
    assert out.dissipated_plastic[-1] > 1e-2 * scale
    assert np.abs(out.bead_position[:, :, [0, 2]]).max() == 0.0


def test_the_energy_account_closes_with_the_work_of_yielding_booked():
    """issue 26 item 4: undamped and in elastic free tubes (friction on, never engaged), the
    heavy striker's yielding chain closes its energy account (kinetic + the laws' stored
    energy + gravity + the work of yielding; the error column) to the contract's bound,
    2e-5 of the impact energy (measured 1.6e-7), while the work of yielding is over 1000
    times that bound (measured 25 % of the impact energy):
    left out, the account would miss it; the stored energy of a contact that has yielded is
    its unloading curve's, below the loading work (the account would not close with
    Hertz's (2/5) A delta^(5/2) in its place)."""
    s = _scene()
    ref, model, args = _straight(s, rigid=False, damping=False)
    laws = chain_laws_state(chain_laws(s))
    laws.params[:, PARAM_TSUJI] = 0.0  # undamped: the law's own Tsuji column too
    out, _state = _run(model, args, ref.dt, ref.n_steps, ref.meta["sample_every"], laws)
    scale = 0.5 * s.striker.mass * s.striker.impact_velocity**2
    error = out.energy[:, ENERGY3_ERROR]
    assert np.abs(error).max() <= 2e-5 * scale
    assert out.dissipated_plastic[-1] > 1e3 * 2e-5 * scale
    assert np.all(np.diff(out.dissipated_plastic) >= 0.0)  # yielding only ever dissipates
    assert out.energy[:, ENERGY3_DISSIPATED_NORMAL].max() == 0.0


def test_hertz_rows_through_the_laws_are_the_hertz_kernel_bit_for_bit():
    """issue 26 item 4: the law path with every row Hertz's (law id HERTZ, the model's
    Hertz and Tsuji coefficients) on the pair and the bead-tube contacts, on
    tests/core/test_dem3d.py's everything-on scene (a curved chain bent out of the plane
    pressing on four elastic damped tubes, friction and damping on every contact), gives
    the kernel without laws (None: the Hertz calls alone) bit for bit, every history
    (normal_law's Hertz branch is core.contact's Hertz with the same operations), and its
    work of yielding is exactly 0."""
    s = reduced_scene("chain1d", contact__friction__steel_steel=0.3,
                      contact__friction__steel_guide=0.3)
    model, args = _all_on(s)
    # only A and gamma: Hertz rows, the model's own
    hertz = hertz_laws_state(model.pairs[:, LAW3_HERTZ], model.pairs[:, LAW3_TSUJI])
    tubes = hertz_laws_state(model.tube_pairs[:, LAW3_HERTZ], model.tube_pairs[:, LAW3_TSUJI])
    plain, _ = _run(model, args, 2e-7, 1000, 10, None)
    law, _ = _run(model, args, 2e-7, 1000, 10, hertz, tubes)
    assert plain.max_overlap[OVERLAP_BEAD_GUIDE] > 0.0  # the tubes touched
    assert plain.energy[-1, ENERGY3_DISSIPATED_SLIDING] > 0.0
    for name in plain._fields:
        assert np.array_equal(getattr(plain, name), getattr(law, name)), name
    assert np.abs(law.dissipated_plastic).max() == 0.0
