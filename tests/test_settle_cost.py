"""The settle's sparse factorisations without the transposition and, inside Newton, without
the pivot count it does not use, and its residuals through the force kernel's compiled
entry (issue 25 item 4): the matrices SuperLU factors are the same, entry for entry, and the
residuals the same floats, so the settled state is the same bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from granchain import sweep
from granchain.core.structs import FLAG_FRICTION
from granchain.models import settle
from tests.scenes import PLATE, make_scene


def test_every_matrix_the_settle_factors_is_its_transposition_bit_for_bit(monkeypatch):
    """issue 25 item 4: for every matrix a settle of the paper's curved scene factors (the
    damped Hessians of Newton and the final Hessian), the CSC handed to SuperLU without a
    transposition has the very arrays ``tocsc()`` gives (the coloured Hessian is exactly
    symmetric), and the settle still counts no negative mode at its minimum."""
    seen = []
    real = settle._as_csc

    def checked(h):
        c, t = real(h), h.tocsc()
        seen.append(all(np.array_equal(getattr(c, k), getattr(t, k))
                        for k in ("indptr", "indices", "data")))
        return c

    monkeypatch.setattr(settle, "_as_csc", checked)
    settle.settle_cache_clear()
    result = sweep.execute(make_scene({"solver.t_end": "3 ms"}, mass=14.1e-3, offset=40.5e-3))
    assert result.status == "ok", result.error
    assert len(seen) > 10 and all(seen)
    assert result.meta["settle_negative_modes"] == 0


def test_a_matrix_not_in_canonical_csr_is_transposed():
    """issue 25 item 4: unsorted column indices (not canonical) or a non-CSR matrix: the
    transposition, so an asymmetric or unsorted input is never misread."""
    h = sp.csr_matrix((np.array([2.0, 1.0, 3.0]), np.array([1, 0, 1]), np.array([0, 2, 3])),
                      shape=(2, 2))  # row 0's indices unsorted: [[1, 2], [0, 3]]
    assert not h.has_canonical_format
    c = settle._as_csc(h)
    assert np.array_equal(c.toarray(), [[1.0, 2.0], [0.0, 3.0]])
    coo = sp.coo_matrix(np.array([[1.0, 2.0], [0.0, 3.0]]))
    assert np.array_equal(settle._as_csc(coo).toarray(), coo.toarray())


def _copied(t):
    """A NamedTuple of arrays (a state, a law table) with its arrays copied; None stays."""
    return None if t is None else type(t)(*[np.array(a, copy=True) for a in t])


def _dispatched_force(p: settle._Static, z: np.ndarray) -> np.ndarray:
    """The residual with ``dem2d_forces`` called through numba's dispatcher, as the settle
    called it before ``compiled_entry``."""
    from granchain.core.dem2d import dem2d_forces

    p.put(z)
    for t in (p.laws, p.guide_laws):  # the loading curve: from the unloaded contact
        if t is not None:
            t.state[:] = 0.0
    dem2d_forces(p.model, p.x, p.springs, 0.0, p.work, p.laws, p.guide_laws, p.mechanisms)
    fb, fg = p.work.bead_force, p.work.guide_force
    fb[:, 1] += (1.0 - p.frac) * p.weights
    if p.steady is not None:
        fb[:, 0] += (1.0 - p.frac) * p.steady[0]
        fb[0, 1] += (1.0 - p.frac) * p.steady[1]
    return np.concatenate([fb.ravel(), fg[p.free]])


def _looped_hessian(p: settle._Static, z: np.ndarray, r: np.ndarray) -> sp.csr_matrix:
    """The coloured finite-difference Hessian filled colour by colour, as fd_hessian did
    before it filled every entry in one assignment."""
    indptr, indices, order, entry_colour, rows, cols, transpose, perturb = p._plan()
    bounds = np.searchsorted(entry_colour, np.arange(len(perturb) + 1))
    vals = np.empty(rows.size)
    for c, dz in enumerate(perturb):
        df = _dispatched_force(p, z + dz) - r
        sl = slice(bounds[c], bounds[c + 1])
        vals[order[sl]] = -df[rows[sl]] / p.step[cols[sl]]
    return sp.csr_matrix((0.5 * (vals + vals[transpose]), indices, indptr), shape=(r.size,) * 2)


@pytest.mark.parametrize(("overrides", "offset"), [
    ({}, 40.5e-3),  # the paper's curved chain: equal beads, one weight for all
    ({"gravity_angle": "30 deg", "striker.precompression": "5 N"}, 40.5e-3),  # lateral, held
    ({"beads.count": 8, "beads.radius": {"repeat": ["9.53 mm", "6.35 mm"]}}, 24.1e-3),  # a
    # weight each
    ({"contact.normal_law": "thornton", "contact.yield_pressure": "50 MPa"}, 40.5e-3),  # laws
    (PLATE, 40.5e-3),  # the top plate places its slaves
], ids=["paper", "inclined-held", "dimer", "thornton", "plate"])
def test_the_settles_residuals_and_hessian_are_those_of_the_dispatched_kernel_bit_for_bit(
        overrides, offset):
    """issue 25 item 4: the settle's residual through the force kernel's compiled entry
    (core.compiled_entry, no type resolution per call) and its coloured Hessian filled in
    one assignment are, float for float and signed zeros included, those of the kernel
    called through numba's dispatcher and filled colour by colour, at a load step short of
    full gravity (the part left off added back); the bead-guide search state and the laws'
    states left after them are the same too."""
    from granchain.models import dem

    scene = make_scene({**overrides, "solver.t_end": "3 ms"}, mass=28.2e-3, offset=offset)
    s = dem.setup(scene, "dem-fe")
    laws = dem.chain_laws_state(dem.chain_laws(scene))
    guides = dem.chain_laws_state(dem.guide_laws(scene, s.model.guides.guide_elems.shape[0]))
    flags = s.model.flags.copy()
    flags[FLAG_FRICTION] = 0
    x = dem.initial_state(s)
    x.striker[:] = (1e3 * s.geometry.top + 1.0, 0.0)
    entry = settle._Static(scene, s, x, flags, laws, guides)
    dispatched = settle._Static(scene, s, _copied(x), flags, _copied(laws), _copied(guides))
    for p in (entry, dispatched):
        p.frac = 0.5
    z = entry.z()
    z[1:2 * entry.n:2] -= 1e-6 * np.arange(1, entry.n + 1)  # every bead pressed
    r = entry.force(z)
    assert r.tobytes() == _dispatched_force(dispatched, z).tobytes()
    h, colours = entry.hessian(z, r)
    looped = _looped_hessian(dispatched, z, r)
    assert colours > 5 and entry.evaluations == 1 + colours
    assert all(getattr(h, k).tobytes() == getattr(looped, k).tobytes()
               for k in ("data", "indices", "indptr"))
    for mine, theirs in ((entry.x, dispatched.x), (entry.laws, dispatched.laws),
                         (entry.guide_laws, dispatched.guide_laws)):
        if mine is not None:
            assert all(a.tobytes() == b.tobytes() for a, b in zip(mine, theirs, strict=True))


def test_the_3d_settles_residuals_are_those_of_the_dispatched_kernel_bit_for_bit():
    """issue 25 item 4: the 3-D holder's static residual through the force kernel's compiled
    entry, and its coloured Hessian filled in one assignment, are float for float those of
    ``dem3d_forces`` called through numba's dispatcher (two tubes a side, every bead
    pressed, half of gravity on)."""
    from granchain.core.dem3d import dem3d_forces
    from granchain.models import dem3d_setup

    scene = make_scene({"guides.tubes_per_side": 2, "guides.tube_angle": "45 deg",
                        "solver.t_end": "3 ms"}, mass=28.2e-3, offset=40.5e-3)
    s = dem3d_setup.holder_setup(scene)
    x = dem3d_setup.placed_state(scene, s)
    entry = dem3d_setup._Static3d(scene, s, x)
    dispatched = dem3d_setup._Static3d(scene, s, _copied(x))
    # the dispatcher instead of the compiled entry, for the same arguments
    dispatched._forces = lambda *args: dem3d_forces(*args)
    for p in (entry, dispatched):
        p.frac = 0.5
    z = entry.z()
    z[1:3 * entry.n:3] -= 1e-6 * np.arange(1, entry.n + 1)
    r = entry.force(z)
    assert r.tobytes() == dispatched.force(z).tobytes()
    h, _ = entry.hessian(z, r)
    d, _ = dispatched.hessian(z, r)
    assert all(getattr(h, k).tobytes() == getattr(d, k).tobytes()
               for k in ("data", "indices", "indptr"))
    assert all(a.tobytes() == b.tobytes() for a, b in zip(entry.x, dispatched.x, strict=True))
