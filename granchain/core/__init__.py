"""Unit-free numba kernels: arrays in, arrays out; no units, YAML, HDF5 or CLI here.

Every njit kernel of granchain lives in this package (tests/core/test_kernel_cache.py checks
it). numba's ``cache=True`` keys a cached kernel by its own file only, so a kernel whose
helper in another file changed would load stale machine code. Importing this package first
points numba's cache at a directory named after a hash of every source file here: any edit
to any kernel or helper recompiles them all, and an unchanged tree reuses its cache.

No kernel takes a numba fastmath flag that lets LLVM change a result ("contract",
"reassoc", ...) but those in ``FASTMATH_ALLOWED``: with such a flag what LLVM fuses can
depend on how the code was compiled, and dem3d-fe's floats did depend on whether its kernel
was compiled in that process or loaded from the cache (tests/core/test_kernel_cache.py;
docs/performance.md, "Reproducible floats: no FMA contraction"). A kernel that wants a fused
multiply-add writes it (core.fused.fma): the same rounding wherever it was compiled.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

CORE_DIR = Path(__file__).resolve().parent
# the fastmath flags a kernel may take: integrate_chain1d_ti's sample energies, a sum whose
# order only moves the energy record at 1e-16 (its forces are bit-identical without it)
FASTMATH_ALLOWED = {"chain1d.integrate_chain1d_ti": {"reassoc"}}
CACHE_PREFIX = "kernels-"


def kernel_source_hash() -> str:
    """sha256 (first 16 hex digits) over the relative path and bytes of every core source."""
    h = hashlib.sha256()
    for path in sorted(CORE_DIR.rglob("*.py")):
        h.update(path.relative_to(CORE_DIR).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


KERNEL_SOURCE_HASH = kernel_source_hash()


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(folder, os.W_OK)


def kernel_cache_dir() -> Path:
    """Where this tree's compiled kernels live: $GRANCHAIN_CACHE_DIR, else the package's
    own __pycache__ (stale siblings removed), else the user's cache directory."""
    name = CACHE_PREFIX + KERNEL_SOURCE_HASH
    if os.environ.get("GRANCHAIN_CACHE_DIR"):
        return Path(os.environ["GRANCHAIN_CACHE_DIR"]) / name
    in_tree = CORE_DIR / "__pycache__"
    if _writable(in_tree):
        target = in_tree / name
        if not target.exists():
            for old in in_tree.glob(CACHE_PREFIX + "*"):  # other trees' code: never loadable
                shutil.rmtree(old, ignore_errors=True)
        return target
    user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "granchain"
    return user / name


# numba reads CACHE_DIR when a kernel is decorated, so this must run before any kernel module
# is imported; every module of this package imports this one first. Through the environment,
# which numba reads when it loads and again before each compile, so that importing a pure
# module of this package (history_table.py, which the config reads) does not load numba;
# directly too where numba is loaded already.
os.environ["NUMBA_CACHE_DIR"] = str(kernel_cache_dir())
if "numba.core.config" in sys.modules:
    sys.modules["numba.core.config"].CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]


def cache_holds_kernels() -> bool:
    """Whether this tree's kernel cache holds any compiled kernel (numba's index files)."""
    folder = Path(os.environ["NUMBA_CACHE_DIR"])
    return folder.is_dir() and next(folder.rglob("*.nbi"), None) is not None


def prepared_marker(key: str) -> Path:
    """The empty file that says a sweep's workers put the kernels of ``key`` (a kernel
    variant, sweep.prepare_sweep_kernels) in this cache, on this machine, with this numba and
    Python: a warm sweep then skips its pre-pass. Where it lies (the cache emptied by hand,
    another CPU on a shared folder), each worker compiles at its first run, as without it."""
    import importlib.metadata
    import platform

    try:
        numba_version = importlib.metadata.version("numba")
    except importlib.metadata.PackageNotFoundError:
        numba_version = "?"
    text = "\0".join((key, numba_version, sys.version, platform.node(), platform.machine()))
    name = "prepared-" + hashlib.sha256(text.encode()).hexdigest()[:16]
    return Path(os.environ["NUMBA_CACHE_DIR"]) / name


class KernelsLoaded(Exception):  # noqa: N818 - a signal, not an error
    """What ``load_kernel`` raises inside ``only_load_kernels()``: the run's kernels are
    loaded (or compiled and cached) and the run stops there, before it integrates."""


_ONLY_LOAD: str | None = None  # None, "through" or "before" (only_load_kernels)


@contextlib.contextmanager
def only_load_kernels(before: bool = False) -> Iterator[None]:
    """Within it a run stops at its ``load_kernel`` (KernelsLoaded): what it compiled on
    its way (the settle's kernels, the integrator's) is in the cache, nothing is stepped
    (models.base.prepare_kernels). ``before``: it stops before that load, so that the
    integrator's kernel is left to another worker's compile."""
    global _ONLY_LOAD
    was, _ONLY_LOAD = _ONLY_LOAD, "before" if before else "through"
    try:
        yield
    finally:
        _ONLY_LOAD = was


def compile_for(kernel, *args) -> None:
    """Load ``kernel`` (an njit dispatcher) from the cache, or compile it, for the types of
    ``args``, without calling it."""
    from numba import typeof

    kernel.compile(tuple(typeof(arg) for arg in args))


def compiled_entry(kernel, *args):
    """``kernel``'s machine code for the types of ``args``, loaded or compiled as
    ``compile_for`` does, as a callable that takes arguments of exactly those types without
    numba's type resolution at each call (a struct's types are resolved anew every call:
    about 7 µs of a settle's 10 µs force evaluation). Only for arguments of those types."""
    from numba import typeof

    return kernel.compile(tuple(typeof(arg) for arg in args))


def load_kernel(kernel, *args) -> float:
    """Load ``kernel`` (an njit dispatcher) from the cache, or compile it, for the types of
    ``args``, the arguments it will be called with; returns the seconds that took (~0 once
    loaded), so that a run's clock can start after it. Inside ``only_load_kernels()`` it
    raises KernelsLoaded instead of returning (before the load, with ``before``)."""
    import time

    if _ONLY_LOAD == "before":
        raise KernelsLoaded
    start = time.perf_counter()
    compile_for(kernel, *args)
    if _ONLY_LOAD:
        raise KernelsLoaded
    return time.perf_counter() - start


def dispatchers() -> dict[str, Any]:
    """Every numba dispatcher of this package's imported modules, by "module.name" (the
    kernels and the helpers they call; a module not yet imported has none loaded)."""
    if "numba" not in sys.modules:
        return {}
    from numba.core.dispatcher import Dispatcher

    out = {}
    for name, module in list(sys.modules.items()):
        if name == __name__ or name.startswith(__name__ + "."):
            for attr, value in list(vars(module).items()):
                if isinstance(value, Dispatcher) and value.__module__ == name:
                    out[f"{name.removeprefix(__name__ + '.')}.{attr}"] = value
    return out


def loaded_signatures() -> set[tuple[str, str]]:
    """(dispatcher, argument types) of every kernel this process holds machine code for,
    loaded from the cache or compiled."""
    return {(name, str(sig)) for name, d in dispatchers().items() for sig in d.signatures}


def compiled_signatures() -> set[tuple[str, str]]:
    """(dispatcher, argument types) this process compiled because the cache lacked them
    (numba's cache misses): empty where every kernel it ran was loaded."""
    return {(name, str(sig)) for name, d in dispatchers().items()
            for sig in d.stats.cache_misses}
