"""granchain: impacts on chains of spheres in straight and curved elastic guides.

From Python (docs/python.md): ``simulate`` one scene into an xarray Dataset, ``run_sweep``
a config into a store, ``open_store`` to read one.
"""

from granchain.version import __version__


def open_store(path):
    """Open a results store read-only: ``.summary`` (pandas) and ``.run(run_id)`` arrays."""
    from granchain.store import open_store as _open

    return _open(path)


def simulate(config, set=None, offset=None, mass=None, replica=None, sample=None):
    """Run one scene of ``config`` in this process: an xarray Dataset of its histories, with
    units, and its derived values as attributes (granchain.api.simulate)."""
    from granchain.api import simulate as _simulate

    return _simulate(config, set=set, offset=offset, mass=mass, replica=replica,
                     sample=sample)


def run_sweep(config, store=None, set=None, workers=1, executor="pool", retry_failed=False,
              progress=False):
    """What ``granchain sweep`` does, from Python; returns the store, open for reading
    (granchain.api.run_sweep)."""
    from granchain.api import run_sweep as _run_sweep

    return _run_sweep(config, store=store, set=set, workers=workers, executor=executor,
                      retry_failed=retry_failed, progress=progress)


__all__ = ["__version__", "open_store", "run_sweep", "simulate"]
