"""Ties between a side's two tubes on dem3d-fe (guides.ties; core/tie3d.py; docs/model.md
section 15.15; issue 26 item 1): a linear 3-D spring between one node of each tube, on the
two nodes' relative translation in global axes."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from granchain.core.beam3d import build_tube, circular_section, internal_force
from granchain.core.dem3d import dem3d_energy, dem3d_work, integrate_dem3d
from granchain.core.status import STATUS_OK
from granchain.core.structs3d import (
    ENERGY3_ENTRIES,
    ENERGY3_ERROR,
    ENERGY3_TUBE_STRAIN,
    Dem3dRun,
    assemble_tubes,
    dem3d_histories,
)
from granchain.core.tie3d import (
    NO_TIES3,
    TIE3_DOF_A,
    TIE3_DOF_B,
    tie_energy,
    tie_forces,
    tie_nodes,
    tie_nodes_at,
    tie_relative,
    tie_stiffness,
    tie_table,
    tube_length,
)
from granchain.models import dem3d
from granchain.models.base import SimulationError, simulate
from granchain.models.dem3d_setup import holder_setup, placed_state
from granchain.schema import ConfigError
from tests.models.test_dem3d import HOLDER
from tests.scenes import CONSERVATIVE, FRICTIONLESS, LIGHT, make_scene, reduced_scene, refusal

E, NU, RADIUS, LENGTH, ELEMENTS = 1e9, 0.3, 5e-3, 0.3, 6


def _cantilevers(k: float, node: int) -> tuple:
    """Two straight cantilevers along y (clamped at y = 0, free at the top), 10 mm apart in
    x, their nodal frames rolled 45 deg from each other about the axis (so the tie's turn
    into global axes is exercised), tied at ``node``: (assembled tubes, tie table, EI)."""
    area, inertia = np.pi * RADIUS**2, np.pi * RADIUS**4 / 4.0
    section = circular_section(area, inertia)
    clamp = ("axial", "lateral", "torsion", "rotation")
    tubes = [build_tube(np.array([x, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), LENGTH, ELEMENTS,
                        E, NU, section, 1000.0, reference=ref, bottom_fixed=clamp)
             for x, ref in ((0.0, np.array([0.0, 0.0, 1.0])),
                            (1e-2, np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)))]
    assembled = assemble_tubes(tubes, [False, False])
    n_a = tubes[0].n_dof
    table = tie_table([(6 * node, n_a + 6 * node)],
                      [(tubes[0].node_frames[node], tubes[1].node_frames[node])], k)
    return tubes, assembled, table, E * inertia


def _static_tied(tubes, assembled, table, node: int, p: float, load_node: int | None = None):
    """The two tied cantilevers' static displacement u under a load p across tube 0 at
    ``load_node`` (default: the tie's ``node``; out of its plane: its frame's z), by a dense
    solve of K + K_tie on the free DOF; with the load and the free mask."""
    node = node if load_node is None else load_node
    n = assembled.inverse_mass.size
    k_full = (np.block([[tubes[0].stiffness.toarray(), np.zeros((n // 2, n // 2))],
                        [np.zeros((n // 2, n // 2)), tubes[1].stiffness.toarray()]])
              + tie_stiffness(table, n).toarray())
    force = np.zeros(n)
    force[6 * node:6 * node + 3] = tubes[0].node_frames[node] @ np.array([0.0, 0.0, p])
    free = assembled.inverse_mass > 0.0
    u = np.zeros(n)
    u[free] = np.linalg.solve(k_full[np.ix_(free, free)], force[free])
    return u, force, free


@pytest.mark.parametrize("k", [1e2, 1e4, 1e6])
def test_two_tied_cantilevers_deflect_as_beam_theory_with_the_tie_in_series(k):
    """issue 26 item 1: two straight cantilevers tied at the node at height a, a load P out
    of their plane (global z) on tube A there: beam theory's flexibility f = a^3 / 3 EI of
    each with the tie in series gives delta_A = f P (1 + k f) / (1 + 2 k f) and delta_B =
    k f^2 P / (1 + 2 k f) (exact for the cubic elements' nodal loads; asserted 1e-9) with
    K = the tubes' + core.tie3d.tie_stiffness; at that solution the kernel's forces
    (beam3d.internal_force + tie3d.tie_forces) balance the load (1e-9 of P), and the
    tie's energy (1/2) k |d|^2 is (1/2) u^T K_tie u (1e-12)."""
    node = 4
    tubes, assembled, table, ei = _cantilevers(k, node)
    n = assembled.inverse_mass.size
    a = LENGTH * node / ELEMENTS
    p = 2.0
    u, force, free = _static_tied(tubes, assembled, table, node, p)
    f = a**3 / (3.0 * ei)
    z = [tubes[t].node_frames[node].T @ u[t * n // 2 + 6 * node:t * n // 2 + 6 * node + 3]
         for t in (0, 1)]
    assert z[0][2] == pytest.approx(f * p * (1 + k * f) / (1 + 2 * k * f), rel=1e-9)
    assert z[1][2] == pytest.approx(k * f * f * p / (1 + 2 * k * f), rel=1e-9)
    assert np.abs(z[0][:2]).max() <= 1e-9 * z[0][2]
    g = force.copy()
    internal_force(u, assembled.elem_nodes, assembled.elem, g)
    tie_forces(table, u, g)
    assert np.abs(g[free]).max() <= 1e-9 * p
    k_tie = tie_stiffness(table, n)
    assert tie_energy(table, u) == pytest.approx(0.5 * u @ (k_tie @ u), rel=1e-12)


@pytest.mark.parametrize("k", [1e2, 1e4, 1e6])
def test_a_tie_below_the_load_deflects_as_beam_theory_with_the_tie_in_series(k):
    """guides.ties.positions: two straight cantilevers (length L) tied at the node its snap
    puts 100 mm up (core.tie3d.tie_nodes_at: node 2 of 6, a = L / 3, neither the tip nor
    the middle), a load P out of their plane at tube A's tip. With the flexibilities of a
    cantilever, f_aa = a^3 / 3EI, f_aL = a^2 (3L - a) / 6EI (Maxwell: at a for a load at L,
    and at L for a load at a), f_LL = L^3 / 3EI, the tie's force T on B (its stretch
    d = delta_A(a) - delta_B(a) = P f_aL - 2 T f_aa, T = k d) is

        T = k f_aL P / (1 + 2 k f_aa),

    and delta_A(L) = f_LL P - f_aL T, delta_B(L) = f_aL T, delta_A(a) = f_aL P - f_aa T,
    delta_B(a) = f_aa T (exact for the cubic elements' nodal loads; asserted 1e-9,
    measured 2.2e-13 at most over k = 1e2, 1e4, 1e6 N/m: T 0.48, 3.73, 4.00 N), the
    tie's k |d| is T (1e-9), and the kernel's forces balance the load (1e-9 of P)."""
    node, = tie_nodes_at([0.1], LENGTH, ELEMENTS)
    assert node == 2
    tip = ELEMENTS
    tubes, assembled, table, ei = _cantilevers(k, node)
    n = assembled.inverse_mass.size
    a, length, p = LENGTH * node / ELEMENTS, LENGTH, 2.0
    u, force, free = _static_tied(tubes, assembled, table, node, p, load_node=tip)
    f_aa, f_al, f_ll = a**3 / (3 * ei), a * a * (3 * length - a) / (6 * ei), length**3 / (3 * ei)
    t = k * f_al * p / (1 + 2 * k * f_aa)

    def z(tube, j):
        first = tube * n // 2 + 6 * j
        return (tubes[tube].node_frames[j].T @ u[first:first + 3])[2]

    assert z(0, tip) == pytest.approx(f_ll * p - f_al * t, rel=1e-9)
    assert z(1, tip) == pytest.approx(f_al * t, rel=1e-9)
    assert z(0, node) == pytest.approx(f_al * p - f_aa * t, rel=1e-9)
    assert z(1, node) == pytest.approx(f_aa * t, rel=1e-9)
    assert k * np.linalg.norm(tie_relative(table, u)[0]) == pytest.approx(t, rel=1e-9)
    g = force.copy()
    internal_force(u, assembled.elem_nodes, assembled.elem, g)
    tie_forces(table, u, g)
    assert np.abs(g[free]).max() <= 1e-9 * p


def test_a_stiff_tie_moves_the_two_nodes_together_as_one_over_k():
    """issue 26 item 1: in the series model the tied nodes' relative displacement is
    f P / (1 + 2 k f), so past the tubes' own stiffness 1 / f it falls as P / 2k: k |d|
    tends to P / 2 (asserted within 1e-3 at k = 1e4 / f; measured 5e-5), the two nodes
    moving as one (a rigid spacer), and ten times k takes a tenth of |d| (asserted 0.1 within
    1e-3)."""
    node, p = 3, 1.0
    rel = []
    for factor in (1e4, 1e5):
        tubes, assembled, _table, ei = _cantilevers(1.0, node)
        f = (LENGTH * node / ELEMENTS) ** 3 / (3.0 * ei)
        k = factor / f
        tubes, assembled, table, _ = _cantilevers(k, node)
        u, _force, _free = _static_tied(tubes, assembled, table, node, p)
        d = np.linalg.norm(tie_relative(table, u)[0])
        assert k * d == pytest.approx(0.5 * p, rel=1e-3)
        rel.append(d)
    assert rel[1] / rel[0] == pytest.approx(0.1, rel=1e-3)


def test_the_ties_are_placed_at_the_nodes_nearest_equal_spacing():
    """issue 26 item 1: count ties per side at the nodes nearest j / (count + 1) of the
    tube; on the reduced holder (8 elements) two ties per side at nodes 3 and 5 of each
    side's two tubes, the same node of both, 2 sides x 2 rows."""
    assert tie_nodes(1, 60) == [30]
    assert tie_nodes(3, 8) == [2, 4, 6]
    scene = reduced_scene("dem3d-fe", guides__ties__count=2, guides__ties__stiffness="1e5 N/m")
    s = holder_setup(scene)
    table = s.model.ties
    assert table.shape[0] == 4
    starts = s.assembled.dof_start
    for row in table:
        a, b = int(row[TIE3_DOF_A]), int(row[TIE3_DOF_B])
        ta, tb = (int(np.searchsorted(starts, d, side="right")) - 1 for d in (a, b))
        assert s.holder.tubes[ta].side == s.holder.tubes[tb].side and ta != tb
        assert (a - starts[ta]) // 6 == (b - starts[tb]) // 6 in (3, 5)


def test_positions_at_equal_spacing_are_counts_ties_bit_for_bit():
    """guides.ties.positions: ties at j / (count + 1) of the (left) tube's length are
    count's: on the reduced curved holder (8 elements; the left tubes 95.59 mm, the right
    95.54 mm) positions L / 3 and 2 L / 3 give count 2's table and histories bit for bit
    (both snap to nodes 3 and 5 on each side), and positions 25 mm and 60 mm the nodes 2 and
    5 (round(p / L * 8), core.tie3d.tie_nodes_at) on each side's two tubes, whose run is
    not count's."""
    tie = {"guides__ties__stiffness": "1e5 N/m"}
    counted = reduced_scene("dem3d-fe", guides__ties__count=2, **tie)
    s = holder_setup(counted)
    length = tube_length(s.holder.tubes[0].nodes)
    placed = reduced_scene("dem3d-fe", guides__ties__positions=[length / 3, 2 * length / 3],
                           **tie)
    assert placed.run_id != counted.run_id
    assert np.array_equal(holder_setup(placed).model.ties, s.model.ties)
    a, b = simulate(counted), simulate(placed)
    assert a.histories.keys() == b.histories.keys()
    for name in a.histories:
        assert np.array_equal(a.histories[name], b.histories[name], equal_nan=True), name
    other = reduced_scene("dem3d-fe", guides__ties__positions=["25 mm", 0.06], **tie)
    t = holder_setup(other)
    starts = t.assembled.dof_start
    nodes = [[(int(row[c]) - starts[int(np.searchsorted(starts, row[c], side="right")) - 1])
              // 6 for c in (TIE3_DOF_A, TIE3_DOF_B)] for row in t.model.ties]
    assert nodes == [[2, 2], [5, 5], [2, 2], [5, 5]]
    assert not np.array_equal(simulate(other).histories["guide_deflection_out_of_plane"],
                              a.histories["guide_deflection_out_of_plane"])


_FREE = {**HOLDER, "guides.out_of_plane": "free", "guides.elements": 8}


@pytest.mark.parametrize(("overrides", "message"), [
    ({**_FREE, "guides.ties.positions": ["500 mm"], "guides.ties.stiffness": "1e5 N/m"},
     "guides.ties.positions[0]: expected a length between 0 and the left tubes' 400.3 mm "
     "(measured along the tube from its bottom end), got '500 mm'"),
    ({**_FREE, "guides.ties.positions": [0.05, "-1 mm"], "guides.ties.stiffness": 1e5},
     "guides.ties.positions[1]: expected a length between 0 and the left tubes' 400.3 mm "
     "(measured along the tube from its bottom end), got '-1 mm'"),
    ({**_FREE, "guides.ties.positions": ["100 mm", "110 mm"], "guides.ties.stiffness": 1e5},
     "guides.ties.positions[1]: expected a length nearest another node than "
     "guides.ties.positions[0]'s (both snap to node 2 of the left tubes' 400.3 mm in 8 "
     "elements; each tie on its own node), got '110 mm'"),
    ({**_FREE, "guides.ties.positions": ["390 mm"], "guides.ties.stiffness": 1e5},
     "guides.ties.positions[0]: expected a length nearest an interior node of the left "
     "tubes' 400.3 mm in 8 elements (this one is nearest the top end's; each tie on its own "
     "interior node), got '390 mm'"),
    ({**_FREE, "guides.ties.positions": ["100 mm"], "guides.ties.count": 2,
      "guides.ties.stiffness": 1e5},
     "guides.ties.count: expected 1 (len(guides.ties.positions)) or no value with "
     "guides.ties.positions, got 2"),
    ({**_FREE, "guides.ties.positions": ["100 mm"]},
     "guides.ties.stiffness: expected a stiffness (N/m) with guides.ties.positions, got null"),
    ({**_FREE, "guides.ties.positions": [], "guides.ties.stiffness": 1e5},
     "guides.ties.positions: expected a non-empty list of lengths (e.g. [120 mm, 240 mm]), "
     "got []"),
    ({"guides.ties.positions": ["100 mm"], "guides.ties.stiffness": 1e5},
     "guides.ties.positions: expected null unless the level is dem3d-fe with "
     "guides.out_of_plane: free and guides.rigid: false (the ties hold a side's tubes out of "
     "the plane), got [100 mm]"),
])
def test_tie_positions_that_cannot_be_placed_are_refused_in_one_line(overrides, message):
    """guides.ties.positions: outside (0, the tube's length), two on one node, one nearest
    an end node, a count that disagrees, no stiffness, an empty list, a level without
    free tubes: one line naming the key, what was expected and what was given."""
    assert refusal(overrides, mass=LIGHT) == "<config>: " + message


def test_tie_positions_are_checked_at_every_offset_on_each_sides_tubes():
    """guides.ties.positions: the two sides of a curved chain differ in length, and each
    offset's tubes are checked: at 40.5 mm the paper chain's left tubes are 401.5 mm, its
    right ones 400.9 mm (both 400.3 mm straight), so 401.2 mm is refused naming the right
    tubes at that offset; positions with count given as len(positions) load, as the same
    run (one run id with count and without)."""
    tie = {**_FREE, "guides.ties.stiffness": 1e5}
    with pytest.raises(ConfigError) as caught:
        make_scene({**tie, "guides.ties.positions": ["401.2 mm"]}, mass=LIGHT, offset=40.5e-3)
    assert str(caught.value) == (
        "<config>: guides.ties.positions[0]: expected a length between 0 and the right tubes' "
        "400.9 mm at offset 40.5 mm (measured along the tube from its bottom end), got "
        "'401.2 mm'")
    scene = make_scene({**tie, "guides.ties.positions": ["100 mm", "300 mm"],
                        "guides.ties.count": 2}, mass=LIGHT, offset=40.5e-3)
    assert scene.guides.ties.positions == (0.1, 0.3) and scene.guides.ties.per_side == 2
    alone = make_scene({**tie, "guides.ties.positions": ["100 mm", "300 mm"]}, mass=LIGHT,
                       offset=40.5e-3)
    assert alone.run_id == scene.run_id


# the combinations with the ties (docs/model.md 15.13, 15.14): a top plate on springs in
# its six DOF (tests/models/test_dem3d_plate.py's PLATE_3D), consistent tube mass
COMBINED = {"": {},
            "plate": {"guides__top_fixed": (), "guides__top_plate__mass": "200 g",
                      "guides__top_plate__inertia": "1e-4 kg*m^2",
                      "guides__top_plate__lateral_stiffness": "1e4 N/m",
                      "guides__top_plate__rotational_stiffness": "10 N*m",
                      "guides__top_plate__out_of_plane_stiffness": "2e4 N/m",
                      "guides__top_plate__tilt_stiffness": "20 N*m",
                      "guides__top_plate__twist_stiffness": "5 N*m"},
            "consistent": {"guides__mass_matrix": "consistent"}}


def _conservative(combo: str = "", k: float = 1e5):
    """The reduced holder's four free tubes, no gravity, damping or friction, one tie per
    side of ``k`` at mid-height, with COMBINED[combo]; its setup with the beads 1 mm clear
    of the tubes, and its placed state with the striker 1 mm clear of the chain."""
    cons = {key.replace(".", "__"): v for key, v in CONSERVATIVE.items()}
    scene = reduced_scene("dem3d-fe", guides__ties__count=1,
                          guides__ties__stiffness=f"{k} N/m", **FRICTIONLESS, **cons,
                          **COMBINED[combo])
    s = holder_setup(scene, clearance=1e-3)
    x = placed_state(scene, s)
    x.striker[:] = (x.pos[0, 1] + s.model.beads[0, 2] + 1e-3, 0.0)
    return scene, s, x


@functools.cache
def _released(dt_fraction: float, k: float = 1e5, combo: str = "") -> tuple:
    """The reduced holder's four free tubes (no gravity, damping or friction, the beads
    clear of them and of the striker) tied at mid-height (one tie per side of ``k``), with
    COMBINED[combo], one right tube bent out of its plane by a sine of 0.2 mm in global z
    and released from rest, the other three straight: 2 ms of the kernel at
    ``dt_fraction`` of the plan's dt. (histories, setup, start state's tube DOF, end tube
    DOF)."""
    scene, s, x = _conservative(combo, k)
    t = next(k for k, line in enumerate(s.holder.tubes) if line.side > 0)
    tube = s.tubes[t]
    first = int(s.assembled.dof_start[t])
    h = tube.nodes[:, 1] / tube.nodes[-1, 1]
    for j, frame in enumerate(tube.node_frames):
        x.tube_dof[first + 6 * j:first + 6 * j + 3] = frame @ np.array(
            [0.0, 0.0, 2e-4 * np.sin(np.pi * h[j])])
    x.tube_dof[s.model.inverse_mass == 0.0] = 0.0
    start = x.tube_dof.copy()
    dt = dem3d.run_plan(scene, s).dt * dt_fraction
    n, every = int(round(2e-3 / dt)), 100
    out = dem3d_histories(n // every + 1, n // every + 1, scene.beads.count)
    status = integrate_dem3d(s.model, x, Dem3dRun(dt, n, every, every, 1.0, 1e9, 0, 1), out)
    assert status[0] == STATUS_OK
    return out, s, start, x.tube_dof.copy()


@pytest.mark.parametrize("combo", ["", "plate", "consistent"])
def test_the_energy_account_with_ties_closes_to_second_order(combo):
    """issue 26 item 1: damping, friction and gravity off, the released tubes' energy
    (kinetic + strain with the ties' springs) closes to Verlet's order: the error falls by
    4 when dt halves (asserted 3.5-4.5; measured 3.97), within 5e-4 of the initial strain
    energy at the plan's dt (measured 3.0e-4; the same scene untied 3.1e-4: the sine's
    high modes, not the tie); the initial strain energy is the tubes' (1/2) u^T K u plus the ties'
    (1/2) k |d|^2 exactly as dem3d_energy books it (1e-12), and the tie carries energy into
    the tied partner: the right side's other tube moves (its largest DOF at the end over 1 %
    of the bent tube's start). The same with the ties on a top plate in its six DOF
    (section 15.13; measured ratio 3.93, error 2.6e-4; the plate's z moves, 2.6 % of the
    bent tube's start) and with consistent tube mass (15.14; ratio 3.97, error 1.28e-3,
    asserted 2e-3: the same scene with a 1e-9 N/m tie 1.33e-3, the consistent mass's
    higher modes at the plan's dt, not the tie)."""
    (coarse, s, start, end), (fine, *_) = _released(1.0, combo=combo), _released(0.5,
                                                                                 combo=combo)
    e0 = coarse.energy[0, ENERGY3_TUBE_STRAIN]
    errors = [np.abs(o.energy[:, ENERGY3_ERROR]).max() / e0 for o in (coarse, fine)]
    assert errors[0] <= (2e-3 if combo == "consistent" else 5e-4)
    assert 3.5 <= errors[0] / errors[1] <= 4.5
    x = placed_state(reduced_scene("dem3d-fe"), s)
    x.tube_dof[:] = start
    nb = x.pos.shape[0]
    work = dem3d_work(nb, s.model.tube_elems.shape[0], start.size)
    untied = np.zeros(ENERGY3_ENTRIES)
    dem3d_energy(s.model._replace(ties=NO_TIES3), x, work, np.zeros(6), untied)
    assert e0 == pytest.approx(untied[ENERGY3_TUBE_STRAIN]
                               + tie_energy(s.model.ties, start), rel=1e-12)
    right = [k for k, line in enumerate(s.holder.tubes) if line.side > 0]
    other = right[1]
    lo, hi = s.assembled.dof_start[other], s.assembled.dof_start[other + 1]
    assert np.abs(end[lo:hi]).max() > 1e-2 * np.abs(start).max()
    if combo == "plate":  # the tied tubes swing the plate out of the plane (its z)
        assert abs(end[s.plate.base + 2]) > 1e-2 * np.abs(start).max()


def _quarter_period(combo: str, ties: bool = True) -> dict:
    """The conservative reduced holder with COMBINED[combo] and one 1e4 N/m tie per side
    started at rest in the lowest coupled mode (models.dem3d.coupled_modes: the tubes' K
    with the ties' k A^T A, and the plate's, on their M) whose ties carry over 5 % of its
    strain energy (and which moves the plate, with one: its translation over 1 % of the
    tubes' largest), 10 um at its largest translation, run by the kernel (with the ties'
    forces, or without them: ``ties`` false) for a quarter of its period at about the
    plan's dt: the mode's frequency, the ties' share, the plate's translation, the steps,
    the expected error |cos(n theta)| of Verlet's exact discrete solution cos(n theta) u_0
    (2 sin(theta / 2) = w dt) and the error |u(n dt)| / |u_0|."""
    scene, s, x = _conservative(combo, 1e4)
    w, vec = dem3d.coupled_modes(s, 12)
    tubes = s.assembled.dof_start[-1]  # the tubes' DOF (then the plate's)
    g = np.zeros(vec.shape[0])
    for j in range(w.size):
        v = vec[:, j] / np.abs(vec[:tubes, j].reshape(-1, 6)[:, :3]).max()
        g[:] = 0.0
        internal_force(v, s.assembled.elem_nodes, s.assembled.elem, g)
        tie = tie_energy(s.model.ties, v)
        share = tie / (tie - 0.5 * v @ g)
        plate = np.abs(v[tubes:tubes + 3]).max() if s.plate is not None else 1.0
        if share > 0.05 and plate > 1e-2:
            break
    u0 = 1e-5 * v
    x.tube_dof[:] = u0
    x.tube_vel[:] = 0.0
    quarter = 0.5 * np.pi / w[j]
    n = int(np.ceil(quarter / dem3d.run_plan(scene, s).dt))
    model = s.model if ties else s.model._replace(ties=NO_TIES3)
    out = dem3d_histories(2, 2, scene.beads.count)
    status = integrate_dem3d(model, x, Dem3dRun(quarter / n, n, n, n, 1.0, 1e9, 0, 1), out)
    assert status[0] == STATUS_OK
    theta = 2.0 * np.arcsin(0.5 * w[j] * quarter / n)
    return {"w": w[j], "share": share, "plate": plate, "mode": j, "steps": n,
            "expected": abs(np.cos(n * theta)),
            "error": np.linalg.norm(x.tube_dof) / np.linalg.norm(u0)}


@pytest.mark.parametrize("combo", ["plate", "consistent"])
def test_the_kernel_swings_in_the_coupled_mode_of_the_tied_tubes(combo):
    """issue 26 item 1: the ties with a top plate in its six DOF (docs/model.md 15.13) and
    with consistent tube mass (15.14): started at rest in the lowest coupled mode of the
    tubes, the ties' springs and the plate (the modal problem t_end's period comes from)
    whose ties carry over 5 % of its strain energy (measured 7.5 %, the plate's z 9.8 % of
    the largest translation: mode 3 at 83.7 Hz; consistent: 22 %, mode 5 at 300 Hz), the
    kernel's own forces (beam3d's internal force, tie3d's, the plate's slaves; lumped or
    consistent mass) take the tubes through zero a quarter period later as Verlet's exact
    discrete solution cos(n theta) u_0 of that mode does (2 sin(theta / 2) = w dt): |u| /
    |u_0| is |cos(n theta)| within 1 % (measured 1.126e-9 against 1.131e-9, and 1.4538e-8
    against 1.4537e-8), so the mode and its frequency are the kernel's; without the ties'
    forces in the kernel the same start is off by over 0.03 (measured 0.060 and 0.136)."""
    tied, untied = _quarter_period(combo), _quarter_period(combo, ties=False)
    assert tied["error"] == pytest.approx(tied["expected"], rel=1e-2)
    assert tied["error"] <= 1e-6
    assert untied["error"] >= 0.03


def test_ties_raise_the_step_bound_by_their_spring_mass_frequency():
    """issue 26 item 1: the plan's frequency bound is the tubes' Irons bound or the ties'
    sqrt(k (1/m_a + 1/m_b)) on the tied nodes' translational masses (each node's smallest
    of three, lumped: 1 / (M^-1)_aa with consistent mass), whichever is larger: a soft tie
    leaves the bound as it was, a stiff one sets it (its largest over the ties, 1e-12)."""
    base = reduced_scene("dem3d-fe")
    bound0, _ = dem3d.frequencies(base, dem3d.setup(base))
    soft = reduced_scene("dem3d-fe", guides__ties__count=1, guides__ties__stiffness="1 N/m")
    assert dem3d.frequencies(soft, dem3d.setup(soft))[0] == bound0
    stiff = reduced_scene("dem3d-fe", guides__ties__count=1, guides__ties__stiffness="1e10 N/m")
    s = dem3d.setup(stiff)
    masses = [[s.model.mass_diagonal[int(row[c]):int(row[c]) + 3].min()
               for c in (TIE3_DOF_A, TIE3_DOF_B)] for row in s.model.ties]
    assert dem3d.frequencies(stiff, s)[0] == pytest.approx(
        max(np.sqrt(1e10 * (1 / m_a + 1 / m_b)) for m_a, m_b in masses), rel=1e-12)


@pytest.mark.parametrize(("overrides", "message"), [
    ({"guides.ties.count": 1, "guides.ties.stiffness": "1e5 N/m"},
     "guides.ties.count: expected 0 unless the level is dem3d-fe with guides.out_of_plane: "
     "free and guides.rigid: false (the ties hold a side's tubes out of the plane), got 1"),
    ({**HOLDER, "guides.out_of_plane": "free", "guides.ties.stiffness": "1e5 N/m"},
     "guides.ties.stiffness: expected null without guides.ties.count or guides.ties.positions "
     "(the ties are off at count 0), got '1e5 N/m'"),
    ({**HOLDER, "guides.out_of_plane": "free", "guides.ties.count": 2},
     "guides.ties.stiffness: expected a stiffness (N/m) with guides.ties.count > 0, got null"),
    ({**HOLDER, "guides.out_of_plane": "free", "guides.elements": 4, "guides.ties.count": 4,
      "guides.ties.stiffness": 1e5},
     "guides.ties.count: expected at most guides.elements - 1 = 3 (each tie on its own "
     "interior node), got 4"),
])
def test_ties_where_they_do_not_apply_are_refused_in_one_line(overrides, message):
    """issue 26 item 1: one line naming the key, what was expected and what was given."""
    assert refusal(overrides, mass=LIGHT, offset=40.5e-3) == "<config>: " + message




def _holder(*overrides: str):
    """configs/holder3d.yaml's paper model in four free tubes, 678 g at 40.5 mm."""
    from granchain.config import load_config

    scene, = load_config("configs/holder3d.yaml", ["offsets=[40.5 mm]", "striker.masses=[678 g]",
                                                   *overrides]).scenes
    return scene


def test_a_mid_height_tie_holds_the_heavy_strikers_chain_in_the_holder():
    """issue 26 item 1: the scene whose untied tubes let bead 10 out at 31.55 ms (tests/
    models/test_dem3d.py::test_a_chain_that_passes_between_spreading_tubes_fails_in_one_
    line): one tie per side at mid-height of 1e4 N/m (13 x the tube's own out-of-plane
    stiffness there, 780 N/m) holds the chain over the whole record: every bead stays more
    than 3/4 of the holder's depth inside the line between each side's tubes (measured
    9.3 of 11.2 mm), and the maximum deflection is the tubes-held-in-plane run's within 10 %
    (measured 4.92 against 5.11 mm). A tie of 1e2 N/m (0.13 x) only delays the escape (past
    33 ms; measured 35.1 ms), and the message names the ties that did not hold."""
    tied = _holder("guides.ties.count=1", "guides.ties.stiffness=1e4 N/m")
    run = simulate(tied)
    g = tied.guides
    depth = (tied.beads.radius + g.radius + g.clearance) * np.cos(g.tube_angle)
    assert run.meta["holder_crossing_max_m"] < -0.75 * depth
    t_end = dem3d.run_plan(tied, dem3d.setup(tied)).t_end
    assert run.histories["t_guide"][-1] == pytest.approx(t_end, abs=1e-3 * t_end)
    held = simulate(_holder("guides.out_of_plane=fixed", "beads.out_of_plane.amplitude=0",
                            "solver.model=dem3d-fe"))
    assert np.abs(run.histories["guide_deflection"]).max() == pytest.approx(
        np.abs(held.histories["guide_deflection"]).max(), rel=0.1)
    with pytest.raises(SimulationError, match=r"^bead \d+ left the holder at t = ([\d.]+) ms: "
                       r".*; 1 tie per side of 100 N/m did not hold them \(guides.ties\)") as e:
        simulate(_holder("guides.ties.count=1", "guides.ties.stiffness=1e2 N/m"))
    assert float(str(e.value).split("t = ")[1].split(" ms")[0]) > 33.0


def _tied_relative(k: float) -> float:
    """m: the largest relative translation of any tie's two nodes over the reduced curved
    scene's run (200 g striker, one tie per side of ``k``), from the state histories."""
    scene = reduced_scene("dem3d-fe", mass=0.2, guides__ties__count=1,
                          guides__ties__stiffness=f"{k} N/m",
                          solver__state_sample_rate="400 kHz")
    s = dem3d.setup(scene)
    d = simulate(scene).histories["tube_displacement"]  # (rows, tubes, nodes, 3), global
    starts = s.assembled.dof_start
    largest = 0.0
    for row in s.model.ties:
        dofs = [int(row[TIE3_DOF_A]), int(row[TIE3_DOF_B])]
        ta, tb = (int(np.searchsorted(starts, x, side="right")) - 1 for x in dofs)
        na, nb = (dofs[0] - starts[ta]) // 6, (dofs[1] - starts[tb]) // 6
        largest = max(largest, np.linalg.norm(d[:, ta, na] - d[:, tb, nb], axis=1).max())
    return largest


def test_in_a_run_a_stiff_tie_holds_its_nodes_together_as_one_over_k():
    """issue 26 item 1: the reduced curved chain under a 200 g striker, its tubes spreading
    out of their planes, one tie per side far stiffer than a tube (1e7 and 1e8 N/m against
    a tube's ~1e5 N/m): the tied nodes' largest relative translation over the run falls as
    1/k, ten times k a tenth of it (asserted 0.09-0.11; measured 0.099, the tie's force
    k |d| ~ 37 N at both)."""
    soft, stiff = _tied_relative(1e7), _tied_relative(1e8)
    assert 0.09 <= stiff / soft <= 0.11



def test_the_settles_force_is_its_potentials_gradient_with_ties():
    """issue 26 item 1: the settle's static problem (models.dem3d_setup._Static3d) holds the
    ties in both its residual and its potential: at the placed chain with one tied node
    moved (its tie stretched), the residual on that node's translations is -dPi/du by
    central differences (1e-6 of the largest), and it differs from the untied problem's by
    the tie's force k d turned into the node's frame (1e-9 of it)."""
    import dataclasses

    from granchain.models.dem3d_setup import _Static3d

    scene = reduced_scene("dem3d-fe", guides__ties__count=1, guides__ties__stiffness="1e6 N/m")
    s = holder_setup(scene)
    a = int(s.model.ties[0, TIE3_DOF_A])
    residuals, grads = [], []
    for setup in (s, dataclasses.replace(s, model=s.model._replace(ties=NO_TIES3))):
        p = _Static3d(scene, setup, placed_state(scene, setup))
        z = p.z()
        cols = p.col[a:a + 3]
        z[cols] += np.array([1e-6, -2e-6, 3e-6])
        residuals.append(p.force(z)[cols])
        h = 1e-9
        grads.append(np.array([(p.energy(z + h * e) - p.energy(z - h * e)) / (2 * h)
                               for e in np.eye(z.size)[cols]]))
    for r, g in zip(residuals, grads, strict=True):
        assert np.abs(r + g).max() <= 1e-6 * np.abs(r).max()
    u = np.zeros(s.assembled.inverse_mass.size)
    u[a:a + 3] = [1e-6, -2e-6, 3e-6]
    tie = np.zeros_like(u)
    tie_forces(s.model.ties, u, tie)
    assert np.abs(residuals[0] - residuals[1] - tie[a:a + 3]).max() <= 1e-9 * np.abs(
        tie[a:a + 3]).max()
