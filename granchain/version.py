"""The installed granchain version, below every layer that records it (the store, the
report, the exports); the package root re-exports it as ``granchain.__version__``."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("granchain")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"
