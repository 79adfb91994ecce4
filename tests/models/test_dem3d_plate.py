"""The top plate on dem3d-fe (guides.top_plate.*; docs/model.md section 15.13; issue 26 item
1): core.top_plate's 3-D table, the plate's six DOF a pseudo-node after the tubes', every
tube's top node a slave u_s = T_s q, on the reduced four-tube scene (tests/scenes.py)."""

from __future__ import annotations

import functools
import math
import re

import numpy as np
import pytest

from granchain.core.dem3d import integrate_dem3d
from granchain.core.status import STATUS_OK
from granchain.core.structs3d import (
    ENERGY3_ERROR,
    ENERGY3_TUBE_KINETIC,
    Dem3dRun,
    dem3d_histories,
)
from granchain.core.top_plate import PLATE3_DOF, plate_place
from granchain.models import dem3d, dem3d_setup
from granchain.models.base import simulate
from granchain.models.dem3d_setup import holder_setup, placed_state
from granchain.scene import level_for
from tests.models.test_dem3d import _assert_in_plane_is_dem_fe, _in_plane_pair
from tests.scenes import CONSERVATIVE, FRICTIONLESS, make_scene, reduced_scene, refusal

# a plate on the linkage's springs: its mass and inertia about z, the lateral and in-plane
# rotational springs (the 2-D keys), the top ends free (the plate carries them)
PLATE = {"guides__top_fixed": (), "guides__top_plate__mass": "200 g",
         "guides__top_plate__inertia": "1e-4 kg*m^2",
         "guides__top_plate__lateral_stiffness": "1e4 N/m",
         "guides__top_plate__rotational_stiffness": "10 N*m"}


def test_in_the_plane_the_plate_is_dem_fes():
    """issue 26 item 1: the in-plane reduction (tests/models/test_dem3d.py's pair: the tubes
    held in their planes, frictionless, settled, the light striker) with the same top plate
    on both (200 g, 1e-4 kg m^2, springs 1e4 N/m and 10 N m/rad): the four tubes' top ends
    on one 3-D plate (its z, tilt and twist held with the plane) are dem-fe's two guides on
    its 2-D plate. Within the plate-free reduction's tolerances the sensor force (1e-6 of
    its peak) and the deflection (1 %) agree, and so do the coupled structure's first
    frequency (1e-3) behind t_end: auto, and the dt; each account closes within the
    contract's 2e-5 of the impact energy."""
    _scene, flat, solid = _in_plane_pair(**PLATE)
    f, g = flat.histories["sensor_force"], solid.histories["sensor_force"]
    assert flat.dt == solid.dt and f.shape == g.shape
    assert np.abs(f - g).max() <= 1e-6 * f.max()
    d, e = flat.histories["guide_deflection"], solid.histories["guide_deflection"]
    assert np.abs(d - e).max() <= 1e-2 * np.abs(d).max()
    w = [r.meta["guide_first_bending_frequency_Hz"] for r in (flat, solid)]
    assert abs(w[1] - w[0]) <= 1e-3 * w[0]
    for run in (flat, solid):
        assert abs(run.histories["energy_error"]).max() <= 2e-5 * run.meta["impact_energy_J"]


def test_in_the_plane_the_slider_on_the_plate_is_dem_fes():
    """issue 26 item 1: with a plate the top slider (0.1 N) holds the plate's y, one slider
    with the whole F_c and k_s, as dem-fe's: on the in-plane pair the sensor force (1e-6 of
    its peak; measured 8.4e-8), the deflection (1 %; measured 7.6e-4) and the slider's loss
    (asserted 2e-3 of it; measured 7.6e-4) agree."""
    _scene, flat, solid = _in_plane_pair(**PLATE, guides__top_slide_force="0.1 N")
    f, g = flat.histories["sensor_force"], solid.histories["sensor_force"]
    assert flat.dt == solid.dt and np.abs(f - g).max() <= 1e-6 * f.max()
    d, e = flat.histories["guide_deflection"], solid.histories["guide_deflection"]
    assert np.abs(d - e).max() <= 1e-2 * np.abs(d).max()
    a, b = (r.histories["energy_dissipated_top_slider"] for r in (flat, solid))
    assert a[-1] > 0.0 and np.abs(a - b).max() <= 2e-3 * a[-1]


def test_in_the_plane_the_plate_on_viscoelastic_tubes_is_dem_fes():
    """docs/model.md 16.1: ptfe_viscoelastic tubes clamped to the plate, the in-plane pair
    above: the arms' forces on the tubes' top nodes reach the plate on both levels (dem-fe
    gathers them after its arms, core.top_plate.plate_gather; dem3d-fe's plate kick comes
    after its arms), so the sensor force (1e-6 of its peak; measured 9.3e-8), the
    deflection (1 %; 6.5e-4) and the arms' loss (5e-3 of its end value, the viscoelastic
    pair's tolerance; 2.0e-3) agree, and each account closes within 2e-5 of the impact
    energy (6.4e-6 both)."""
    _scene, flat, solid = _in_plane_pair(**PLATE, guides__material="ptfe_viscoelastic")
    assert flat.dt == solid.dt
    _assert_in_plane_is_dem_fe(flat, solid)
    p, q = (r.histories["energy_dissipated_viscoelastic"] for r in (flat, solid))
    assert p[-1] > 0.0 and np.abs(p - q).max() <= 5e-3 * p[-1]
    for run in (flat, solid):
        assert abs(run.histories["energy_error"]).max() <= 2e-5 * run.meta["impact_energy_J"]


def test_with_consistent_mass_the_plate_kick_solves_the_reduced_mass():
    """docs/model.md 16.1 at dem3d-fe: consistent tubes on the plate. The kernel's factor is
    the tubes' M with the plate's own tensor (for the kinetic energy and the Rayleigh term,
    the slaves coupled to their neighbours), so the plate's solve first takes the slaves'
    part out of the banded solve (W Z^-1 z_s) and then solves the plate's Schur complement
    (core.top_plate.coupling_tail). For random loads on the moving DOF the kick's
    accelerations (core.top_plate.plate_kick after guide_acceleration and the half kick of
    every DOF, as integrate_dem3d) are T (T^T M T)^-1 T^T f by a dense solve within 1e-12
    (measured 4.8e-15), every DOF's velocity moved by half of it (2.4e-15), and the
    factor's kinetic energy of any T-shaped velocity is 1/2 v^T M v with the plate's
    products of inertia (2.2e-16)."""
    from scipy import sparse

    from granchain.core import top_plate
    from granchain.core.beam import guide_acceleration
    from granchain.core.mass3d import tube_kinetic

    s = holder_setup(reduced_scene("dem3d-fe", guides__mass_matrix="consistent", **PLATE))
    m, table = s.model, s.model.top_plate
    nd = m.inverse_mass.size
    assert top_plate.plate_fits(table, m.inverse_mass)
    n = s.plate.base + PLATE3_DOF
    free = np.union1d(np.flatnonzero(m.inverse_mass[:n] > 0.0),
                      top_plate.plate_free_dof(table))
    t = top_plate.plate_reduction(n, free, table)
    mass = sparse.block_diag([tube.mass for tube in s.tubes]
                             + [sparse.csr_matrix(s.plate.own_mass)]).tocsr()
    rng = np.random.default_rng(2)
    moving = np.zeros(nd, dtype=bool)
    moving[free] = True
    for node in s.plate.slaves:
        moving[6 * node:6 * node + 6] = True
    f = np.where(moving, rng.standard_normal(nd), 0.0)
    fg, ga, gv = f.copy(), np.zeros(nd), np.zeros(nd)
    guide_acceleration(fg, m.inverse_mass, m.mass_cholesky, False, ga)
    gv += 0.5 * ga
    top_plate.plate_kick(table, np.zeros(nd), fg, ga, gv, 0.5)
    ref = t @ np.linalg.solve((t.T @ mass @ t).toarray(), t.T @ f[:n])
    assert np.abs(ga[:n] - ref).max() <= 1e-12 * np.abs(ref).max()
    assert np.abs(gv[:n] - 0.5 * ref).max() <= 1e-12 * np.abs(ref).max()
    v = np.zeros(nd)
    v[:n] = t @ rng.standard_normal(t.shape[1])
    kinetic = (tube_kinetic(m.mass_diagonal, m.mass_cholesky, v, np.zeros(nd))
               + top_plate.plate_kinetic_products(table, v))
    assert kinetic == pytest.approx(0.5 * v[:n] @ (mass @ v[:n]), rel=1e-12)


def test_in_the_plane_the_plate_on_consistent_tubes_is_dem_fes():
    """docs/model.md 16.1: consistent tubes clamped to the plate, the in-plane pair: dem-fe
    (its frame's factor without the slaves, the plate's Schur complement) and dem3d-fe (the
    factor with the slaves and the plate's tensor, W Z^-1 taking the slaves out) agree as
    the consistent pair without a plate does: the sensor force to 1e-6 of its peak
    (measured 8.4e-8), the deflection to 1 % (7.6e-4), the coupled first frequency to
    1e-3 (6.7e-12), the dt; each account within 2e-5 of the impact energy (6.4e-6)."""
    _scene, flat, solid = _in_plane_pair(**PLATE, guides__mass_matrix="consistent")
    assert flat.dt == solid.dt
    _assert_in_plane_is_dem_fe(flat, solid)
    w = [r.meta["guide_first_bending_frequency_Hz"] for r in (flat, solid)]
    assert abs(w[1] - w[0]) <= 1e-3 * w[0]
    for run in (flat, solid):
        assert abs(run.histories["energy_error"]).max() <= 2e-5 * run.meta["impact_energy_J"]


HOLDER = {"guides.tubes_per_side": 2, "guides.tube_angle": "45 deg"}
ON = {"guides.top_plate.mass": "200 g", "guides.top_plate.inertia": 1e-4,
      "guides.top_fixed": []}


@pytest.mark.parametrize(("overrides", "message"), [
    ({**HOLDER, **ON, "guides.top_plate.tilt_stiffness": "5 N*m"},
     "guides.top_plate.tilt_stiffness: expected 0 on dem-fe (the plate's motion out of the "
     "bending plane is the 3-D holder's: solver.model dem3d-fe), got '5 N*m'"),
    ({**HOLDER, **ON, "guides.top_plate.twist_inertia": "1e-4 kg*m^2"},
     "guides.top_plate.twist_inertia: expected null on dem-fe (the plate's motion out of the "
     "bending plane is the 3-D holder's: solver.model dem3d-fe), got '1e-4 kg*m^2'"),
    ({**HOLDER, **ON, "solver.model": "dem3d-fe", "guides.top_plate.tilt_stiffness": "5 N*m"},
     "guides.top_plate.tilt_stiffness: expected 0 with guides.out_of_plane: fixed (the plate's "
     "z, tilt and twist are held in the plane with the tubes), got '5 N*m'"),
    ({**HOLDER, "guides.out_of_plane": "free",
      "guides.top_plate.out_of_plane_stiffness": "1e4 N/m"},
     "guides.top_plate.out_of_plane_stiffness: expected no value without "
     "guides.top_plate.mass (the plate is off while its mass is null), got '1e4 N/m'"),
    ({**HOLDER, **ON, "guides.out_of_plane": "free", "guides.top_fixed": ["lateral"]},
     "guides.top_fixed: expected no lateral with guides.top_plate (the plate carries the top "
     "ends' lateral and rotation DOF through guides.top_plate.lateral_stiffness and "
     ".rotational_stiffness; its limits are those fixities): write top_fixed: [] or "
     "[axial], got [lateral]"),
])
def test_the_plates_3d_keys_are_checked_at_load_in_one_line(overrides, message):
    """issue 26 item 1: the plate's keys out of the plane are dem3d-fe's; the 2-D checks
    hold at dem3d-fe (one line naming the key, what was expected and what was given)."""
    assert refusal(overrides, mass=14.1e-3, offset=40.5e-3) == "<config>: " + message


@pytest.mark.parametrize(("overrides", "level"), [
    ({**HOLDER, **ON}, "dem-fe"),
    ({**HOLDER, **ON, "guides.out_of_plane": "free"}, "dem3d-fe"),
])
def test_auto_takes_a_plate_to_dem3d_fe_only_where_the_scene_leaves_the_plane(overrides,
                                                                              level):
    """issue 26 item 1: the plate is a capability of both beam levels (top_plate): auto
    keeps a plate in the plane at dem-fe and takes one on free tubes to dem3d-fe."""
    assert level_for(make_scene(overrides, mass=14.1e-3, offset=40.5e-3)).name == level


def test_the_plates_3d_keys_load_at_dem3d_fe():
    """issue 26 item 1: at dem3d-fe the plate loads with its 3-D keys (SI), and a tilt or
    twist inertia not given is the in-plane one's (the isotropic tensor J I)."""
    scene = make_scene({**HOLDER, **ON, "guides.out_of_plane": "free",
                        "guides.top_plate.tilt_inertia": "2e-4 kg*m^2",
                        "guides.top_plate.twist_stiffness": "5 N*m"},
                       mass=14.1e-3, offset=40.5e-3)
    assert np.array_equal(dem3d_setup.plate_inertia(scene), np.diag([2e-4, 1e-4, 1e-4]))
    assert np.array_equal(dem3d_setup.plate_springs(scene), [0.0, 0.0, 0.0, 0.0, 5.0, 0.0])

# the 3-D keys: springs on the plate's z, tilt and twist, and its tilt and twist inertias
PLATE_3D = {**PLATE, "guides__top_plate__out_of_plane_stiffness": "2e4 N/m",
            "guides__top_plate__tilt_stiffness": "20 N*m",
            "guides__top_plate__twist_stiffness": "5 N*m",
            "guides__top_plate__tilt_inertia": "2e-4 kg*m^2",
            "guides__top_plate__twist_inertia": "3e-4 kg*m^2"}


def test_a_symmetric_scene_on_the_plate_stays_in_the_plane():
    """issue 26 item 1: the curved chain in four free tubes on the plate of PLATE_3D
    (springs and inertias out of the plane too), symmetric about its plane, settled,
    friction on: the plate's slaves keep the symmetry, so the chain stays in the plane to
    round-off (|z| below 1e-12 of the radius; measured 6.5e-17 m) and the right side's mean
    out-of-plane deflection with it, while the tubes spread out of their planes (bending out
    of the plane above a tenth of the strain energy; measured 0.43)."""
    scene = reduced_scene("dem3d-fe", **PLATE_3D)
    h = simulate(scene).histories
    assert np.abs(h["bead_out_of_plane"]).max() <= 1e-12 * scene.beads.radius
    assert np.abs(h["guide_deflection_out_of_plane"]).max() <= 1e-12 * scene.beads.radius
    assert h["energy_guide_bending_out_of_plane"].max() > 0.1 * h["energy_guide_strain"].max()


# a full inertia tensor (kg m^2, global axes): products of inertia the config's principal
# moments do not give, so that the kernel's off-diagonal terms are tested too
TENSOR = np.array([[2e-4, 3e-5, -2e-5], [3e-5, 3e-4, 1e-5], [-2e-5, 1e-5, 1e-4]])


@functools.cache
def _swinging(dt_fraction: float, mass_matrix: str = "lumped") -> tuple:
    """The reduced holder's four free tubes on the plate of PLATE_3D with TENSOR's inertia
    (no gravity, no damping, no friction, the beads clear of the tubes and of the striker),
    the plate set swinging in its six DOF from the unstrained tubes: the kernel run of 2 ms
    at ``dt_fraction`` of the plan's dt. (histories, the plate's initial kinetic energy)."""
    cons = {k.replace(".", "__"): v for k, v in CONSERVATIVE.items()}
    scene = reduced_scene("dem3d-fe", **FRICTIONLESS, **cons, **PLATE_3D,
                          guides__mass_matrix=mass_matrix)
    saved = dem3d_setup.plate_inertia
    dem3d_setup.plate_inertia = lambda _scene: TENSOR
    try:
        s = holder_setup(scene, clearance=1e-3)
    finally:
        dem3d_setup.plate_inertia = saved
    x = placed_state(scene, s)
    x.striker[:] = (x.pos[0, 1] + s.model.beads[0, 2] + 1e-3, 0.0)
    base = s.plate.base
    q_dot = np.array([0.02, 0.01, -0.015, 0.4, -0.3, 0.5])  # m/s and rad/s
    x.tube_vel[base:base + PLATE3_DOF] = q_dot
    plate_place(s.model.top_plate, x.tube_vel)  # the slaves move with it
    kinetic = 0.5 * q_dot @ s.plate.coupled_mass @ q_dot
    dt = dem3d.run_plan(scene, s).dt * dt_fraction
    n, every = int(round(2e-3 / dt)), 100
    out = dem3d_histories(n // every + 1, n // every + 1, scene.beads.count)
    status = integrate_dem3d(s.model, x, Dem3dRun(dt, n, every, every, 1.0, 1e9, 0, 1), out)
    assert status[0] == STATUS_OK
    return out, kinetic


@pytest.mark.parametrize("mass_matrix", ["lumped", "consistent"])
def test_the_energy_account_with_the_plate_closes_to_second_order(mass_matrix):
    """issue 26 item 1: damping, friction and gravity off, the tubes and the plate swinging
    in all six DOF (a full inertia tensor, springs on five DOF): the account (the tubes' and
    the plate's kinetic energy, its products of inertia included, the tubes' strain and the
    plate's springs) closes to Verlet's order: the error falls by 4 when dt halves
    (asserted 3.5-4.5), below 1e-4 of the energy at the plan's dt. At t = 0 the kinetic
    energy is 1/2 q'^T M_q q' with M_q the plate's own mass and its slaves' (to 1e-12):
    the kernel's sum over the slaves' lumped masses and the plate's tensor. With consistent
    tube mass (docs/model.md 16.1: the reduced mass's solve; the kinetic energy from the
    factor of the tubes' M and the plate's tensor) the same: 4.00, 1.2e-16."""
    (coarse, e0), (fine, _) = _swinging(1.0, mass_matrix), _swinging(0.5, mass_matrix)
    assert abs(coarse.energy[0, ENERGY3_TUBE_KINETIC] - e0) <= 1e-12 * e0
    errors = [np.abs(o.energy[:, ENERGY3_ERROR]).max() / e0 for o in (coarse, fine)]
    assert errors[0] <= 1e-4
    assert 3.5 <= errors[0] / errors[1] <= 4.5


def test_a_heavy_plate_on_stiff_springs_has_the_closed_form_modes():
    """issue 26 item 1: the straight holder's four tubes (length L, E I, E A, mass m_t each)
    clamped to a 10 kg plate whose rotations are held by springs of 1e9 N m/rad, on a
    lateral spring k_x = 1e4 N/m and an out-of-plane one k_z = 3e4 N/m: the coupled
    structure's three lowest modes (models.dem3d.coupled_modes, behind t_end: auto) are the
    plate swaying along x and z on its springs and the four guided cantilevers, and riding
    on the four rods along y,

        w_x^2 = (k_x + 4 * 12 E I / L^3) / (M + 4 * 13/35 m_t),   w_z the same with k_z,
        w_y^2 = (4 E A / L) / (M + 4 m_t / 3),

    (Rayleigh's quotient on the static shapes, exact as m_t / M -> 0) within 1e-4
    (measured 6e-6, 7e-6, 3e-5), each mode the plate's own DOF."""
    heavy = {**PLATE, "guides__top_plate__mass": "10 kg",
             "guides__top_plate__out_of_plane_stiffness": "3e4 N/m",
             "guides__top_plate__rotational_stiffness": "1e9 N*m",
             "guides__top_plate__tilt_stiffness": "1e9 N*m",
             "guides__top_plate__twist_stiffness": "1e9 N*m"}
    scene = reduced_scene("dem3d-fe", offset=0.0, **heavy)
    s = holder_setup(scene)
    w, vec = dem3d.coupled_modes(s, 3)
    g = scene.guides
    length = float(np.ptp(s.tubes[0].nodes[:, 1]))
    e, mass = g.material.youngs_modulus, 10.0
    m_t = g.material.density * g.area * length
    sway = 48.0 * e * g.second_moment / length**3
    expected = [math.sqrt((k + sway) / (mass + 4.0 * 13.0 / 35.0 * m_t)) for k in (1e4, 3e4)]
    expected.append(math.sqrt(4.0 * e * g.area / length / (mass + 4.0 * m_t / 3.0)))
    assert np.allclose(w, expected, rtol=1e-4, atol=0.0)
    plate = vec[s.plate.base:s.plate.base + PLATE3_DOF]
    assert list(np.argmax(np.abs(plate), axis=0)) == [0, 2, 1]  # x, z, y


def _stiff_plate(factor: float) -> dict:
    """A plate of 10 kg x ``factor`` on springs of 1e7 N/m x ``factor`` (translations) and
    1e5 N m/rad x ``factor`` (rotations), its y held (top_fixed: [axial])."""
    keys = {"mass": f"{10 * factor} kg", "inertia": f"{0.1 * factor} kg*m^2"}
    keys.update({k: f"{1e7 * factor} N/m" for k in ("lateral_stiffness",
                                                     "out_of_plane_stiffness")})
    keys.update({k: f"{1e5 * factor} N*m" for k in ("rotational_stiffness", "tilt_stiffness",
                                                     "twist_stiffness")})
    return {"guides__top_fixed": ("axial",),
            **{f"guides__top_plate__{k}": v for k, v in keys.items()}}


def test_a_heavy_stiff_plate_tends_to_the_clamped_top_ends():
    """issue 26 item 1: the curved chain in four free tubes, friction and damping on,
    settled, the 0.2 kg striker: a plate heavy and stiff against the tubes holds their top
    ends as a clamp does (top_fixed: [lateral, axial, rotation], all six DOF of each top
    node). Its distance to the clamped run, over the axially held but otherwise free top
    ends' (top_fixed: [axial], no plate), is within 2 % for the in-plane deflection
    (measured 1.1 %) and 5e-4 for the sensor force (measured 1.3e-4), and falls by 10
    (asserted 0.08-0.12; measured 0.100 and 0.100) when the plate's mass and springs grow
    by 10."""
    clamped = simulate(reduced_scene("dem3d-fe", mass=0.2,
                                     guides__top_fixed=("lateral", "axial", "rotation")))
    free = simulate(reduced_scene("dem3d-fe", mass=0.2, guides__top_fixed=("axial",)))
    runs = [simulate(reduced_scene("dem3d-fe", mass=0.2, **_stiff_plate(f))) for f in (1, 10)]
    assert clamped.dt == free.dt == runs[0].dt == runs[1].dt
    for name, bound in (("guide_deflection", 2e-2), ("sensor_force", 5e-4)):
        a = clamped.histories[name]
        reach = np.abs(free.histories[name] - a).max()
        assert reach > 0.0
        ratio = [np.abs(r.histories[name] - a).max() / reach for r in runs]
        assert ratio[0] <= bound
        assert 0.08 <= ratio[1] / ratio[0] <= 0.12


def test_a_plate_table_that_does_not_fit_the_tubes_is_refused():
    """issue 26 item 1: the kernel checks the plate table against the DOF before it reads
    past an array's end (numba checks no bounds): a slave beyond the DOF, or a plate DOF of
    a non-zero inverse mass (it would be moved twice), is refused in one line."""
    scene = reduced_scene("dem3d-fe", **PLATE)
    s = holder_setup(scene)
    out = dem3d_histories(2, 2, scene.beads.count)
    run = Dem3dRun(1e-9, 1, 1, 1, 1.0, 1e9, 0, 1)
    message = ("integrate_dem3d: the top plate's or its slaves' DOF outside the tubes' DOF, "
               "or not of a zero inverse mass")
    beyond = s.model.top_plate.copy()
    beyond[-37] = s.model.inverse_mass.size  # the last slave's first DOF
    moved = s.model.inverse_mass.copy()
    moved[s.plate.base] = 1.0
    for model in (s.model._replace(top_plate=beyond), s.model._replace(inverse_mass=moved)):
        with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
            integrate_dem3d(model, placed_state(scene, s), run, out)


def test_the_coupled_modes_of_a_large_holder_are_the_same_every_time(monkeypatch):
    """issue 26 item 1: past core.beam.DENSE_EIGEN_MAX free DOF the plate's coupled modes
    come from eigsh, whose default start vector is random (ARPACK's seed moves with each
    call): with core.beam's fixed start two calls give the same bits, so t_end: auto and
    the runs are the same every time; they equal the dense solve's to 1e-6 (measured
    1.2e-7: dense eigh's own error, of order eps w_max^2 / w_1^2 on w^2)."""
    import granchain.core.beam as beam

    heavy = {**PLATE, "guides__top_plate__mass": "10 kg", "guides__elements": 40}
    s = holder_setup(reduced_scene("dem3d-fe", offset=0.0, **heavy))
    assert int((s.model.inverse_mass > 0.0).sum()) > beam.DENSE_EIGEN_MAX  # the sparse path
    first, _ = dem3d.coupled_modes(s, 2)
    again, _ = dem3d.coupled_modes(s, 2)
    assert np.array_equal(first, again)
    monkeypatch.setattr(beam, "DENSE_EIGEN_MAX", 10**9)  # the dense solve, same matrices
    dense, _ = dem3d.coupled_modes(s, 2)
    assert np.allclose(first, dense, rtol=1e-6, atol=0.0)
