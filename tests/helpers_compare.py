"""Small chain1d stores for the compare, plot and netCDF tests (issue 16 item 5): the smoke
config's straight chain, a few strikers, 3 ms of simulated time (about 0.01 s a run)."""

from __future__ import annotations

from pathlib import Path

from granchain.config import load_config
from granchain.executors import SerialExecutor
from granchain.sweep import run_sweep

SMOKE = "configs/smoke.yaml"
SHORT = "solver.t_end=3 ms"


def chain1d_store(path: Path, masses: str, *overrides: str, t_end: str = SHORT) -> Path:
    """Sweep the smoke config's straight chain with striker.masses=``masses`` (YAML list
    text) and ``overrides`` into ``path`` (appending when it exists)."""
    config = load_config(SMOKE, [f"striker.masses={masses}", t_end, *overrides])
    run_sweep(config, path, SerialExecutor())
    return path
