"""The dem3d-fe kernel (granchain/core/dem3d.py; docs/model.md section 15.7; issue 26 item
1): beads with six DOF between the striker and the sensor, in four 3-D tubes.

One kernel specialisation for every test (the same array types), small scenes: five beads,
four tubes of four elements, a fraction of a millisecond."""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np
import pytest

from granchain.assembly import (
    bead_bead_mindlin,
    bead_flat_mindlin,
    bead_guide_mindlin,
    effective_modulus,
    tsuji_coefficient,
)
from granchain.core.beam3d import (
    build_curved_tube,
    circular_section,
    element_lanes,
    internal_force,
)
from granchain.core.dem3d import dem3d_forces, dem3d_work, integrate_dem3d
from granchain.core.status import STATUS_ENERGY_GROWTH, STATUS_NONFINITE, STATUS_OK
from granchain.core.structs import EXTREMA_MAX_DEFLECTION, EXTREMA_PEAK_FORCE
from granchain.core.structs3d import (
    ENERGY3_BEAD_TRANSLATION,
    ENERGY3_DISSIPATED_NORMAL,
    ENERGY3_DISSIPATED_RAYLEIGH,
    ENERGY3_DISSIPATED_SLIDING,
    ENERGY3_DISSIPATED_TANGENTIAL,
    ENERGY3_ERROR,
    ENERGY3_GRAVITY,
    ENERGY3_HERTZ,
    ENERGY3_STRIKER,
    ENERGY3_TUBE_KINETIC,
    ENERGY3_TUBE_STRAIN,
    NO_LANES,
    Dem3dModel,
    Dem3dRun,
    assemble_tubes,
    dem3d_histories,
    dem3d_state,
)
from granchain.core.tube_contact import straight_tube_hertz
from granchain.geometry3d import build_holder
from granchain.models import chain1d
from tests.scenes import REDUCED_OFFSET, reduced_scene

CLAMP = ("axial", "lateral", "rotation", "torsion")
THETA = math.radians(45.0)
SPEED = 0.443  # m/s, the paper's impact speed
# rotation by +90 deg about the chain axis y: (x, y, z) -> (z, y, -x), exact in floats
Q90 = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def _scene(friction=0.0):
    return reduced_scene("chain1d", contact__friction__steel_steel=friction,
                         contact__friction__steel_guide=friction)


def _holder_model(s, offset=0.0, clearance=0.0, amplitude=0.0, rigid=False, friction=False,
                  damping=False, rayleigh=(0.0, 0.0), rotation=None, positions=None,
                  elements=4, skip=True, lumped=True):
    """The scene ``s``'s beads, striker and laws (the chain1d model's masses, Hertz and
    Tsuji coefficients) in geometry3d's four tubes at 45 deg, turned by ``rotation`` about
    the origin (it must keep y: the striker, gravity and the sensor are along y); ``lumped``
    False: consistent tubes (core.mass3d's factor). Returns (model, state arguments)."""
    n = s.beads.count
    chain = chain1d.build_chain(s)
    r, rg = s.beads.radius, s.guides.radius
    holder = build_holder("sine", offset, n, r, rg, clearance, elements, 2, THETA,
                          out_of_plane_amplitude=amplitude)
    q = np.eye(3) if rotation is None else rotation
    mat = s.guides.material
    section = circular_section(s.guides.area, s.guides.second_moment)
    tubes = [build_curved_tube(line.nodes @ q.T, line.frames @ q.T, mat.youngs_modulus,
                               mat.poisson_ratio, section, mat.density, lumped=lumped,
                               element_axes=line.element_frames() @ q.T, bottom_fixed=CLAMP,
                               top_fixed=("lateral",))
             for line in holder.tubes]
    asm = assemble_tubes(tubes, [rigid] * len(tubes))
    m = chain.mass
    beads = np.column_stack([m[1:], 0.4 * m[1:] * r * r, np.full(n, r)])
    alpha_n, alpha_t = s.contact.damping("steel_steel") if damping else (0.0, 0.0)
    k_pair = np.array([bead_flat_mindlin(s, s.striker.material)]
                      + [bead_bead_mindlin(s)] * (n - 1) + [bead_flat_mindlin(s, s.sensor)])
    mu = s.contact.mu_steel_steel if friction else 0.0
    tsuji = chain.tsuji_coef if damping else np.zeros(n + 1)
    pairs = np.column_stack([chain.hertz_coef, tsuji, k_pair,
                             alpha_t * np.sqrt(m[1] * k_pair), np.full(n + 1, mu)])
    e_star = effective_modulus(s.beads.material, mat)
    a_tube = straight_tube_hertz(r, rg, e_star)
    k_tube = bead_guide_mindlin(s)
    tube_law = [a_tube, tsuji_coefficient(alpha_n, m[1], a_tube), k_tube,
                alpha_t * math.sqrt(m[1] * k_tube),
                s.contact.mu_steel_guide if friction else 0.0]
    model = Dem3dModel(beads, pairs, np.tile(tube_law, (n * len(tubes), 1)), float(m[0]),
                       s.gravity_along, np.array([1, 1, int(skip)]), asm.elem_nodes,
                       asm.elem, asm.tube_elems, np.full(len(tubes), rg), asm.mass_diagonal,
                       asm.inverse_mass, np.array(rayleigh, float), asm.longest_element,
                       mass_cholesky=asm.mass_cholesky,
                       elem_lanes=element_lanes(asm.elem, asm.elem_nodes))
    pos = holder.beads.copy() if positions is None else positions
    pos = pos @ q.T
    striker = np.array([pos[0, 1] + r, -SPEED])
    return model, (pos, np.zeros((n, 3)), np.zeros((n, 3)), striker, asm.inverse_mass.size,
                   asm.tube_elems)


def _run(model, state_args, dt, n_steps, every, tolerance=1e-3):
    """A run of ``n_steps`` that must pass the stability guard (1e-3 of the impact
    energy by default)."""
    state = dem3d_state(*state_args)
    out = dem3d_histories(n_steps // every + 1, n_steps // every + 1, state.pos.shape[0])
    run = Dem3dRun(dt, n_steps, every, every, 0.5 * model.striker_mass * SPEED**2, tolerance,
                   0, 1)
    assert integrate_dem3d(model, state, run, out) == (STATUS_OK, n_steps, out.time.size,
                                                     out.energy.shape[0])
    return out, state


def _impact_energy(s):
    return 0.5 * s.striker.mass * SPEED**2


def test_a_straight_chain_in_four_rigid_tubes_with_clearance_is_chain1d():
    """issue 26 item 1: a straight chain in four rigid tubes at 45 deg that no bead touches
    (clearance 1 mm) is chain1d, run by the chain1d level itself on the same scene: the same
    settled start, dt, masses, Hertz and Tsuji coefficients; friction on (mu 0.3), which a
    straight chain never engages. The scheme and the law are the same, so the sensor force
    histories agree to round-off (asserted 1e-12 of the peak; measured 2e-17), and so do
    the energy account's terms (kinetic, Hertz, gravity, normal damping's work; asserted
    1e-12 of the impact energy, measured 1.4e-15)."""
    _straight_is_chain1d(_scene(friction=0.3))


def test_a_precompressed_straight_chain_in_four_rigid_tubes_is_chain1d():
    """issue 26 item 4 (striker.precompression, docs/model.md section 23): the same chain
    with F0 = 10 N (36 bead weights) held on bead 1 towards the sensor, as the kernel's
    Dem3dModel.precompression and as chain1d's, from chain1d's settled start (every contact
    at F0 + c m g): the sensor force to 1e-12 of its peak and the energy terms to 1e-12 of
    the impact energy again (measured 1.8e-17 and 8e-14: the gravity term, with the held
    force's potential F0 y_1 in it as chain1d's, is 155 impact energies, so its round-off
    is larger); the sensor starts at N m g + F0 (1e-11; measured 1.7e-13)."""
    plain = _scene(friction=0.3)
    s = plain.replace(striker=dataclasses.replace(plain.striker, precompression=10.0))
    out = _straight_is_chain1d(s)
    weight = chain1d.build_chain(s).mass[1:].sum() * s.gravity_along
    assert out.contact_force[0, -1] == pytest.approx(weight + 10.0, rel=1e-11)


def _straight_is_chain1d(s):
    """The straight chain of scene ``s`` (reduced, chain1d's) in four rigid tubes 1 mm clear
    of every bead, from chain1d's settled start, against the chain1d level's run of ``s``
    (the bounds of the test above); the kernel's histories."""
    ref = chain1d.simulate(s)
    z = chain1d.initial_state(s, chain1d.build_chain(s)).height
    n = s.beads.count
    positions = np.column_stack([np.zeros(n), z[1:], np.zeros(n)])
    model, args = _holder_model(s, clearance=1e-3, rigid=True, friction=True, damping=True,
                                positions=positions)
    model = model._replace(precompression=float(s.striker.precompression))
    args = (args[0], args[1], args[2], np.array([z[0], -s.striker.impact_velocity]),
            *args[4:])
    every = ref.meta["sample_every"]
    out, state = _run(model, args, ref.dt, ref.n_steps, every)
    force = ref.histories["sensor_force"]
    assert np.allclose(out.time, ref.histories["t"], rtol=1e-13, atol=0.0)
    assert np.abs(out.contact_force[:, -1] - force).max() <= 1e-12 * force.max()
    assert force.max() > 10.0 * force[0]  # the wave reached the sensor
    # the same energy account, term by term (chain1d's gravity from its start)
    h, e = ref.histories, out.energy
    scale = _impact_energy(s)
    for mine, theirs in ((e[:, ENERGY3_BEAD_TRANSLATION] + e[:, ENERGY3_STRIKER],
                          h["energy_kinetic"]),
                         (e[:, ENERGY3_HERTZ], h["energy_contact"]),
                         (e[:, ENERGY3_GRAVITY] - e[0, ENERGY3_GRAVITY], h["energy_gravity"]),
                         (e[:, ENERGY3_DISSIPATED_NORMAL], h["energy_dissipated"])):
        assert np.abs(mine - theirs).max() <= 1e-12 * scale
    # nothing left the axis, nothing touched a tube, the tubes never moved
    assert np.abs(out.bead_position[:, :, [0, 2]]).max() == 0.0
    assert np.abs(state.tan_tubes).max() == 0.0 and np.abs(state.tube_dof).max() == 0.0
    return out


def test_without_damping_and_friction_the_energy_closes_at_second_order():
    """issue 26 item 1: a bead line bent out of the plane (geometry3d's half-sine profile,
    50 um, into the +z tubes: every interior bead starts on two elastic tubes, clamped at
    the bottom, held laterally at the top) struck at 0.443 m/s, damping and friction off,
    gravity on: the energy account (kinetic of beads, spins, striker and tubes, tube strain,
    Hertz, gravity) closes to 1e-4 of the impact energy and its largest error falls by
    3.5-4.5 as dt halves (velocity Verlet's second order; measured 7.6e-6 and 3.98)."""
    s = _scene()
    e_in = _impact_energy(s)
    model, args = _holder_model(s, amplitude=50e-6)
    out, state = _closes_at_second_order(model, args, e_in, 3e-4)
    # the tubes took part: they were strained, and they pushed the beads back to the axis
    assert out.energy[:, ENERGY3_TUBE_STRAIN].max() > 1e-3 * e_in
    assert out.energy[0, ENERGY3_HERTZ] > 1e-2 * e_in
    assert np.abs(state.tube_dof).max() > 0.0
    z = out.bead_position[:, 1:-1, 2]
    assert np.abs(z[-1] - z[0]).max() > 0.1 * 50e-6


def test_with_a_held_precompression_the_energy_closes_at_second_order():
    """issue 26 item 4 (striker.precompression, docs/model.md section 23): the scene above
    (damping and friction off, the bead line bent 50 um into the +z tubes) with F0 = 10 N
    held on bead 1 along -y from t = 0 (a step load on the placed chain): the account, the
    held force's potential F0 y_1 in its gravity term, closes to 1e-4 of the impact energy
    and its largest error falls by 3.5-4.5 as dt halves (measured 8.1e-6 and 3.98, F0 = 0's
    7.6e-6 and 3.98); without that term it would miss by the held force's work, over 1e-2
    of the impact energy (measured 5.7e-2)."""
    s = _scene()
    e_in = _impact_energy(s)
    held = 10.0
    model, args = _holder_model(s, amplitude=50e-6)
    out, _ = _closes_at_second_order(model._replace(precompression=held), args, e_in, 3e-4)
    # the held force did work: bead 1 moved along it, and the account needs it
    work = held * (out.bead_position[:, 0, 1] - out.bead_position[0, 0, 1])
    assert np.abs(work).max() > 1e-2 * e_in
    assert np.abs(out.energy[:, ENERGY3_ERROR] - work).max() > 1e-2 * e_in


def test_on_a_tilted_chain_the_energy_closes_at_second_order():
    """docs/model.md section 22 (gravity_angle at dem3d-fe): the scene above (damping and
    friction off, the bead line bent 50 um into the +z tubes) tilted by 60 deg: g cos 60 deg
    along the chain (Dem3dModel.gravity, the striker's too) and g sin 60 deg across it on
    every bead towards -x (Dem3dModel.gravity_lateral) from t = 0, on the placed chain: the
    account, the lateral potential m g_l x in its gravity term, closes to 1e-4 of the impact
    energy and its largest error falls by 3.5-4.5 as dt halves (measured 7.6e-6 and 3.98);
    the beads moved towards -x (by up to 0.38 um), and without that term the account would
    miss by the lateral weights' work, over ten times the finer run's largest error
    (measured 7.8e-5 of the impact energy against 1.9e-6)."""
    s = _scene().replace(gravity_angle=math.radians(60.0))
    assert s.gravity_along == pytest.approx(0.5 * s.gravity, rel=1e-12)
    e_in = _impact_energy(s)
    model, args = _holder_model(s, amplitude=50e-6)
    model = model._replace(gravity_lateral=s.gravity_lateral)
    out, _ = _closes_at_second_order(model, args, e_in, 3e-4)
    x = out.bead_position[:, :, 0]
    assert x.max() <= 0.0 and x.min() < -1e-7  # pressed towards the lower tubes
    work = s.gravity_lateral * ((x - x[0]) * model.beads[:, 0]).sum(axis=1)
    error = np.abs(out.energy[:, ENERGY3_ERROR]).max()
    assert np.abs(out.energy[:, ENERGY3_ERROR] - work).max() > 10.0 * error


def _all_on(s, rotation=None, amplitude=30e-6, lumped=True):
    """A curved chain (the reduced dem2d scenes' 4 mm sine) bent out of the plane, in four
    elastic tubes with Rayleigh damping, with friction and Tsuji damping on every contact."""
    return _holder_model(s, offset=REDUCED_OFFSET, amplitude=amplitude, friction=True,
                         damping=True, rayleigh=(50.0, 1e-6), rotation=rotation,
                         lumped=lumped)


def _closes_at_second_order(model, args, e_in: float, t_end: float):
    """Runs to ``t_end`` at dt = 0.2 and 0.1 us: the energy account's largest error under
    1e-4 of ``e_in`` and falling 3.5-4.5 times as dt halves; the finer run's (out, state)."""
    errors = []
    for dt in (2e-7, 1e-7):
        out, state = _run(model, args, dt, int(round(t_end / dt)), int(round(2e-6 / dt)))
        errors.append(np.abs(out.energy[:, ENERGY3_ERROR]).max())
    assert errors[0] < 1e-4 * e_in
    assert 3.5 < errors[0] / errors[1] < 4.5
    return out, state


def test_the_scene_turned_about_the_chain_axis_gives_the_turned_histories():
    """issue 26 item 1: the whole scene (beads, the out-of-plane profile, the four curved
    tubes with their nodal frames and element axes) turned by 90 deg about the chain axis y,
    (x, y, z) -> (z, y, -x), with everything on (friction, Tsuji and tangential damping,
    Rayleigh): the same sensor force and energies to round-off, the bead positions turned
    (asserted 1e-10 of the peak force and 1e-12 of the radius; measured 9e-18 and 4e-18:
    the turned coordinates are exact, only the order of the sums differs)."""
    s = _scene(friction=0.3)
    dt, n = 1e-7, 2000
    base = _run(*_all_on(s), dt, n, 20)[0]
    turned = _run(*_all_on(s, rotation=Q90), dt, n, 20)[0]
    peak = base.contact_force[:, -1].max()
    assert np.abs(turned.contact_force[:, -1] - base.contact_force[:, -1]).max() <= 1e-10 * peak
    assert np.abs(turned.bead_position - base.bead_position @ Q90.T).max() <= (
        1e-12 * s.beads.radius)
    assert np.allclose(turned.energy, base.energy, rtol=0.0, atol=1e-10 * _impact_energy(s))
    # the run is not trivial: the beads slid on the tubes and moved out of the plane
    assert base.energy[-1, ENERGY3_DISSIPATED_SLIDING] > 0.0
    assert base.energy[-1, ENERGY3_DISSIPATED_RAYLEIGH] > 0.0
    assert np.abs(np.diff(base.bead_position[:, :, 2], axis=0)).max() > 0.0


def test_a_symmetric_in_plane_scene_stays_in_the_plane():
    """issue 26 item 1: beads at z = 0 on the curved centre line (4 mm sine), the four tubes
    mirror images about z = 0, everything on (friction, damping, Rayleigh): every bead's
    |z| stays below 1e-12 of its radius over the run (measured: exactly 0, the mirrored tubes'
    arithmetic is the same with the signs flipped, so their z forces cancel exactly; the
    spins stay about z alone), while the beads load the tubes in the plane."""
    s = _scene(friction=0.3)
    out, state = _run(*_all_on(s, amplitude=0.0), 1e-7, 2000, 20)
    assert np.abs(out.bead_position[:, :, 2]).max() <= 1e-12 * s.beads.radius
    assert np.abs(state.spin[:, :2]).max() <= 1e-9 * np.abs(state.spin[:, 2]).max()
    assert out.energy[:, ENERGY3_TUBE_STRAIN].max() > 0.0
    assert out.energy[-1, ENERGY3_DISSIPATED_NORMAL] > 0.0
    assert out.energy[-1, ENERGY3_DISSIPATED_TANGENTIAL] > 0.0


def test_with_friction_and_damping_the_booked_dissipation_closes_the_account():
    """issue 26 item 1: the curved chain bent out of the plane with everything on (Tsuji
    and tangential dashpots, Coulomb sliding on beads and tubes, Rayleigh damping of the
    tubes): 12 % of the impact energy is dissipated in 0.4 ms, booked by mechanism, and the
    balance (energies plus dissipation minus the start) closes to 1e-4 of the impact energy,
    its largest error falling by 3.5-4.5 as dt halves (measured 5.7e-6 and 4.02): the
    springs advanced by the midpoint rule and the trapezoid of the damping powers keep the
    scheme second order, as on dem-fe."""
    s = _scene(friction=0.3)
    e_in = _impact_energy(s)
    out = _closes_at_second_order(*_all_on(s), e_in, 4e-4)[0]
    booked = out.energy[-1, [ENERGY3_DISSIPATED_NORMAL, ENERGY3_DISSIPATED_TANGENTIAL,
                              ENERGY3_DISSIPATED_SLIDING, ENERGY3_DISSIPATED_RAYLEIGH]]
    assert (booked > 1e-4 * e_in).all()
    assert booked.sum() > 0.1 * e_in


@pytest.mark.parametrize("everything", [False, True])
def test_with_consistent_tubes_the_energy_closes_at_second_order(everything):
    """issue 26 item 1: the two scenes above with consistent tube mass (core.mass3d's banded
    factor): damping and friction off (the bead line bent 50 um out of the plane) and
    everything on (Tsuji, tangential dashpots, Coulomb sliding, Rayleigh alpha M + beta K
    with the consistent M): the account closes to 1e-4 of the impact energy and its largest
    error falls by 3.5-4.5 as dt halves (measured 3.98 and 4.02). The tubes' kinetic energy
    is (1/2) v^T M v with the dense consistent M (1e-12), and the run is not the lumped
    one's (the tubes' motion differs), though both models are one numba type (the lumped
    factor is an empty (0, 0) array: no second specialisation of the kernel)."""
    s = _scene(friction=0.3 if everything else 0.0)
    e_in = _impact_energy(s)
    model, args = (_all_on(s, lumped=False) if everything
                   else _holder_model(s, amplitude=50e-6, lumped=False))
    assert model.mass_cholesky.shape == (12, model.inverse_mass.size)
    out, state = _closes_at_second_order(model, args, e_in, 3e-4)
    n = model.mass_cholesky.shape[1]
    lower = np.zeros((n, n))
    for i in range(12):
        lower[np.arange(i, n), np.arange(n - i)] = model.mass_cholesky[i, :n - i]
    v = state.tube_vel
    assert out.energy[-1, ENERGY3_TUBE_KINETIC] == pytest.approx(
        0.5 * v @ lower @ lower.T @ v, rel=1e-12)
    assert out.energy[-1, ENERGY3_TUBE_KINETIC] > 1e-6 * e_in
    if everything:
        assert out.energy[-1, ENERGY3_DISSIPATED_RAYLEIGH] > 0.0
    lumped_model, lumped_args = (_all_on(s) if everything
                                 else _holder_model(s, amplitude=50e-6))
    assert numba.typeof(lumped_model) == numba.typeof(model)  # one compiled kernel for both
    lumped_state = _run(lumped_model, lumped_args, 1e-7, 3000, 20)[1]
    assert np.abs(lumped_state.tube_dof - state.tube_dof).max() > 1e-3 * np.abs(
        state.tube_dof).max()


def test_tubes_of_mixed_masses_and_mismatched_arrays_are_refused():
    """issue 26 item 1: the kernel takes every tube lumped (a diagonal, nodal frames) or
    every tube consistent (core.mass3d's factor): a mix is refused in one line; arrays of
    the wrong sizes are refused before the kernel reads past their ends."""
    s = _scene()
    line = build_holder("sine", 0.0, 5, s.beads.radius, s.guides.radius, 0.0, 4, 2,
                        THETA).tubes[0]
    mat = s.guides.material
    section = circular_section(s.guides.area, s.guides.second_moment)
    consistent = build_curved_tube(line.nodes, line.frames, mat.youngs_modulus,
                                   mat.poisson_ratio, section, mat.density, lumped=False,
                                   element_axes=line.element_frames())
    with pytest.raises(ValueError) as err:
        assemble_tubes([consistent, dataclasses.replace(consistent, lumped=True)],
                       [False, False])
    assert str(err.value) == ("tubes: expected every tube's mass consistent as tube 0's, got "
                              "another in tube 1")
    model, args = _holder_model(s)
    state = dem3d_state(args[0][:4], *args[1:])  # one bead fewer than the model's
    with pytest.raises(ValueError, match="^integrate_dem3d: the model's, state's and "):
        integrate_dem3d(model, state, Dem3dRun(1e-7, 10, 5, 5, 1.0, 1e-3, 0, 1),
                        dem3d_histories(3, 3, 4))


def test_skipping_open_tube_pairs_that_cannot_have_closed_changes_nothing():
    """issue 26 item 1: the open-pair skip (FLAG3_SKIP_OPEN, core.dem2d's rule: a pair found
    open by a gap h is not searched until twice the speed bound's travel has grown by h) on
    the curved scene, everything on, where contacts open and close: the histories equal
    the run that searches every pair every step (asserted 1e-12 of the peak force and of
    the radius; measured bit for bit), while pairs were being skipped at the end."""
    s = _scene(friction=0.3)
    every, skipped = [], None
    for skip in (False, True):
        model, args = _holder_model(s, offset=REDUCED_OFFSET, amplitude=30e-6, friction=True,
                                    damping=True, rayleigh=(50.0, 1e-6), skip=skip)
        out, state = _run(model, args, 1e-7, 4000, 20)
        every.append(out)
        n = state.pos.shape[0]
        moved = (state.travel[:n, None] + state.travel[None, n:]).ravel()  # pair i T + t
        skipped = int((state.tube_revisit > moved).sum())
    peak = every[0].contact_force[:, -1].max()
    sensor = [run.contact_force[:, -1] for run in every]
    assert np.abs(sensor[1] - sensor[0]).max() <= 1e-12 * peak
    assert np.abs(every[1].bead_position - every[0].bead_position).max() <= (
        1e-12 * s.beads.radius)
    assert skipped > 0


def test_the_step_takes_the_tubes_internal_force_bit_for_bit_from_the_lanes():
    """docs/performance.md "Issue 26: the dem3d-fe step": dem3d_forces' tube loads, with no
    bead-tube pair, are the scalar kernel's -K u + beta (-K v) bit for bit
    (core.beam3d.internal_force, then the Rayleigh sum in the kernel's order) from the
    model's structure-of-arrays table (Dem3dModel.elem_lanes: internal_force_lanes, both
    calls) on the curved scene's tubes, five elements each (20: two blocks of lanes, the
    last padded), at a random u and v; a model without the table is refused in one line."""
    s = _scene(friction=0.3)
    beta = 1e-6
    model, args = _holder_model(s, offset=REDUCED_OFFSET, amplitude=30e-6, friction=True,
                                damping=True, rayleigh=(0.0, beta), elements=5)
    model = model._replace(tube_elems=model.tube_elems[:0])  # no bead-tube contact
    state = dem3d_state(*args)
    n, nd = state.pos.shape[0], state.tube_dof.size
    rng = np.random.default_rng(5)
    u, v = rng.standard_normal(nd) * 1e-6, rng.standard_normal(nd) * 1e-3
    work = dem3d_work(n, 0, nd)

    def forces(m):
        return dem3d_forces(m, state.pos, state.vel, state.spin, state.vel, state.spin,
                            state.striker[0], state.striker[1], state.striker[1], u, v, v,
                            state, 0.0, work)

    forces(model)
    want, kv = np.zeros(nd), np.zeros(nd)
    internal_force(u, model.elem_nodes, model.elem, want)
    internal_force(v, model.elem_nodes, model.elem, kv)
    want += beta * kv
    assert np.abs(want).max() > 0.0
    assert np.array_equal(work.tube_force, want)
    with pytest.raises(ValueError, match="expected core.beam3d.element_lanes") as err:
        forces(model._replace(elem_lanes=NO_LANES))
    assert "\n" not in str(err.value)


def test_the_stability_guard_stops_a_blown_up_or_drifting_run():
    """issue 26 item 1: the guard (core.status.energy_guard) at every sample stride: a step
    far beyond the tubes' stability limit (dt = 20 us against the twist's ~3 us) stops with
    STATUS_NONFINITE or STATUS_ENERGY_GROWTH before the end; a sound run held to a
    tolerance below its own second-order error (1e-9 of the impact energy) stops with
    STATUS_ENERGY_GROWTH at the first sample past it, its rows up to there written."""
    s = _scene()
    model, args = _holder_model(s, amplitude=50e-6)
    e_in = _impact_energy(s)
    state = dem3d_state(*args)
    out = dem3d_histories(101, 101, s.beads.count)
    status, steps, _rows, _ = integrate_dem3d(
        model, state, Dem3dRun(2e-5, 1000, 10, 10, e_in, 1e-3, 0, 1), out)
    assert status in (STATUS_NONFINITE, STATUS_ENERGY_GROWTH) and steps < 1000
    state = dem3d_state(*args)
    out = dem3d_histories(16, 16, s.beads.count)
    status, steps, _, rows = integrate_dem3d(
        model, state, Dem3dRun(2e-7, 1500, 100, 100, e_in, 1e-9, 0, 1), out)
    assert status == STATUS_ENERGY_GROWTH and steps % 100 == 0 and steps < 1500
    assert rows == steps // 100 + 1
    assert np.abs(out.energy[rows - 1, ENERGY3_ERROR]) > 1e-9 * e_in
    assert (np.abs(out.energy[:rows - 1, ENERGY3_ERROR]) <= 1e-9 * e_in).all()


def test_two_strides_the_slow_phase_and_the_extrema_over_every_step():
    """issue 26 item 1 (the level's sampling): the slow rows at every 4th fast stride are the
    one-stride run's rows at those steps bit for bit, the fast rows unchanged; the in-plane
    and out-of-plane deflections are their weighted DOF sums (here one tube's x and z DOF of
    one node, from the start); the extrema over every step bound the samples' (the peak
    sensor force a parabola through three steps, the overlaps by type). After the switch,
    steps of 2 dt: the run ends at the same time in fewer steps, its energy account closed
    to 1e-4 of the impact energy (damping and friction off)."""
    s = _scene()
    model, args = _holder_model(s, amplitude=50e-6)
    e_in = _impact_energy(s)
    dt, n, every = 1e-7, 2400, 20
    node_dof = np.array([[6 * 3, 6 * 3 + 1, 6 * 3 + 2]] * 2, dtype=np.int64)
    weight = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    runs = []
    for slow in (every, 4 * every):
        state = dem3d_state(*args)
        out = dem3d_histories(n // every + 1, n // slow + 1, s.beads.count, node_dof, weight)
        run = Dem3dRun(dt, n, every, slow, e_in, 1e-3, 0, 1)
        assert integrate_dem3d(model, state, run, out) == (STATUS_OK, n, n // every + 1,
                                                           n // slow + 1)
        runs.append((out, state))
    (one, _), (two, end) = runs
    for name in ("time", "contact_force", "striker", "bead_position"):
        assert np.array_equal(getattr(one, name), getattr(two, name)), name
    for name in ("energy", "deflection", "bead_out_of_plane", "tube_strain"):
        assert np.array_equal(getattr(one, name)[::4], getattr(two, name)), name
    assert np.array_equal(two.deflection[-1], weight @ end.tube_dof[node_dof[0]])
    assert np.abs(two.deflection).max() > 0.0
    assert two.extrema[EXTREMA_PEAK_FORCE] >= one.contact_force[:, -1].max()
    assert two.extrema[EXTREMA_MAX_DEFLECTION] >= np.abs(one.deflection[:, 0]).max()
    assert (two.max_overlap > 0.0).all()
    # the slow phase: from step 800 on, 2 dt a step (every slow stride as long in time)
    state = dem3d_state(*args)
    out = dem3d_histories(800 // every + 1, n // (4 * every) + 1, s.beads.count)
    run = Dem3dRun(dt, 800 + (n - 800) // 2, every, 4 * every, e_in, 1e-3, 800, 2)
    assert integrate_dem3d(model, state, run, out)[0] == STATUS_OK
    assert np.abs(out.energy[:, ENERGY3_ERROR]).max() < 1e-4 * e_in
    assert np.array_equal(out.energy[:11], two.energy[:11])  # the same up to the switch
    assert abs(state.striker[0] - end.striker[0]) < 1e-3 * abs(end.striker[0] - args[3][0])
