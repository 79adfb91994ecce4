"""benchmarks/step_flops.py's count of a dem-fe step: it executes the kernel's own source,
computes the compiled kernel's numbers bit for bit, and its counts are the hand counts
(issue 25 item 6).
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from benchmarks.profile_dem_step import mid_impact
from benchmarks.step_flops import flops, forces_counted, hertz_normal_counted, pair_counts
from granchain.core.contact import hertz_normal
from granchain.core.dem2d import dem2d_forces, dem2d_work, mechanisms_of
from granchain.core.structs import (
    BEAD_RADIUS,
    CAP_DISPLACEMENT,
    SEARCH_REVISIT,
    SEARCH_TRAVEL,
    Dem2dVelocities,
)


@pytest.fixture(scope="module")
def paper_mid_impact():
    """The paper scene (40.5 mm, 28.2 g, dem-fe) at 0.5 ms, as profile_dem_step times it."""
    _scene, s, x, p = mid_impact("dem-fe", 40.5e-3, 28.2e-3, 0.5e-3)
    return s.model, x, p.dt


def _copy(state):
    return type(state)(*(np.array(a, copy=True) for a in state))


@pytest.mark.slow
def test_the_counted_forces_are_the_kernels_bit_for_bit(paper_mid_impact):
    """issue 25 item 6: dem2d_forces run by the counter (its Python source, counting
    floats and arrays) on the paper's mid-impact state gives the compiled kernel's bead and
    guide forces, torques, contact forces and search state bit for bit; the pairs it
    searched are those the kernel's state says were looked at (travel >= revisit before the
    call), those it closed those marked in contact after it (revisit -1), and its closed
    pair contacts those with a positive overlap."""
    model, x, dt = paper_mid_impact
    fs, work, after, tally = forces_counted(model, x, dt)
    y = _copy(x)
    w = dem2d_work(y.pos.shape[0], y.guide_dof.shape[0], model.guides)
    fs_kernel = dem2d_forces(model, y, Dem2dVelocities(y.vel, y.spin, y.guide_vel), dt, w,
                             None, None, mechanisms_of(model))
    assert fs == fs_kernel
    for name in ("bead_force", "bead_torque", "guide_force", "normal_force",
                 "tangential_force"):
        np.testing.assert_array_equal(getattr(work, name), getattr(w, name), err_msg=name)
    for name in ("guide_search", "guide_element", "tan_pairs", "tan_guides"):
        np.testing.assert_array_equal(getattr(after, name), getattr(y, name), err_msg=name)
    pc = pair_counts(tally)
    nb = x.pos.shape[0]
    nk = nb * model.guides.guide_elems.shape[0]
    travel = y.guide_search[nk, SEARCH_TRAVEL]
    searched = int(np.sum(x.guide_search[:nk, SEARCH_REVISIT] <= travel))
    closed = int(np.sum(y.guide_search[:nk, SEARCH_REVISIT] == -1.0))
    assert 0 < closed <= searched < nk
    assert (pc["searched"], pc["closed_guide"]) == (searched, closed)
    r = model.bodies.beads[:, BEAD_RADIUS]
    gaps = [r[0] - (x.striker[0] - x.pos[0, 1])]
    gaps += [r[c - 1] + r[c] - math.hypot(*(x.pos[c - 1] - x.pos[c])) for c in range(1, nb)]
    gaps += [r[-1] - (x.pos[-1, 1] - x.sensor_cap[CAP_DISPLACEMENT])]
    assert pc["hertz"] == closed + sum(g > 0.0 for g in gaps)
    assert pc["newton"] >= searched  # at least one Newton iteration a search


def test_hertz_normal_is_its_hand_count():
    """issue 25 item 6: one Hertz-Tsuji normal force, f = A d sqrt(d) + gamma sqrt(sqrt(d))
    d' clipped at 0, counts 2 square roots, 4 multiplies, 1 add and 1 comparison (no
    division), and gives the compiled function's value bit for bit."""
    args = (3.1e-6, -0.27, 2.3e9, 41.0)
    f, fel, ops = hertz_normal_counted(*args)
    assert (f, fel) == hertz_normal(*args)
    assert ops == Counter(sqrt=2, mul=4, add=1, other=1)
    assert flops(ops) == 7


@pytest.mark.slow
def test_beam_internal_force_is_its_hand_count(paper_mid_impact):
    """issue 25 item 6: K u element by element as beam.internal_force writes it costs, per
    element, 33 multiplies and 22 adds (to local axes 8 + 4, axial 1 + 1, bending 16 + 7,
    back to nodal axes 8 + 4, subtracted 6) and 2 negations. The step's
    beam.internal_force_lanes does the same for each of the paper's 120 elements, and the
    8 padding lanes of its last block of 16 all but the 6 subtractions (their loads are
    never subtracted)."""
    model, x, dt = paper_mid_impact
    _fs, _work, _after, tally = forces_counted(model, x, dt)
    n = model.guides.elem_nodes.shape[0]
    assert n == 120
    pad = 128 - n
    assert tally["ops"]["internal_force_lanes"] == Counter(
        mul=33 * (n + pad), add=22 * n + 16 * pad, other=2 * (n + pad))
