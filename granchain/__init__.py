"""granchain: impacts on chains of spheres in straight and curved elastic guides.

From Python (docs/python.md): ``simulate`` one scene into an xarray Dataset, ``run_sweep``
a config into a store, ``open_store`` to read one. Each imports what it needs when called:
``import granchain`` stays cheap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from granchain.version import __version__

if TYPE_CHECKING:
    from pathlib import Path

    import xarray as xr

    from granchain.api import ConfigLike, Overrides
    from granchain.store import Store


def open_store(path: str | Path) -> Store:
    """Open a results store read-only: ``.summary`` (pandas) and ``.run(run_id)`` arrays."""
    from granchain.store import open_store as _open

    return _open(path)


def simulate(config: ConfigLike, set: Overrides = None, offset: float | str | None = None,
             mass: float | str | None = None, replica: int | None = None,
             sample: int | None = None) -> xr.Dataset:
    """Run one scene of ``config`` in this process: an xarray Dataset of its histories, with
    units, and its derived values as attributes (granchain.api.simulate)."""
    from granchain.api import simulate as _simulate

    return _simulate(config, set=set, offset=offset, mass=mass, replica=replica,
                     sample=sample)


def run_sweep(config: ConfigLike, store: str | Path | None = None, set: Overrides = None,
              workers: int | None = 1, executor: str = "pool", retry_failed: bool = False,
              progress: bool = False) -> Store:
    """What ``granchain sweep`` does, from Python; returns the store, open for reading
    (granchain.api.run_sweep)."""
    from granchain.api import run_sweep as _run_sweep

    return _run_sweep(config, store=store, set=set, workers=workers, executor=executor,
                      retry_failed=retry_failed, progress=progress)


__all__ = ["__version__", "open_store", "run_sweep", "simulate"]
