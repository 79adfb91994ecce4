"""The top plate: both guides' top ends clamped to one rigid plate on the linkage's springs
(docs/model.md section 16)."""

import math

import numpy as np
import pytest
from scipy.linalg import eigh

from granchain.config import ConfigError, build_config
from granchain.core import top_plate
from granchain.core.beam import guide_acceleration
from granchain.core.dem2d import integrate_dem2d, mechanisms_of
from granchain.core.structs import BEAD_MASS, Dem2dVerletRun, dem2d_histories
from granchain.core.top_plate import (
    TS_COUNT,
    TS_FORCE,
    TS_SLIDER0,
    TS_STIFFNESS,
    slider_forces,
)
from granchain.models import dem
from granchain.models.base import simulate
from granchain.models.registry import LEVELS
from tests.conftest import make_scene
from tests.scenes import reduced_scene, with_solver

MASS, INERTIA, K_LATERAL, K_ROTATION = 0.2, 2e-4, 1e4, 10.0
PLATE = {"guides.top_plate.mass": f"{MASS} kg", "guides.top_plate.inertia": f"{INERTIA} kg*m^2",
         "guides.top_plate.lateral_stiffness": f"{K_LATERAL} N/m",
         "guides.top_plate.rotational_stiffness": f"{K_ROTATION} N*m", "guides.top_fixed": []}
# the same plate in reduced_scene's spelling
REDUCED_PLATE = {k.replace(".", "__"): v for k, v in PLATE.items()}


def _independent_modes(nodes_per_guide: list[np.ndarray], ea: float, ei: float, rho_a: float,
                       count: int) -> np.ndarray:
    """Two straight vertical guides, clamped at the bottom, their top nodes clamped to a
    plate (x, y, phi) of mass MASS, INERTIA on springs K_LATERAL, K_ROTATION: assembled here
    from the textbook element matrices (local u axial = +y, w lateral = -x, theta), HRZ
    lumped, the slaves eliminated by hand. The lowest ``count`` omegas."""
    blocks_k, blocks_m = [], []
    for nodes in nodes_per_guide:
        n = nodes.shape[0]
        k = np.zeros((3 * n, 3 * n))
        m = np.zeros(3 * n)
        for e in range(n - 1):
            le = float(nodes[e + 1, 1] - nodes[e, 1])
            a, b = ea / le, ei / le**3
            ke = np.zeros((6, 6))
            ke[np.ix_([0, 3], [0, 3])] = a * np.array([[1, -1], [-1, 1]])
            ke[np.ix_([1, 2, 4, 5], [1, 2, 4, 5])] = b * np.array(
                [[12, 6 * le, -12, 6 * le], [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                 [-12, -6 * le, 12, -6 * le], [6 * le, 2 * le**2, -6 * le, 4 * le**2]])
            sl = slice(3 * e, 3 * e + 6)
            k[sl, sl] += ke
            me = rho_a * le
            m[sl] += [me / 2, me / 2, me * le**2 / 78, me / 2, me / 2, me * le**2 / 78]
        blocks_k.append(k)
        blocks_m.append(m)
    centre_x = 0.5 * (nodes_per_guide[0][-1, 0] + nodes_per_guide[1][-1, 0])
    # reduced unknowns: the interior nodes of each guide, then the plate (x, y, phi)
    sizes = [3 * (nodes.shape[0] - 2) for nodes in nodes_per_guide]
    n_red = sum(sizes) + 3
    k_red = np.zeros((n_red, n_red))
    m_red = np.zeros((n_red, n_red))
    offset = 0
    for g, nodes in enumerate(nodes_per_guide):
        n = nodes.shape[0]
        t = np.zeros((3 * n, n_red))
        t[3:3 * (n - 1), offset:offset + sizes[g]] = np.eye(sizes[g])
        top = 3 * (n - 1)
        t[top, n_red - 2] = 1.0  # u = y + phi (x_g - x_c)
        t[top, n_red - 1] = nodes[-1, 0] - centre_x
        t[top + 1, n_red - 3] = -1.0  # w = -x
        t[top + 2, n_red - 1] = 1.0  # theta = phi
        k_red += t.T @ blocks_k[g] @ t
        m_red += t.T @ np.diag(blocks_m[g]) @ t
        offset += sizes[g]
    k_red[np.diag_indices(n_red)[0][-3:], np.diag_indices(n_red)[1][-3:]] += [K_LATERAL, 0.0,
                                                                              K_ROTATION]
    m_red[np.diag_indices(n_red)[0][-3:], np.diag_indices(n_red)[1][-3:]] += [MASS, MASS,
                                                                              INERTIA]
    return np.sqrt(eigh(k_red, m_red, eigvals_only=True, subset_by_index=(0, count - 1)))


def test_coupled_first_modes_of_two_guides_on_a_plate():
    """issue 15 item 3: the guides and the plate as one structure: the setup's first mode
    (behind t_end: auto) and the lowest three of the coupled frame equal an independent
    eigen-solve of two textbook beams clamped to a plate on springs."""
    scene = make_scene(PLATE, mass=0.0141)
    s = dem.setup(scene, "dem-fe")
    g = scene.guides
    first, last = s.frame.guide_elems.T
    guides = [s.frame.nodes[s.frame.elem_nodes[a, 0]:s.frame.elem_nodes[b - 1, 1] + 1]
              for a, b in zip(first, last, strict=True)]
    e, rho = g.material.youngs_modulus, g.material.density
    expected = _independent_modes(guides, e * g.area, e * g.second_moment, rho * g.area, 3)
    _, frame_plate = dem.plate_frame(scene, s.geometry)
    got = top_plate.coupled_modes(s.frame, frame_plate, 3)[0]
    assert got == pytest.approx(expected, rel=1e-9)
    assert 2 * math.pi * s.first_bending_frequency == pytest.approx(expected[0], rel=1e-9)
    # the plate changes the structure: not the lone guide's clamped-pinned mode
    alone = dem.setup(make_scene(mass=0.0141), "dem-fe").first_bending_frequency
    assert abs(s.first_bending_frequency / alone - 1) > 0.05


def _momentum_x(s, x) -> float:
    """Horizontal momentum of beads, guides and plate (nodal frames to global x)."""
    mdiag = s.frame.mass_diagonal()
    angle = s.frame.node_angle
    v = x.guide_vel.reshape(-1, 3)
    m = mdiag.reshape(-1, 3)[:, 0]
    guides = float(np.sum(m * (np.cos(angle) * v[:, 0] - np.sin(angle) * v[:, 1])))
    return float(s.model.bodies.beads[:, BEAD_MASS] @ x.vel[:, 0]) + guides, guides


def test_momentum_of_plate_and_guides_is_conserved():
    """issue 15 item 3: with the guides' bottom ends free, the plate held only vertically
    (top_fixed: [axial], the plate's global y) and by its rotational spring, and steel
    friction off (striker and sensor push vertically), nothing pushes the beads, guides and
    plate sideways from outside: their horizontal momentum stays zero (to rounding) through
    an impact that throws the guides sideways."""
    scene = make_scene({**PLATE, "guides.top_plate.lateral_stiffness": 0.0,
                        "guides.bottom_fixed": [], "guides.top_fixed": ["axial"],
                        "contact.friction.steel_steel": 0.0, "gravity": 0.0,
                        "striker.impact_velocity": 0.44, "solver.t_end": "3 ms"},
                       mass=0.113, offset=0.0405)
    s = dem.setup(scene, "dem-fe")
    x = dem.initial_state(s)
    x.striker[:] = (x.pos[0, 1] + scene.beads.radius, -scene.striker.impact_velocity)
    dt = dem.stable_dt(scene, s)
    n = int(3e-3 / dt)
    status, *_ = integrate_dem2d(s.model, x, Dem2dVerletRun(dt, n, n, n, 1.0, 1e300),
                                 dem2d_histories(1, 2, s.monitor), None, None, None,
                                 mechanisms_of(s.model))
    assert status == 0
    total, guides = _momentum_x(s, x)
    assert abs(guides) > 1e-3  # kg m/s: the guides and plate do move sideways
    assert abs(total) < 1e-12


def test_energy_balance_closes_with_the_plate():
    """issue 15 item 3: the plate's kinetic and spring energies are in the account: the
    balance closes to second order (paper scene, 113 g striker, settled, 5 ms)."""
    scene = make_scene({**PLATE, "solver.t_end": "5 ms"}, mass=0.113, offset=0.0405)
    r = simulate(scene, LEVELS["dem-fe"])
    error = np.abs(r.histories["energy_error"]).max() / r.meta["impact_energy_J"]
    assert error < 2e-5
    assert r.meta["settle_residual"] < 1e-4


def _reduced_solve_error(s, plate_table, rng) -> float:
    """The kernel's guide accelerations (the gather, the banded solve, plate_accelerate) for
    random loads on the moving DOF and the slaves, against T (T^T M T)^-1 T^T f by a dense
    solve (T: core.top_plate.plate_reduction); the largest difference over the largest."""
    frame, g = s.frame, s.model.guides
    slaves = top_plate.top_plate_slaves(plate_table)
    f = np.where(frame.free, rng.standard_normal(frame.n_dof), 0.0)
    for node in slaves:
        f[3 * node:3 * node + 3] = rng.standard_normal(3)
    fg = f.copy()
    top_plate.plate_forces(plate_table, np.zeros(frame.n_dof), fg)
    ga = np.zeros(frame.n_dof)
    guide_acceleration(fg, g.inverse_mass_diagonal, g.mass_cholesky, frame.lumped, ga)
    top_plate.plate_accelerate(plate_table, fg, ga)
    t = top_plate.plate_reduction(frame.n_dof, np.flatnonzero(frame.free), plate_table)
    ref = t @ np.linalg.solve((t.T @ frame.mass @ t).toarray(), t.T @ f)
    return float(np.abs(ga - ref).max() / np.abs(ref).max())


def test_with_consistent_mass_the_plate_step_solves_the_reduced_mass():
    """docs/model.md 16.1: with consistent guide mass the top nodes' mass couples to their
    neighbours', so the plate is solved with the reduced mass T^T M T (the plate's Schur
    complement, core.top_plate.coupling_tail: the banded solve and a rank-3 correction).
    The kernel's accelerations for random loads are the dense reduced solve's within 1e-12
    (measured 3.7e-15), and the lumped plate's too (its M_q, no tail). The reduced
    consistent scene's balance closes at second order (asserted > 3.5 per dt halving;
    measured 4.04, 4.02), within 1e-5 of the impact energy at 2e-7 s (5.5e-6)."""
    rng = np.random.default_rng(1)
    for mass in ("consistent", "lumped"):
        s = dem.setup(reduced_scene("dem-fe", guides__mass_matrix=mass, **REDUCED_PLATE),
                      "dem-fe")
        assert (s.model.guides.top_plate.size > top_plate._tp_end(3, 2)) == (mass != "lumped")
        assert _reduced_solve_error(s, s.model.guides.top_plate, rng) <= 1e-12
    errors = []
    for f in (2.0, 1.0, 0.5):
        scene = reduced_scene("dem-fe", guides__mass_matrix="consistent", solver__t_end="2 ms",
                              **REDUCED_PLATE)
        r = simulate(with_solver(scene, dt=2e-7 * f), LEVELS["dem-fe"])
        errors.append(np.abs(r.histories["energy_error"]).max() / r.meta["impact_energy_J"])
    assert errors[0] / errors[1] > 3.5 and errors[1] / errors[2] > 3.5 and errors[1] < 1e-5


@pytest.mark.parametrize("guides, key, expected", [
    ({"top_plate": {"mass": "1 g"}, "top_fixed": []}, "guides.top_plate.inertia",
     "expected a moment of inertia"),
    ({"top_plate": {"lateral_stiffness": 5}}, "guides.top_plate.lateral_stiffness",
     "no value without guides.top_plate.mass"),
    ({"top_plate": {"mass": "1 g", "inertia": 1e-6}}, "guides.top_fixed",
     "expected no lateral with guides.top_plate"),
    ({"top_plate": {"mass": "1 g", "inertia": 1e-6}, "top_fixed": ["rotation"]},
     "guides.top_fixed", "expected no rotation with guides.top_plate"),
    ({"top_plate": {"mass": "1 g", "inertia": 1e-6}, "top_fixed": [], "rigid": True},
     "guides.top_plate.mass", "exists only where the guides are elastic"),
])
def test_plate_config_is_checked_at_load(guides, key, expected):
    """issue 15 item 3: a plate and a fixity for the same DOF, a plate without its inertia,
    or one on rigid guides, is refused in one line."""
    with pytest.raises(ConfigError) as err:
        build_config({"offsets": [0.0, "40.5 mm"], "guides": guides}, "c.yaml")
    text = str(err.value)
    assert text.startswith(f"c.yaml: {key}: ") and expected in text and "\n" not in text


def test_slider_holds_below_its_threshold_slides_above_and_dissipates_threshold_x_slip():
    """issue 15 item 3: the top slider's law under a ramped end displacement (up past the
    threshold, back down through it and past it the other way): the stick spring holds
    (force k u, no slip) below F_c, the end slides at F_c above it, and the work dissipated
    is exactly F_c times the distance slid."""
    force, k = 2.0, 1e4
    table = np.zeros(TS_SLIDER0 + 2)
    table[[TS_COUNT, TS_FORCE, TS_STIFFNESS, TS_SLIDER0, TS_SLIDER0 + 1]] = (1, force, k, 0, 1)
    u = np.zeros(2)  # the held DOF, the slip
    ramp = np.concatenate([np.linspace(0, 1e-3, 1001), np.linspace(1e-3, -1e-3, 2001)[1:]])
    path, dissipated, slid = [], 0.0, 0.0
    for d in ramp:
        u[0] = d
        before = u[1]
        fg = np.zeros(2)
        dissipated += slider_forces(table, u, fg, True)
        slid += abs(u[1] - before)
        path.append(-fg[0])
    path = np.array(path)
    stuck = ramp[:1001] < force / k
    assert np.array_equal(path[:1001][stuck], k * ramp[:1001][stuck])  # holds: F = k u
    assert np.all(u[1] == pytest.approx(-1e-3 + force / k))  # slid back the other way
    assert np.allclose(path[:1001][~stuck], force, rtol=1e-12)  # slides at F_c
    assert path.min() == pytest.approx(-force, rel=1e-12)
    assert slid == pytest.approx((1e-3 - force / k) + (2e-3 - 2 * force / k), rel=1e-9)
    assert dissipated == pytest.approx(force * slid, rel=1e-12)
    # no slip at a static evaluation (dt = 0: the settle, a DOPRI5 stage)
    u[:] = (1.0, 0.0)
    assert slider_forces(table, u, np.zeros(2), False) == 0.0 and u[1] == 0.0


@pytest.mark.parametrize("plate", [False, True])
def test_top_slider_in_a_run_dissipates_and_the_balance_closes(plate):
    """issue 15 item 3: the 678 g striker on the curved chain: a slider with a threshold far
    above its loads holds (no slip, nothing dissipated); at 0.05 N it slips, dissipates
    (booked as energy_dissipated_top_slider) and the guide deflects further; the energy
    balance closes to second order either way, at each guide's top or at the plate."""
    extra = {**PLATE, "guides.top_fixed": []} if plate else {}
    runs = {}
    for force in (1e4, 0.05):
        scene = make_scene({**extra, "guides.top_slide_force": force, "solver.t_end": "10 ms"},
                           mass=0.678, offset=0.0405)
        r = simulate(scene, LEVELS["dem-fe"])
        h = r.histories
        e_in = r.meta["impact_energy_J"]
        # 3-4.3e-5: the slow phase's 5 x dt (numerics version 5), second order in it
        assert np.abs(h["energy_error"]).max() < 6e-5 * e_in
        runs[force] = (h["energy_dissipated_top_slider"][-1], h["step_max_deflection"][0])
    assert runs[1e4][0] == 0.0
    assert runs[0.05][0] > 1e-6 * 0.5 * 0.678 * 0.443**2
    assert runs[0.05][1] > 1.2 * runs[1e4][1]


@pytest.mark.parametrize("extra, key, expected", [
    ({"guides.top_fixed": ["lateral", "axial"]}, "guides.top_slide_force",
     "a top end free axially"),
    ({"solver.integrator": "dopri5"}, "guides.top_slide_force", "per Verlet step"),
    ({"guides.rigid": True}, "guides.top_slide_force", "exists only where"),
])
def test_slider_config_is_checked_at_load(extra, key, expected):
    """issue 15 item 3: a slider with an axially fixed top, under DOPRI5 or on rigid guides
    is refused in one line."""
    raw = {"offsets": [0.0, "40.5 mm"], "guides": {"top_slide_force": "2 N"}}
    for dotted, value in extra.items():
        section, name = dotted.split(".")
        raw.setdefault(section, {})[name] = value
    with pytest.raises(ConfigError) as err:
        build_config(raw, "c.yaml")
    text = str(err.value)
    assert text.startswith(f"c.yaml: {key}: ") and expected in text and "\n" not in text


def test_the_stick_spring_is_bounded_on_the_mass_its_dof_alone_carries_with_consistent_mass():
    """dem-fe's explicit bound (models.dem._guides) with a top slider on consistent guide
    mass: the stick spring's frequency on the mass its DOF alone carries, 1 / (M_ff^-1)_aa
    (core.beam.held_mass from the banded factor), exactly the dense sqrt(k_s (M_ff^-1)_aa)
    (the larger of the two guides' sliders);
    M_aa, the diagonal, would give a lower frequency (and a step too long for it). A stick
    spring 300 x auto's makes it the bound; lumped, the two masses are the diagonal's."""
    from scipy import sparse

    from granchain.scene import auto_slide_stiffness
    from tests.scenes import reduced_scene

    for mass in ("consistent", "lumped"):
        keys = {"guides__mass_matrix": mass, "guides__top_fixed": ["lateral"],
                "guides__top_slide_force": "5 N"}
        stiff = 300 * auto_slide_stiffness(reduced_scene("dem-fe", **keys))
        scene = reduced_scene("dem-fe", guides__top_slide_stiffness=stiff, **keys)
        _geometry, frame, _w, bound, _mchol, _table, slider = dem._guides(
            scene.offset, scene.beads, scene.guides)
        free = np.flatnonzero(frame.free)
        m = sparse.csr_matrix(frame.mass)[free][:, free].toarray()
        held = np.searchsorted(free, slider[TS_SLIDER0::2].astype(int))  # one per guide
        assert held.size == slider[TS_COUNT] == 2
        exact = math.sqrt(slider[TS_STIFFNESS] * np.linalg.inv(m)[held, held].max())
        diagonal = math.sqrt(slider[TS_STIFFNESS] / m[held, held].min())
        assert exact > frame.max_frequency_bound()
        assert bound == pytest.approx(exact, rel=1e-10)
        if mass == "consistent":
            assert diagonal < 0.99 * exact
        else:
            assert diagonal == pytest.approx(exact, rel=1e-12)


def test_a_slider_on_the_plate_is_bounded_on_what_the_plates_y_alone_holds():
    """The stick spring on the plate's Y (a slider with a plate), consistent guide mass:
    bounded on 1 / (M_r^-1)_YY of the reduced mass T^T M T (the table's S^-1), exactly the
    dense sqrt(k_s (M_r^-1)_YY); the lumped plate's bound keeps its M + the slaves' axial
    masses. A stick spring 3000 x auto's makes it the bound (the plate is heavy)."""
    from scipy import sparse

    from granchain.scene import auto_slide_stiffness

    keys = {"guides__mass_matrix": "consistent", "guides__top_slide_force": "5 N",
            **REDUCED_PLATE}
    stiff = 3000 * auto_slide_stiffness(reduced_scene("dem-fe", **keys))
    scene = reduced_scene("dem-fe", guides__top_slide_stiffness=stiff, **keys)
    _geometry, frame, _w, bound, _mchol, table, slider = dem._guides(
        scene.offset, scene.beads, scene.guides)
    t = top_plate.plate_reduction(frame.n_dof, np.flatnonzero(frame.free), table)
    reduced = (t.T @ sparse.csr_matrix(frame.mass) @ t).toarray()
    y = np.flatnonzero(np.flatnonzero(frame.free) == int(table[top_plate.TP_BASE])
                       + top_plate.PLATE_Y)[0]
    exact = math.sqrt(slider[TS_STIFFNESS] * np.linalg.inv(reduced)[y, y])
    assert exact > frame.max_frequency_bound()
    assert bound == pytest.approx(exact, rel=1e-10)
