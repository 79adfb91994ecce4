"""granchain: impacts on chains of spheres in straight and curved elastic guides."""

from granchain.version import __version__


def open_store(path):
    """Open a results store read-only: ``.summary`` (pandas) and ``.run(run_id)`` arrays."""
    from granchain.store import open_store as _open

    return _open(path)


__all__ = ["__version__", "open_store"]
