"""benchmarks/dem_fe_minimal.py's minimal numba loop of dem-fe's equations (make
bench-peers): the baseline it times is the kernel's physics, not a cheaper model
(issue 25 item 5).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from benchmarks.dem_fe_minimal import check_model, paper_start, run_minimal
from granchain.core.dem2d import integrate_dem2d, mechanisms_of
from granchain.core.structs import (
    FLAG_RAYLEIGH,
    Dem2dVerletRun,
    dem2d_histories,
)


@pytest.mark.slow
def test_the_minimal_loop_is_the_kernels_step_bit_for_bit():
    """issue 25 item 5: on the paper's settled curved chain (40.5 mm, 113 g), 4000 Verlet
    steps of the minimal loop, with and without the kernel's skip of far-open bead-guide
    pairs, give dem-fe's kernel's sensor force bit for bit at every sample (the force is
    on: the wave has reached the sensor), and leave the beads' state the kernel's; a model
    with physics the loop leaves out (Rayleigh damping) is refused."""
    _scene, s, start, dt = paper_start()
    model = s.model
    check_model(model)
    n, every = 4000, 100
    x = copy.deepcopy(start)
    out = dem2d_histories(n // every + 1, n // 1000 + 1, s.monitor, start.pos.shape[0] + 1)
    integrate_dem2d(model, x, Dem2dVerletRun(dt, n, every, 1000, 1.0, 1e300), out, None, None,
                    None, mechanisms_of(model))
    kernel = out.contact_force[:, -1]
    assert kernel.max() > 10.0
    for skip in (False, True):
        _seconds, mine, y = run_minimal(model, start, dt, n, every, skip)
        np.testing.assert_array_equal(mine, kernel)
        np.testing.assert_array_equal(y.pos, x.pos)
        np.testing.assert_array_equal(y.guide_dof, x.guide_dof)
    damped = model._replace(flags=model.flags.copy())
    damped.flags[FLAG_RAYLEIGH] = 1
    with pytest.raises(ValueError, match="physics the minimal loop leaves out"):
        check_model(damped)
