"""The default settings are converged: halving dt moves no straight-chain result by 1e-3."""

from __future__ import annotations

from granchain.config import load_config
from granchain.sweep import execute
from tests.conftest import with_solver


def test_straight_sweep_defaults_are_converged_in_dt():
    cfg = load_config("configs/straight.yaml")
    worst = {"peak_force_N": 0.0, "energy_J": 0.0, "impulse_Ns": 0.0}
    for scene in cfg.scenes:
        base = execute(scene)
        half = execute(with_solver(scene, dt=0.5 * base.dt))
        assert base.status == half.status == "ok"
        for key in worst:
            change = abs(half.derived[key] / base.derived[key] - 1)
            worst[key] = max(worst[key], change)
    assert max(worst.values()) < 1e-3, worst

