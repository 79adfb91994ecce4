"""granchain: impacts on chains of spheres in straight and curved elastic guides."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("granchain")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"


def open_store(path):
    """Open a results store read-only: ``.summary`` (pandas) and ``.run(run_id)`` arrays."""
    from granchain.store import open_store as _open

    return _open(path)


__all__ = ["__version__", "open_store"]
