"""Static settle under gravity on soft guides (models.dem.settle / relax).

The curved chain (offset 40.5 mm) in FE guides: the paper's PTFE (0.46 GPa) and softer
guides down to just above the fold at ~177 MPa (docs/model.md, "Settling under gravity")
settle to a static state; below it settle fails cleanly, saying why.
"""

import numpy as np
import pytest

from granchain.core.dem2d import SLOW_COLUMNS, integrate_dem2d
from granchain.models import dem
from granchain.models.base import SimulationError
from tests.conftest import make_scene


def _settled(modulus):
    scene = make_scene({"solver.t_end": "3 ms", "materials.ptfe.youngs_modulus": modulus},
                       mass=0.0282, offset=0.0405)
    s = dem.setup(scene, "dem-fe")
    x = dem._State(s, scene.beads.count)
    diag = dem.settle(scene, s, x)
    return scene, s, x, diag


def _drift(scene, s, x, t=2e-3):
    """Max bead speed over a short run from the settled state (friction on, striker away)."""
    a = s.arrays
    x.st[:] = (1e3 * s.geometry.top + 1.0, 0.0)
    dt = dem.stable_dt(scene, s)
    n = int(t / dt)
    out_fast = np.zeros((1, 2))
    out_slow = np.zeros((2, len(SLOW_COLUMNS)))
    status, *_ = integrate_dem2d(
        x.pos, x.vel, x.omg, x.st, x.u, x.gv, a["radius"], a["mass"], a["inertia"],
        a["striker_mass"], a["gravity"], a["cc"], a["gp"], a["elem_nodes"], a["elem"], a["ke"],
        a["guide_elems"], x.bg_elem, x.bg_state, x.tan_bb, x.tan_bg, s.flags, a["ray"],
        a["mdiag"], a["me"], a["minv_diag"], a["mchol"], s.monitor, dt, n, n, n, 1.0, 1e300,
        out_fast, out_slow)
    assert status == 0
    return float(np.abs(x.vel).max())


@pytest.mark.parametrize("modulus", ["460 MPa", "250 MPa", "180 MPa"])
def test_soft_guides_settle_to_a_static_state(modulus):
    scene, s, x, diag = _settled(modulus)
    assert diag["settle_residual"] < dem.STATIC_ACCEPT
    start = x.pos.copy()
    assert _drift(scene, s, x) < 1e-4  # m/s: the beads stay put
    assert np.abs(x.pos - start).max() < 1e-7


def test_paper_guides_keep_their_static_state():
    # the state the sudden-gravity relaxation gave before the load ramp (same branch)
    _scene, s, x, _diag = _settled("460 MPa")
    assert np.abs(x.u[1::3]).max() == pytest.approx(1.5317e-3, rel=2e-3)
    assert (x.pos - s.geometry.beads)[:, 0].max() == pytest.approx(1.554e-3, rel=5e-3)


@pytest.mark.parametrize("modulus", ["150 MPa", "46 MPa"])
def test_below_the_fold_settle_fails_cleanly(modulus):
    with pytest.raises(SimulationError, match="buckles sideways") as err:
        _settled(modulus)
    msg = str(err.value)
    assert "\n" not in msg and "solver.settle: false" in msg and "stiffer guides" in msg
