"""The static settle of the 2-D levels: the chain at rest under gravity before the impact.

Frictionless, striker away: Newton on the potential energy (contacts, guide strain,
gravity) with a sparse Hessian by coloured finite differences and a sparse LDL^T, gravity
ramped in load steps on FE guides (a continuation that keeps to the loaded branch and finds
the fold where the chain buckles); cached per process. The forces and energies are the
kernel's (core.dem2d), so the settled state is an equilibrium of the run's own forces.
docs/model.md, "Settling under gravity", is the full account.
"""

from __future__ import annotations

import collections
import hashlib
import math
from typing import Protocol

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from granchain import viscoelastic
from granchain.assembly import LAW_HERTZ_A, assemble
from granchain.contact_laws import BY_ID, HERTZ_LAW
from granchain.core import compile_for, compiled_entry
from granchain.core.beam import Frame
from granchain.core.colouring import greedy_colouring
from granchain.core.dem2d import dem2d_energy, dem2d_forces, dem2d_work, mechanisms_of
from granchain.core.normal_law import plastic_total
from granchain.core.structs import (
    BEAD_RADIUS,
    CAP_DISPLACEMENT,
    CAP_VELOCITY,
    ENERGY_CONTACT,
    ENERGY_ENTRIES,
    ENERGY_GRAVITY,
    ENERGY_STRAIN,
    FLAG_BEAM,
    FLAG_FRICTION,
    GUIDE_HERTZ,
    GUIDE_LONGEST_ELEMENT,
    GUIDE_RADIUS,
    GUIDE_TUBE_COS,
    PAIR_HERTZ,
    Chain1dLaws,
    Dem2dModel,
    Dem2dState,
    Dem2dVelocities,
)
from granchain.core.top_plate import TP_BASE, plate_place, top_plate_slaves
from granchain.geometry import (
    REST_CENTRED,
    REST_FACE,
    REST_MINUS,
    REST_PAIR,
    REST_PLUS,
    ChainGeometry,
    RestingChain,
    resting_placement,
)
from granchain.models.base import SimulationError
from granchain.scene import Scene

__all__ = ["settle", "compile_without_forces", "settle_sensor_cap", "sensor_cap_rounds",
           "settle_cache_clear", "recall", "remember", "static_accept", "STATIC_ACCEPT",
           "RAMP_STEPS"]


class SettleSetup(Protocol):
    """What the settle reads of a level's setup (``models.dem.DemSetup``)."""

    geometry: ChainGeometry
    frame: Frame
    model: Dem2dModel
    start_elements: np.ndarray  # the search state's elements of the placed chain


STATIC_TOLERANCE = 1e-6  # settle: target max residual force, in units of one bead's weight
# A residual force below this is accepted when Newton stalls: finite differences cannot
# resolve contacts that sit exactly at zero overlap (B h^1.5 ~ 1e-8 N for h = 1e-10 m).
STATIC_ACCEPT = 1e-4
# ... or this fraction of the chain's weight (the largest static contact force), if more: on
# a long chain the finite-difference Hessian cannot resolve one bead weight in a thousand
STATIC_ACCEPT_CHAIN = 1e-6


def static_accept(bead_count: int) -> float:
    """The residual (bead weights) a settle may end at."""
    return max(STATIC_ACCEPT, STATIC_ACCEPT_CHAIN * bead_count)


RAMP_STEPS = 8  # settle (soft guides): gravity is raised in this many equal load steps, ...
RAMP_TOLERANCE = 1e-3  # ... each solved to this residual (bead weights), the last one fully;
RAMP_HALVINGS = 6  # ... a load step Newton cannot follow is halved, down to 2^-this of one
RAMP_ITERATIONS = 20  # Newton iterations at one load step before it counts as not followed
RAMP_FIRST = 4  # ... (this many times more for the first, from the placed chain)
RAMP_EASY = 8  # ... and a step solved within this many is doubled again (up to the first)
COLLAPSE_GAP = 0.02  # settle: a gap of this many radii between beads = the chain collapsed
# The Hessian pattern couples a bead to the DOF of its contact element on each guide and of
# this many elements either side (0 suffices: a 1e-10 m perturbation moves a contact point
# across a node only when it sits on one; tests/test_settle.py checks the dense Hessian).
HESSIAN_WINDOW = 0
SETTLE_CACHE_SIZE = 16  # settled states kept per process: a sweep settles each offset once


class _Static:
    """The frictionless static problem at a fraction of gravity, on the kernel's forces.

    Unknowns z = (bead centres, free guide DOF); the residual r(z) = bead forces and guide
    nodal forces = -dPi/dz, Pi the potential energy (contacts, guide strain, gravity). Every
    r and Pi is one ``dem2d_forces`` / ``dem2d_energy`` call (counted in ``evaluations``).

    ``laws`` / ``guide_laws`` (structs.Chain1dLaws, or None: Hertz, the kernel's Hertz calls
    as before the law interface): the contacts' own laws on their loading curves, as
    monotone loading from the unloaded chain gives them. Each evaluation starts from a zero
    law state, so a contact's force is its loading curve's F_load(delta) and its energy the
    loading work W_load(delta) (the law's stored energy plus the work of yielding,
    ``plastic_total``): Pi's gradient is still minus the forces. The states left after an
    evaluation are the ones that overlap implies (the largest overlap, the unloading curve).
    """

    def __init__(self, scene: Scene, s: SettleSetup, x: Dem2dState, flags: np.ndarray,
                 laws: Chain1dLaws | None = None, guide_laws: Chain1dLaws | None = None):
        self.s, self.x = s, x
        self.laws, self.guide_laws = laws, guide_laws
        n = self.n = scene.beads.count
        self.model = s.model._replace(flags=flags)
        self.work = dem2d_work(n, s.frame.n_dof, s.model.guides)
        self.springs = Dem2dVelocities(x.vel, x.spin, x.guide_vel)  # dt = 0: none advance
        # a bead's weight: the residual's scale (the heaviest bead's); each bead's, for the
        # part of gravity a load step leaves off (one scalar for equal beads, as before)
        x = assemble(scene)
        self.weight = load_scale(scene, x.mass[1:])
        g = scene.gravity_along  # exactly scene.gravity on a vertical chain
        self.weights = float(x.mass[1:].max()) * g if x.uniform else x.mass[1:] * g
        # an inclined chain's lateral weights and the held precompression: ramped with
        # gravity (docs/model.md sections 22, 23); None: neither (the operations as before)
        held = scene.striker.precompression
        self.steady = None if scene.gravity_lateral == 0.0 and held == 0.0 else (
            x.mass[1:] * scene.gravity_lateral, held)
        beam = bool(flags[FLAG_BEAM])
        self.free = np.flatnonzero(s.frame.free) if beam else np.zeros(0, dtype=np.int64)
        size = 2 * n + self.free.size
        rotation = np.zeros(size, dtype=bool)
        rotation[2 * n:] = (self.free % 3) == 2
        self.step = np.where(rotation, 1e-8, 1e-10)  # finite-difference steps: m, and rad
        # trust region: a rotation theta moves the guide's points by up to about theta L
        self.scale = np.where(rotation,
                              float(s.model.contacts.guide[0, GUIDE_LONGEST_ELEMENT]), 1.0)
        radius = s.model.bodies.beads[:, BEAD_RADIUS]
        self.touching = radius[:-1] + radius[1:]  # the centre distance of two beads touching
        self.last_radius = radius[-1]
        self.col = np.full(s.frame.n_dof, -1, dtype=np.int64)  # DOF -> unknown (-1: fixed)
        self.col[self.free] = 2 * n + np.arange(self.free.size)
        self.size = size
        self.plate = s.model.guides.top_plate if beam else np.zeros(0)
        self.frac = 1.0
        self.evaluations = 0
        # the laws passed even when None: the types the integrators call these kernels with,
        # so that their machine code is compiled once, not again for omitted laws
        self.mechanisms = mechanisms_of(self.model)
        self._forces = compiled_entry(dem2d_forces, self.model, self.x, self.springs, 0.0,
                                      self.work, laws, guide_laws, self.mechanisms)
        self._plan_key = None
        self._plan_value = ()
        self._law_states = [t.state for t in (laws, guide_laws) if t is not None]

    def z(self) -> np.ndarray:
        return np.concatenate([self.x.pos.ravel(), self.x.guide_dof[self.free]])

    def put(self, z: np.ndarray) -> None:
        self.x.pos[:] = z[:2 * self.n].reshape(self.n, 2)
        self.x.guide_dof[self.free] = z[2 * self.n:]
        if self.plate.size:  # the guides' top ends follow the plate
            plate_place(self.plate, self.x.guide_dof)

    def force(self, z: np.ndarray) -> np.ndarray:
        self.put(z)
        for state in self._law_states:  # from the unloaded contact: the loading curve
            state[:] = 0.0
        self._forces(self.model, self.x, self.springs, 0.0, self.work, self.laws,
                     self.guide_laws, self.mechanisms)
        fb = self.work.bead_force
        fb[:, 1] += (1.0 - self.frac) * self.weights  # the part of gravity not yet on
        if self.steady is not None:
            fb[:, 0] += (1.0 - self.frac) * self.steady[0]
            fb[0, 1] += (1.0 - self.frac) * self.steady[1]
        self.evaluations += 1
        out = np.empty(self.size)
        out[:2 * self.n] = fb.ravel()
        self.work.guide_force.take(self.free, out=out[2 * self.n:])
        return out

    def energy(self, z: np.ndarray) -> float:
        out = np.zeros(ENERGY_ENTRIES)
        if self.laws is None and self.guide_laws is None:
            self.put(z)
            dem2d_energy(self.model, self.x, self.work, out, None, None, False,
                         self.mechanisms)
            pi = out[ENERGY_CONTACT] + out[ENERGY_STRAIN] + out[ENERGY_GRAVITY]
        else:  # the states at these overlaps, then stored energy + work of yielding
            self.force(z)
            dem2d_energy(self.model, self.x, self.work, out, self.laws, self.guide_laws, False,
                         self.mechanisms)
            pi = out[ENERGY_CONTACT] + out[ENERGY_STRAIN] + out[ENERGY_GRAVITY] + sum(
                plastic_total(t) for t in (self.laws, self.guide_laws) if t is not None)
        self.evaluations += 1
        if self.steady is not None:  # the lateral weights' and the held force's parts not on
            pi -= (1.0 - self.frac) * (float(self.steady[0] @ z[0:2 * self.n:2])
                                       + self.steady[1] * float(z[1]))
        if isinstance(self.weights, float):
            return pi - (1.0 - self.frac) * self.weights * float(z[1:2 * self.n:2].sum())
        return pi - (1.0 - self.frac) * float(self.weights @ z[1:2 * self.n:2])

    def levenberg_scale(self, hess: sp.spmatrix) -> np.ndarray:
        return levenberg_scale(hess, self.scale != 1.0)

    def overlaps(self, z: np.ndarray) -> np.ndarray:
        """Bead-bead overlaps (m; negative: open) and the last bead's on the sensor."""
        p = z[:2 * self.n].reshape(self.n, 2)
        d = p[1:] - p[:-1]
        out = np.empty(self.n)
        np.subtract(self.touching, np.hypot(d[:, 0], d[:, 1]), out=out[:-1])
        out[-1] = self.last_radius - p[-1, 1]
        return out

    def gap(self, z: np.ndarray) -> float:
        """The largest gap between consecutive beads (m): the most negative overlap."""
        return float(-self.overlaps(z)[:-1].min(initial=np.inf))

    def pattern(self) -> sp.csr_matrix:
        """Which unknowns each force can depend on, at the current contact elements.

        Cliques of mutually coupled unknowns: a bead with itself and its neighbours
        (bead-bead contacts), the six DOF of each element (K), and on each guide a bead
        with the DOF of the elements around its contact element (the contact force on the
        bead and its reaction spread on those elements).
        """
        n = self.n
        b = np.arange(n)
        cliques = [np.column_stack([2 * b, 2 * b + 1]),
                   np.column_stack([2 * b[:-1], 2 * b[:-1] + 1, 2 * b[1:], 2 * b[1:] + 1])]
        if self.free.size:
            frame = self.s.frame

            def dof(nodes):  # (m, k) nodes -> (m, 3k) unknowns
                d = 3 * nodes[:, :, None] + np.arange(3)
                return self.col[d.reshape(nodes.shape[0], -1)]

            cliques.append(dof(frame.elem_nodes))
            window = np.arange(-HESSIAN_WINDOW, HESSIAN_WINDOW + 1)
            for g, (first, last) in enumerate(frame.guide_elems):
                e = np.clip(self.x.guide_element[:, g][:, None] + window, first, last - 1)
                nodes = frame.elem_nodes[e].reshape(n, -1)
                cliques.append(np.column_stack([2 * b, 2 * b + 1, dof(nodes)]))
            if self.plate.size:
                cliques.append(self._plate_clique(dof))
        return clique_pattern(cliques, self.size)

    def _plate_clique(self, dof) -> np.ndarray:
        """The plate's unknowns with those its slaves (the guides' top nodes) couple to: the
        DOF of the elements at the slaves and the beads in contact with those elements."""
        frame = self.s.frame
        base = int(self.plate[TP_BASE])  # the plate's first DOF
        top = np.flatnonzero(np.isin(frame.elem_nodes, self._slave_nodes()).any(axis=1))
        unknowns = [self.col[base:base + 3], dof(frame.elem_nodes[top]).ravel()]
        beads = np.flatnonzero(np.isin(self.x.guide_element, top).any(axis=1))
        unknowns += [2 * beads, 2 * beads + 1]
        return np.unique(np.concatenate(unknowns))[None, :]

    def _slave_nodes(self) -> np.ndarray:
        return top_plate_slaves(self.plate)

    def _plan(self) -> tuple:
        """``fd_plan`` for the current contact elements (kept while they do not change)."""
        key = self.x.guide_element.tobytes()
        if self._plan_key != key:
            self._plan_key, self._plan_value = key, fd_plan(self.pattern(), self.step)
        return self._plan_value

    def hessian(self, z: np.ndarray, r: np.ndarray) -> tuple[sp.csr_matrix, int]:
        """The sparse Hessian of Pi at z (r = force(z)): ``fd_hessian``."""
        return fd_hessian(self, z, r, self._plan(), self.step)


def levenberg_scale(hess: sp.spmatrix, rotation: np.ndarray) -> np.ndarray:
    """|diag H|, floored per kind of unknown (lengths; rotations: ``rotation``) at a fraction
    of its median: a bead barely touching its guides has almost no stiffness of its own, and
    without the floor no multiple of the diagonal would damp it."""
    d = np.abs(hess.diagonal())
    for kind in (rotation, ~rotation):
        if kind.any():
            d[kind] = np.maximum(d[kind], LEVENBERG_FLOOR * _median(d[kind]))
    return d


def _median(v: np.ndarray) -> float:
    """``np.median(v)`` of a non-empty 1-D array, the same float (the middle value, or the
    mean of the middle two: their sum halved, as np.mean takes it), without np.median's
    generic reduction (a tenth of a settle's Python); a NaN: np.median's own."""
    if not np.isfinite(v).all():
        return float(np.median(v))
    half = v.size // 2
    if v.size % 2:
        return float(np.partition(v, half)[half])
    low, high = np.partition(v, (half - 1, half))[half - 1:half + 1]
    return float((low + high) / 2.0)


def clique_pattern(cliques: list[np.ndarray], size: int) -> sp.csr_matrix:
    """The symmetric 0/1 pattern of ``size`` unknowns in which every row of every clique (an
    (m, k) array of unknowns; -1: a fixed DOF, left out) couples all its entries."""
    rows, cols = [], []
    for c in cliques:
        r = np.broadcast_to(c[:, :, None], c.shape + (c.shape[1],))
        k = np.broadcast_to(c[:, None, :], c.shape + (c.shape[1],))
        keep = (r >= 0) & (k >= 0)
        rows.append(r[keep])
        cols.append(k[keep])
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    p = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(size, size))
    p.data[:] = 1.0  # duplicates were summed
    return p


def compile_without_forces(s: SettleSetup, x: Dem2dState, laws: Chain1dLaws | None,
                           guide_laws: Chain1dLaws | None, mechanisms: bool | None) -> None:
    """Load, or compile into the cache, the kernels the settle and the 2-D integrators call
    that call no force kernel, for the types they call them with (nothing is evaluated):
    the energy kernel (``_Static.energy``'s call) and the colouring of the finite-difference
    plan (``fd_plan``'s). The pool's pre-pass compiles these on one worker while another
    compiles the force kernel (models.base.prepare_parts)."""
    work = dem2d_work(x.pos.shape[0], s.frame.n_dof, s.model.guides)
    for kernel, args in ((dem2d_energy, (s.model, x, work, np.zeros(ENERGY_ENTRIES), laws,
                                         guide_laws, False, mechanisms)),
                         (greedy_colouring, (np.zeros(1, np.int64), np.zeros(0, np.int64)))):
        compile_for(kernel, *args)


def fd_plan(p: sp.csr_matrix, step: np.ndarray) -> tuple:
    """The finite-difference plan of a symmetric coupling pattern ``p``: its CSR structure,
    the colours, the entries each colour fills (in colour order, with each one's colour),
    where each entry's transpose sits, and each colour's perturbation (``step`` on its
    unknowns)."""
    p.sort_indices()
    conflict = (p @ p).tocsr()  # p is symmetric: the columns sharing a row
    colour = greedy_colouring(conflict.indptr.astype(np.int64),
                               conflict.indices.astype(np.int64))
    q = p.tocoo()  # CSR order
    order = np.argsort(colour[q.col], kind="stable")
    t = sp.csr_matrix((np.arange(1.0, q.nnz + 1), (q.col, q.row)), shape=p.shape)
    t.sort_indices()
    transpose = t.data.astype(np.int64) - 1
    perturb = [np.where(colour == c, step, 0.0) for c in range(colour.max() + 1)]
    return (p.indptr, p.indices, order, colour[q.col][order], q.row[order], q.col[order],
            transpose, perturb)


def fd_hessian(problem, z: np.ndarray, r: np.ndarray, plan: tuple, step: np.ndarray
               ) -> tuple[sp.csr_matrix, int]:
    """The sparse Hessian of a static problem's potential at z (r = problem.force(z)) by
    coloured finite differences on ``plan`` (``fd_plan``).

    Curtis-Powell-Reid: unknowns whose pattern columns share no row are perturbed together,
    so one Hessian costs one force evaluation per colour (a few tens, set by the local
    coupling, not by the bead count). Symmetrised. Returns (H, colours).
    """
    indptr, indices, order, entry_colour, rows, cols, transpose, perturb = plan
    differences = np.empty((len(perturb), r.size))
    for colour, dz in enumerate(perturb):
        np.subtract(problem.force(z + dz), r, out=differences[colour])
    vals = np.empty(rows.size)
    vals[order] = -differences[entry_colour, rows] / step[cols]
    size = r.size
    h = sp.csr_matrix((0.5 * (vals + vals[transpose]), indices, indptr), shape=(size, size))
    return h, len(perturb)


def _as_csc(h: sp.csr_matrix) -> sp.csc_matrix:
    """``h.tocsc()`` of a symmetric matrix without the transposition: a canonical CSR matrix
    that is exactly symmetric (the coloured Hessian is, by construction: h_ij and h_ji are
    the same sum, 0.5 (v_ij + v_ji)) has its CSC's arrays. Else the transposition."""
    if h.format == "csr" and h.has_canonical_format:
        return sp.csc_matrix((h.data, h.indices, h.indptr), shape=h.shape)
    return h.tocsc()


def _factor(h: sp.spmatrix):
    """SuperLU of a symmetric matrix with a symmetric ordering and diagonal pivots (so an
    LDL^T, D = diag U); None if it is exactly singular."""
    try:
        return splu(_as_csc(h), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                    options={"SymmetricMode": True})
    except RuntimeError:  # exactly singular
        return None


def _ldl(h: sp.spmatrix):
    """``_factor(h)`` and its count of negative pivots = of negative eigenvalues
    (Sylvester); a matrix that needed an off-diagonal pivot is not positive definite
    (counted as at least one). Returns (factor or None if singular, negative count)."""
    lu = _factor(h)
    if lu is None:
        return None, 1
    negative = int((lu.U.diagonal() <= 0).sum())
    if not np.array_equal(lu.perm_r, lu.perm_c):
        negative = max(negative, 1)
    return lu, negative


def negative_modes(hess: sp.spmatrix) -> int:
    """The count of the static Hessian's non-positive modes at a settled state (``_ldl``'s
    negative pivots): 0 a minimum of the energy (stable); above 0 a saddle, or a direction
    nothing holds (docs/model.md section 12: ``settle_negative_modes``)."""
    return _ldl(hess)[1]


def _damped(h: sp.csr_matrix, lam: float, scale: np.ndarray) -> sp.csc_matrix:
    """``h + lam * sp.diags(scale)`` as the CSC SuperLU takes, entry for entry as scipy's
    sum and ``tocsc()`` give it (each diagonal entry h_ij + lam scale_i, every entry that is
    zero dropped, the indices sorted), without building the diagonal matrix, merging the
    two or transposing (issue 25 item 4). ``h``: canonical CSR and exactly symmetric
    (``fd_hessian``'s), so the sum's CSR arrays are its CSC's (``_as_csc``)."""
    n = h.shape[0]
    rows = np.repeat(np.arange(n), np.diff(h.indptr))
    at = np.flatnonzero(h.indices == rows)
    if at.size != n or not h.has_canonical_format:  # a diagonal entry missing
        return (h + lam * sp.diags(scale)).tocsc()
    data = h.data.copy()
    data[at] += lam * scale
    indices, indptr = h.indices, h.indptr
    zero = data == 0.0
    if zero.any():  # as eliminate_zeros: symmetric, as h and the diagonal are
        keep = ~zero
        data, indices = data[keep], indices[keep]
        kept = np.diff(indptr) - np.bincount(rows[zero], minlength=n)
        indptr = np.concatenate(([0], np.cumsum(kept))).astype(h.indptr.dtype)
    return sp.csc_matrix((data, indices, indptr), shape=h.shape)


NEWTON_ROUNDING = 1e-2  # below this residual (bead weights) a Newton step is accepted when it
# lowers the residual: the energy change is then lost in the rounding of the energy


LEVENBERG_FLOOR = 1e-2  # of the median diagonal entry of its kind: the least Levenberg scale
TRUST_GROWTH = 64  # the trust region starts at max_step and may grow to this many times it
KEEP_OVERLAP = 0.25  # a Newton step may shrink a bead-bead overlap to this fraction at most,
KEEP_FLOOR = 1e-10  # m: ... unless it is below this (a contact that is opening)


def _keep_contacts(p: _Static, z: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """dz shortened (halved) until no bead-bead contact loses more than 1 - KEEP_OVERLAP of
    its overlap: Hertz stiffness vanishes as the overlap does, so the linear step opens the
    lightly loaded contacts of a curved chain (where it changes guides) that the load
    step's solution keeps closed, and Newton then crawls back."""
    d0 = p.overlaps(z)
    closed = d0 > KEEP_FLOOR
    for _ in range(10):
        if np.all(p.overlaps(z + dz)[closed] >= KEEP_OVERLAP * d0[closed]):
            break
        dz = 0.5 * dz
    return dz


def _newton(p: _Static, z: np.ndarray, tol: float, accept: float, max_iter: int,
            max_step: float, gap_max: float) -> tuple:
    """Minimise Pi at p.frac from z: Levenberg-Marquardt on the coloured-FD Hessian
    (H + lambda diag|H|, sparse LDL^T) with lambda steered by how well the quadratic model
    predicted the energy drop (a step is accepted when the energy falls by more than a
    tenth of the prediction; near convergence, where the energy change is lost in
    rounding, when the residual falls), each step also capped to a trust region that grows
    while the model is good and kept from opening bead-bead contacts (``_keep_contacts``).

    Returns (z, |r|_max, status, iterations); status "converged" (|r| < tol), "stalled"
    (lambda gave up below ``accept``), "collapsed" (beads far apart) or "failed".
    """
    r = p.force(z)
    pi = p.energy(z)
    lam = 1e-8
    reach = max_step  # the trust region's radius: grows while the model predicts well
    best_z, best_r = z.copy(), np.abs(r).max()
    for iteration in range(max_iter):
        r_max = np.abs(r).max()
        if r_max < tol:
            return z, r_max, "converged", iteration
        hess, _colours = p.hessian(z, r)
        scale = p.levenberg_scale(hess)
        near = r_max < NEWTON_ROUNDING * p.weight
        while True:
            lu = _factor(_damped(hess, lam, scale))  # no count: U not built
            if lu is not None:
                dz = lu.solve(r)
                big = np.abs(dz * p.scale).max() / reach
                if big > 1.0:
                    dz /= big
                dz = _keep_contacts(p, z, dz)
                predicted = float(r @ dz - 0.5 * dz @ (hess @ dz))
                z_new = z + dz
                pi_new = p.energy(z_new)
                r_new = p.force(z_new)
                r_new_max = np.abs(r_new).max()
                rho = (pi - pi_new) / predicted if predicted > 0 else -1.0
                if rho > 0.1 or (near and r_new_max < r_max):
                    break
            lam = max(10 * lam, 1e-8)
            if lam > 1e12:
                status = "stalled" if best_r < accept else "failed"
                return best_z, best_r, status, iteration + 1
        z, pi, r = z_new, pi_new, r_new
        if not np.isfinite(r_new_max):
            return best_z, best_r, "failed", iteration + 1
        if p.gap(z) > gap_max:  # far gone: do not wait for max_iter
            return z, r_new_max, "collapsed", iteration + 1
        if r_new_max < best_r:
            best_z, best_r = z.copy(), r_new_max
        if rho > 0.75 or near:
            lam = max(lam / 10, 1e-12)
            if big > 1.0:
                reach = min(2.0 * reach, TRUST_GROWTH * max_step)
        elif rho < 0.25:
            lam *= 4
            reach = max(0.5 * reach, max_step)
    if np.abs(r).max() < tol:
        return z, np.abs(r).max(), "converged", max_iter
    return best_z, best_r, ("stalled" if best_r < accept else "failed"), max_iter


def load_continuation(p: _Static, guess, first: float, max_iter: int, radius: float) -> tuple:
    """Follow the static state as gravity is raised in steps of ``first`` to 1, Newton at
    each load step from the previous solution (the first from ``guess(fraction)``); a step
    Newton cannot follow is halved (down to 2^-RAMP_HALVINGS of ``first``), a step it
    solves within ``RAMP_EASY`` iterations doubled (up to ``first``).

    Returns (z, |r|_max, iterations, load steps, collapse): collapse is None or (fraction
    at which no equilibrium continued the load path, how it failed).
    """
    weight = p.weight
    done = 0.0  # the fraction solved so far (0: none)
    z = None
    df = first
    iterations = steps = 0
    res = math.inf
    ramp = max(RAMP_TOLERANCE, 10 * STATIC_ACCEPT_CHAIN * p.n)  # a long chain: looser
    while done < 1.0:
        frac = min(1.0, done + df)
        if 1.0 - frac < 1e-9:
            frac = 1.0
        last = frac == 1.0
        p.frac = frac
        tol = (STATIC_TOLERANCE if last else ramp) * weight
        accept = (static_accept(p.n) if last else ramp) * weight
        # the first step starts from the placed chain, every bead just touching both
        # guides (no lateral stiffness yet): it may take longer; so may the shortest step,
        # once, when Newton did not follow it in max_iter (a long chain's slow
        # convergence, not a lost load path: that fails again)
        shortest = df <= first * 0.5 ** RAMP_HALVINGS
        budgets = (RAMP_FIRST,) if z is None else (1, RAMP_FIRST) if shortest else (1,)
        for budget in budgets:
            z_new, res_new, status, it = _newton(
                p, guess(frac) if z is None else z, tol, accept, max_iter * budget,
                0.05 * radius, radius)
            iterations += it
            steps += 1
            if p.gap(z_new) > COLLAPSE_GAP * radius:  # an equilibrium, but the chain came apart
                status = "collapsed"
            if status != "failed":
                break
        if status in ("converged", "stalled"):
            z, res, done = z_new, res_new, frac
            if it <= RAMP_EASY:  # an easy step: try a longer one (up to the first)
                df = min(first, 2.0 * df)
            continue
        if shortest:
            return z_new, res_new, iterations, steps, (frac, status)
        df *= 0.5
    return z, res, iterations, steps, None


_SETTLED: collections.OrderedDict = collections.OrderedDict()
# the columns of the bead-guide contact table the static forces read (Hertz's coefficient and
# the geometry): not the damping, the tangential stiffness or the friction
_STATIC_GUIDE = [GUIDE_HERTZ, GUIDE_RADIUS, GUIDE_LONGEST_ELEMENT, GUIDE_TUBE_COS]


def _settle_key(scene: Scene, s: SettleSetup, max_iter: int, laws: Chain1dLaws | None,
                guide_laws: Chain1dLaws | None) -> tuple:
    """Everything the settled state depends on: the placement and the guides (offset, beads,
    guides, as in ``_guides``), the static model (a hash of the assembly's arrays: every
    body and every contact law, whatever law a row has; and of the kernel's contact
    tables' static columns, ``_STATIC_GUIDE``; and of the law rows, ids and parameters, where
    a law is not Hertz: the assembly's law column is Hertz's whatever the law), gravity and
    whether the guides are integrated. The hash holds more than the static forces need (the
    striker), so a sweep's strikers settle once each: a few Newton solves, never a stale
    state. The contacts' damping and friction are left out (issue 25 item 4): the settle is
    frictionless at rest, where a damping term is its coefficient times a zero rate (the
    settled state is bit-identical whatever they are: tests/test_ensemble_overhead.py), so
    the rows of a study that change only them share one settle."""
    contacts = s.model.contacts
    tables = hashlib.sha256(
        np.ascontiguousarray(contacts.pairs[1:, PAIR_HERTZ]).tobytes()
        + np.ascontiguousarray(contacts.guide[:, _STATIC_GUIDE]).tobytes()).hexdigest()
    key = (scene.offset, scene.beads, scene.guides, bool(s.model.flags[FLAG_BEAM]),
           scene.gravity, scene.gravity_angle, scene.striker.precompression,
           _static_digest(scene), tables, max_iter)
    if laws is None and guide_laws is None:
        return key
    h = hashlib.sha256()
    for t in (laws, guide_laws):
        h.update(b"-" if t is None else np.ascontiguousarray(t.law).tobytes()
                 + np.ascontiguousarray(t.params).tobytes())
    return (*key, h.hexdigest())


def _static_digest(scene: Scene) -> str:
    """The assembly's bodies and the laws of the contacts the static solve sees (every row
    but the striker's: it is held out of reach), hashed."""
    x = assemble(scene)
    h = hashlib.sha256()
    for a in (x.radius[1:], x.mass[1:], x.material[1:], x.law[1:], x.params[1:, LAW_HERTZ_A],
              x.r_eff[1:], x.e_eff[1:]):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def load_scale(scene: Scene, masses: np.ndarray) -> float:
    """N: the static residual's scale, the heaviest bead's weight (``masses``: the beads',
    at full g, whatever the chain's inclination), or the precompression where gravity is
    off (the 2-D settles' and dem3d-fe's)."""
    weight = float(masses.max()) * scene.gravity
    return weight if weight > 0.0 else scene.striker.precompression


def rest_loads(scene: Scene, masses: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The loads of a curved chain of unequal radii's rigid rest state
    (geometry.resting_placement's ``weights`` and ``lateral``, N each; ``masses`` the
    beads'): the weights along the chain with the held force on bead 1, and the weights
    across it; None where there is no rest state to find: equal radii, a straight chain, or
    nothing along the chain (horizontal, nothing held). The 2-D settles' and dem3d-fe's."""
    along = masses * scene.gravity_along
    along[0] += scene.striker.precompression
    if not isinstance(scene.beads.radius, tuple) or scene.offset == 0.0 or not along.sum() > 0:
        return None
    return along, masses * scene.gravity_lateral


def settle_cache_clear() -> None:
    """Forget the settled states of this process."""
    _SETTLED.clear()


def settle(scene: Scene, s: SettleSetup, x: Dem2dState, max_iter: int = RAMP_ITERATIONS,
           laws: Chain1dLaws | None = None, guide_laws: Chain1dLaws | None = None) -> dict:
    """Static equilibrium under gravity (frictionless, striker away), in place: the beads'
    centres and the guide DOF, from the placed chain (a fresh state). Returns
    diagnostics; raises SimulationError where no equilibrium continues the load path.

    ``laws`` / ``guide_laws``: the contacts' normal laws where they are not Hertz (as the
    kernel takes them); the settle minimises on their loading curves (``_Static``) and
    leaves in their states what the settled overlaps imply (a contact past yield on the
    unloading curve from its settled overlap), for the run to start from.

    The frictionless forces are exactly minus the gradient of the potential energy
    (contacts, guide strain, gravity), so the equilibrium is its minimum. Soft guides: a
    Newton continuation in the gravity fraction (``load_continuation``: ``RAMP_STEPS`` load
    steps, each solved by ``_newton`` from the previous state, halved where it cannot be
    followed), which keeps to the loaded branch and finds the fold (the chain collapses);
    rigid guides: Newton at full gravity. The Hessian is sparse, by coloured finite
    differences, so a Newton step costs a few tens of force evaluations and a sparse solve
    whatever the bead count.

    Cached per process on ``_settle_key`` (a sweep's strikers share it): a hit copies the
    stored state (or raises the stored failure).
    """
    fresh = (np.array_equal(x.pos, s.geometry.beads) and not x.guide_dof.any()
             and np.array_equal(x.guide_element, s.start_elements))
    key = _settle_key(scene, s, max_iter, laws, guide_laws) if fresh else None
    got = recall(key) if key is not None else None
    if got is not None:
        if isinstance(got, str):
            raise SimulationError(got)
        pos, u, guide_element, guide_search, states, diag = got
        x.pos[:], x.guide_dof[:], x.guide_element[:], x.guide_search[:] = (
            pos, u, guide_element, guide_search)
        for t, state in zip((laws, guide_laws), states, strict=True):
            if t is not None:
                t.state[:] = state
        x.vel[:] = x.spin[:] = x.guide_vel[:] = 0.0
        x.striker[:] = (1e3 * s.geometry.top + 1.0, 0.0)
        return {**diag, "settle_cached": 1}
    try:
        diag = _settle(scene, s, x, max_iter, laws, guide_laws)
    except SimulationError as err:
        if key is not None:
            remember(key, str(err))
        raise
    if key is not None:
        states = tuple(None if t is None else t.state.copy() for t in (laws, guide_laws))
        remember(key, (x.pos.copy(), x.guide_dof.copy(), x.guide_element.copy(),
                        x.guide_search.copy(), states, diag))
    return {**diag, "settle_cached": 0}


def recall(key: tuple):
    """The settled state (or the failure's message) stored under ``key`` in this process,
    marked as the latest used; None: none stored."""
    got = _SETTLED.get(key)
    if got is not None:
        _SETTLED.move_to_end(key)
    return got


def remember(key: tuple, value) -> None:
    """Store a settled state (or a failure's message) under ``key``, the oldest beyond
    SETTLE_CACHE_SIZE forgotten (every level's settle: dem-fe's and dem3d-fe's)."""
    _SETTLED[key] = value
    while len(_SETTLED) > SETTLE_CACHE_SIZE:
        _SETTLED.popitem(last=False)


def _settle(scene: Scene, s: SettleSetup, x: Dem2dState, max_iter: int,
            laws: Chain1dLaws | None, guide_laws: Chain1dLaws | None) -> dict:
    n = scene.beads.count
    hertz = s.model.contacts.pairs[:, PAIR_HERTZ]
    x_static = assemble(scene)
    weight = load_scale(scene, x_static.mass[1:])
    # an inclined or precompressed chain (None: vertical, none held: as before)
    along, held = scene.gravity_along, scene.striker.precompression
    steady = not (scene.gravity_angle == 0.0 and held == 0.0)
    # kg above contact i + 1 (beads 1..i + 1), for a chain of unequal beads
    above = np.cumsum(x_static.mass[1:])
    beam = bool(s.model.flags[FLAG_BEAM])
    first = 1.0 / RAMP_STEPS if beam else 1.0  # the first load step
    flags = s.model.flags.copy()
    flags[FLAG_FRICTION] = 0
    x.striker[:] = (1e3 * s.geometry.top + 1.0, 0.0)  # striker out of reach
    x.vel[:] = x.spin[:] = x.guide_vel[:] = 0.0
    p = _Static(scene, s, x, flags, laws, guide_laws)
    placed = p.z()
    loads = rest_loads(scene, x_static.mass[1:])
    loose = loads is not None
    if loose:  # unequal radii, curved: the rigid beads' rest state (geometry), not the
        # centre line, where a bead with clearance has no lateral stiffness
        g = scene.guides
        rest = resting_placement(g.shape, scene.offset, n, scene.beads.radius, g.radius,
                                 g.clearance, s.geometry.height, loads[0], g.tube_cos,
                                 lateral=loads[1])
        placed[:2 * n] = rest.centres.ravel()
        lines = s.model.guides.guide_elems.shape[0]
        beside = folded_foot(rest, weight)
        if beside is not None:  # tests/test_heterogeneous.py: a rest state the kernels
            # cannot hold
            raise SimulationError(FOOT_FOLDS.format(head="settle", bead=beside, n=n,
                                                    level="the 2-D levels do"))

    def guess(frac: float) -> np.ndarray:
        if loose:
            return _pressed(rest, frac, placed, s.model, laws, guide_laws, lines)
        # the 1-D preload at this fraction (contact c from the top carries c + 1 weights)
        if steady:  # contact i + 1 carries beads 1..i + 1 along the chain and the held force
            load = (above * along + held) * frac
            below = (np.array([BY_ID[int(laws.law[i + 1])].overlap_at_force(
                laws.params[i + 1], load[i]) for i in range(n)]) if laws is not None
                else (load / hertz[1:]) ** (2 / 3))
        elif laws is not None:  # each contact's own loading curve (contact_laws twins)
            below = np.array([BY_ID[int(laws.law[i + 1])].overlap_at_force(
                laws.params[i + 1], above[i] * frac * scene.gravity) for i in range(n)])
        elif x_static.uniform:  # the operations as they always were (the reversed weights
            # n - i: only a starting point, which Newton leaves; kept for the bits)
            below = np.array([HERTZ_LAW.overlap_at_force(
                HERTZ_LAW.coefficient_row(hertz[i + 1]), (n - i) * frac * weight)
                for i in range(n)])
        else:
            below = (above * (frac * scene.gravity) / hertz[1:]) ** (2 / 3)
        z = placed.copy()
        z[1:2 * n:2] -= np.cumsum(below[::-1])[::-1]
        return z

    z, res, iterations, steps, collapse = load_continuation(p, guess, first, max_iter,
                                                        float(x_static.radius[1:].max()))
    res = float(res / weight)
    failed = collapse is not None or not np.isfinite(res) or res > static_accept(n)
    if failed and loose:  # tests/test_heterogeneous.py: the loose beads' rest, not a fold
        where = ("" if collapse is None or collapse[0] >= 1.0
                 else f", the load path ending at {100 * collapse[0]:.2g}% of gravity")
        raise SimulationError(
            f"settle: no static equilibrium found for this curved chain of unequal radii "
            f"(residual {res:.3g} bead weights after {iterations} Newton iterations{where}): "
            "from the rigid beads' rest state Newton did not find where its loose beads rest "
            "(in soft guides: a load path it cannot follow); set solver.settle: false, or "
            "gravity: 0")
    if collapse is not None and beam:
        raise SimulationError(_buckling_message(scene, *collapse,
                                                smallest_step=first * 0.5**RAMP_HALVINGS))
    if failed:
        raise SimulationError(f"settle: no static equilibrium found (residual {res:.3g} bead "
                              f"weights after {iterations} Newton iterations)")
    hess, _colours = p.hessian(z, p.force(z))
    negative = negative_modes(hess)
    p.force(z)  # the state (and the contact search state) at the solution, not perturbed
    return {"settle_residual": res, "settle_iterations": iterations, "settle_load_steps": steps,
            "settle_evaluations": p.evaluations, "settle_negative_modes": negative}


# a rigid rest state with a bead beside the last one on the sensor face: no level's kernel
# holds it (bead N alone has a face contact), each level's settle refuses it in one line
FOOT_FOLDS = ("{head}: this curved chain of unequal radii comes to rest with bead {bead} "
              "beside bead {n} on the sensor face (its foot folds: the rigid beads' rest "
              "state), which {level} not model (bead {n} alone touches the face); set "
              "solver.settle: false, or gravity: 0")


def folded_foot(rest: RestingChain, weight: float) -> int | None:
    """The first bead (1-based) but the last that the rigid rest state ``rest`` sets on the
    sensor face with a force above 1e-9 ``weight`` (FOOT_FOLDS); None: bead N alone."""
    n = rest.centres.shape[0]
    beside = rest.bead[(rest.kind == REST_FACE) & (rest.bead < n - 1)
                       & (rest.force > 1e-9 * weight)]
    return int(beside[0]) + 1 if beside.size else None


def _pressed(rest: RestingChain, frac: float, placed: np.ndarray, model: Dem2dModel,
             laws: Chain1dLaws | None, guide_laws: Chain1dLaws | None,
             lines: int) -> np.ndarray:
    """The rigid rest state pressed into the bending-plane model's contacts at ``frac`` of
    its rigid forces (``pressed_shift``; each row's law: the pair's, the sensor's, bead i's
    first guide line's)."""
    n = rest.centres.shape[0]

    def closure(kind: int, bead: int, force: float, _side: int) -> float:
        if kind in (REST_PAIR, REST_FACE):
            c = bead + 1 if kind == REST_PAIR else n
            law, row = ((BY_ID[int(laws.law[c])], laws.params[c]) if laws is not None else
                        (HERTZ_LAW, HERTZ_LAW.coefficient_row(model.contacts.pairs[c, PAIR_HERTZ])))
        else:
            c = bead * lines
            law, row = ((BY_ID[int(guide_laws.law[c])], guide_laws.params[c])
                        if guide_laws is not None else
                        (HERTZ_LAW, HERTZ_LAW.coefficient_row(model.contacts.guide[bead,
                                                                                   GUIDE_HERTZ])))
        return law.overlap_at_force(row, force)

    z = placed.copy()
    shift = pressed_shift(rest, frac, closure)
    if shift is not None:
        z[:2 * n] += shift
    return z


def pressed_shift(rest: RestingChain, frac: float, closure) -> np.ndarray | None:
    """The rigid rest state with each contact pressed to its law's overlap at its rigid
    force (times ``frac``): the least-squares shift (2N: x, y of each centre) that closes
    every loaded row of ``rest`` by that overlap (the rows' gaps are linear in it), so that
    Newton starts with every contact that carries load closed and near its force; None:
    no row carries load. ``closure(kind, bead, force, side)``: how far the row's gap
    closes (m) at that force (a guide row's ``side`` the guide it presses, +-1; 0
    otherwise), the level's contact law (the 2-D guide line's, ``_pressed``; dem3d-fe's
    two tubes of a side, models.dem3d_setup). The one rule of every level's rest start."""
    n = rest.centres.shape[0]
    target, rows = [], []
    for k in np.flatnonzero(np.abs(rest.force) > 0.0):
        kind, bead, force = int(rest.kind[k]), int(rest.bead[k]), frac * abs(rest.force[k])
        if kind == REST_FACE and bead != n - 1:
            continue  # no contact with the face plane but the last bead's
        # the guide side the row presses (+1: +x, -1: -x; a centred bead's: its force's, a
        # positive multiplier of its across = 0 row the -x guide pushing it; 0: not a guide)
        side = (1 if kind == REST_PLUS else -1 if kind == REST_MINUS else
                (-1 if rest.force[k] > 0.0 else 1) if kind == REST_CENTRED else 0)
        delta = closure(kind, bead, force, side)
        rows.append(k)
        # a centred bead's row is signed: the force's side (a closure may be negative where
        # a level's contact surface lies off the rest state's line: copysign(1, f) delta)
        target.append(-math.copysign(1.0, rest.force[k]) * delta if kind == REST_CENTRED
                      else -delta)
    if not rows:
        return None
    return np.linalg.lstsq(rest.jacobian[rows], np.array(target), rcond=None)[0]


SENSOR_CAP_ITERATIONS = 8  # settle_sensor_cap: fixed-point rounds on the cap's compression
SENSOR_CAP_TOLERANCE = 1e-9  # ... until it moves by less than this fraction of itself


def settle_sensor_cap(scene: Scene, s: SettleSetup, x: Dem2dState,
                      laws: Chain1dLaws | None = None,
                      guide_laws: Chain1dLaws | None = None) -> dict:
    """The settled state ``x`` (``settle``'s, on a fixed face) moved onto the sensor cap:
    the cap compressed by the static force F0 on it, w = -F0 / k_s, and the chain in
    equilibrium on the face at w (Newton from the fixed-face state). F0 depends on w only
    through the guides (in rigid straight guides not at all), far below k_s, so the fixed
    point w = -F0(w) / k_s converges in a few rounds (on the contacts' loading curves, with
    ``laws`` / ``guide_laws`` as ``settle`` takes them). Returns diagnostics."""
    flags = s.model.flags.copy()
    flags[FLAG_FRICTION] = 0
    return sensor_cap_rounds(scene, _Static(scene, s, x, flags, laws, guide_laws),
                             x.sensor_cap)


def sensor_cap_rounds(scene: Scene, p, cap: np.ndarray) -> dict:
    """``settle_sensor_cap``'s fixed point on the static problem ``p`` (a 2-D ``_Static`` or
    models.dem3d_setup's 3-D one: its state's face is at ``cap``'s displacement, its last
    pair contact the sensor's): ``cap`` (structs.CAP_*) compressed by the static force on
    it, the chain in equilibrium on the face there, the cap at rest. Returns diagnostics."""
    z = p.z()
    tol = STATIC_TOLERANCE * p.weight
    accept = static_accept(p.n) * p.weight
    bead_radius = float(assemble(scene).radius[1:].max())
    res = 0.0
    rounds = 0
    while rounds < SENSOR_CAP_ITERATIONS:
        rounds += 1
        p.force(z)
        w = -float(p.work.normal_force[-1]) / scene.sensor_stiffness
        moved = abs(w - cap[CAP_DISPLACEMENT])
        cap[CAP_DISPLACEMENT] = w
        if moved <= SENSOR_CAP_TOLERANCE * abs(w):
            break
        z, res, status, _ = _newton(p, z, tol, accept, RAMP_ITERATIONS * RAMP_FIRST,
                                    0.05 * bead_radius, bead_radius)
        if status not in ("converged", "stalled"):
            raise SimulationError(f"settle: no static equilibrium on the sensor cap "
                                  f"(Newton {status}, residual {res / p.weight:.3g} bead "
                                  "weights)")
    p.force(z)  # the state (and the contact search state) at the solution
    cap[CAP_VELOCITY] = 0.0
    return {"settle_sensor_cap_m": float(cap[CAP_DISPLACEMENT]),
            "settle_sensor_cap_rounds": rounds,
            "settle_sensor_cap_residual": float(res / p.weight)}


def _buckling_message(scene: Scene, fraction: float, how: str, smallest_step: float) -> str:
    """Why the load path ended at ``fraction`` of gravity: the chain came apart (``how`` =
    "collapsed"), or Newton lost it at load steps of ``smallest_step`` (most likely the fold,
    but a load path too intricate for the settle looks the same)."""
    # the modulus the settle's frame has: a viscoelastic material's relaxed one (section 14)
    e = viscoelastic.relaxed_and_arms(scene.guides.material)[0]
    # the guides' deflection and the chain's thrust both scale with weight / (E I): the
    # chain that buckles at a fraction f of gravity needs guides about 1 / f stiffer
    # (a lower bound: the collapse shows up after the load step that passed the fold)
    if how == "collapsed":
        head = (f"settle: no static equilibrium: the chain buckles sideways in its guides "
                f"under its own weight (it collapsed at {100 * fraction:.2g}% of gravity with "
                f"guide E = {e / 1e6:.3g} MPa; an equilibrium needs E above at least "
                f"{e / fraction / 1e6:.3g} MPa at this offset, docs/model.md)")
    else:
        head = (f"settle: no static equilibrium could be followed past {100 * fraction:.2g}% "
                f"of gravity (Newton {how} at load steps of 1/{round(1.0 / smallest_step)}): "
                f"the chain probably buckles sideways in its guides under its own weight (a "
                f"fold: guide E = {e / 1e6:.3g} MPa would need to be above about "
                f"{e / fraction / 1e6:.3g} MPa), unless its load path is too intricate for "
                f"the settle (long soft chains, docs/model.md)")
    return (head + "; use stiffer guides, a smaller offset, guides.clearance, or "
            "solver.settle: false")
