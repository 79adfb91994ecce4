"""The side-by-side run of benchmarks/lammps_peers.py (make bench-peers): the paper's
straight chain as both sides hold it, the LAMMPS outputs it times, and, where .venv-lammps
exists (CI has none), the two histories at equal dt (issue 25 item 5).
"""

from __future__ import annotations

import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest

from benchmarks.lammps_chain import LEVEL, history_difference, lammps_input, run_lammps
from benchmarks.lammps_peers import HISTORY_TOLERANCE, LONG_FACTOR, ROOT, long_scene, peer_scene
from granchain.assembly import LAW_TSUJI, assemble
from granchain.models.base import simulate

LMP = ROOT / ".venv-lammps" / "bin" / "lmp"


def test_the_peer_chain_is_the_papers_straight_chain_undamped_at_g_0():
    """issue 25 item 5: configs/paper.yaml's straight chain, 21 beads of 9.53 mm and 28.2 g
    on the flat sensor, a flat 113 g striker at the paper's v0 = sqrt(2 g h) (g = 9.81,
    h = 1 cm) given as a speed, g = 0, no settle, no damping on any contact, velocity
    Verlet at a 1 MHz sample rate; the long timing run is the same chain LONG_FACTOR times
    as long at the same dt and stride."""
    scene = peer_scene("113 g")
    x = assemble(scene)
    assert x.count == 21 and scene.is_straight
    np.testing.assert_array_equal(x.radius[1:], 9.53e-3)
    np.testing.assert_array_equal(x.mass[1:], 28.2e-3)
    assert x.mass[0] == 0.113 and scene.striker.shape == "flat"
    assert scene.striker.impact_velocity == math.sqrt(2 * 9.81 * 0.01)
    assert scene.gravity == 0.0 and not scene.solver.settle
    assert not x.params[x.chain, LAW_TSUJI].any()
    assert scene.solver.integrator == "verlet" and scene.solver.sample_rate == 1e6
    plan = LEVEL.plan(scene)
    long_plan = LEVEL.plan(long_scene("113 g"))
    assert long_plan.dt == plan.dt and long_plan.strides == plan.strides
    assert long_plan.steps == LONG_FACTOR * plan.steps


def test_the_timed_lammps_outputs():
    """issue 25 item 5: at the sample stride, ``print`` writes the compared forces by fix
    print, ``dump`` every atom's id and z-force by dump custom (no fix print), ``none``
    neither; the run length is the one asked; an unknown output is refused."""
    scene = peer_scene("113 g")
    stride = LEVEL.plan(scene).strides["t"]
    printed = lammps_input(scene, "o.txt")
    dumped = lammps_input(scene, "o.txt", output="dump", steps=7)
    silent = lammps_input(scene, "o.txt", output="none")
    assert f"fix out all print {stride} " in printed and "dump" not in printed
    assert f"dump out all custom {stride} o.txt id fz\n" in dumped
    assert "fix out" not in dumped and re.search(r"^run 7$", dumped, re.M)
    assert "fix out" not in silent and "dump" not in silent
    with pytest.raises(ValueError, match="output 'xyz'"):
        lammps_input(scene, "o.txt", output="xyz")


@pytest.mark.skipif(not LMP.exists(), reason="no .venv-lammps (make bench-lammps builds it)")
def test_the_peer_histories_agree_at_equal_dt():
    """issue 25 item 5: on the paper's straight chain, pure Hertz at equal dt, every
    contact's force history of LAMMPS (rebuilt from its per-atom z-forces) is granchain's
    chain1d's within 1e-6 of that contact's peak (measured: 4.1e-10), and LAMMPS's wall
    force is granchain's sensor force within 1e-9 of its peak (measured: 1.7e-10)."""
    scene = peer_scene("113 g")
    h = simulate(scene, LEVEL).histories
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "forces.txt"
        lammps = run_lammps(str(LMP), lammps_input(scene, str(out)), out)
    assert history_difference(h["contact_forces"], lammps.contact_forces).max() < (
        HISTORY_TOLERANCE)
    force = h["sensor_force"]
    assert np.abs(lammps.wall_force - force).max() < 1e-9 * force.max()
