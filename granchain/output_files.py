"""Every file granchain writes is written whole or not at all (docs/store.md, *Atomicity*).

A file is written under a temporary name beside it, fsynced and renamed over its name; a
folder of outputs (a report) is built as a temporary folder and renamed whole (into a folder
that exists: its files renamed in once all are written, ``replaced_folder``). A full disk,
Ctrl-C or a kill therefore leaves the earlier file (or none), never a part of a new one; a
failure removes the temporary. An OSError that names no file (a failed ``write`` or
``fsync``) is raised again naming the file being written, so the CLI's one line can say which.

HDF5 files (the store's journal files, shards and index; netCDF exports) are built in memory
and written with plain ``os.write``: libhdf5 never writes to the disk itself. A write that
fails inside libhdf5 (ENOSPC while it flushes a chunk as a dataset closes) leaves a dataset
half closed that the file's close then dereferences: a segmentation fault
(docs/reliability.md, issue 22 item 5). A failed ``os.write`` is a plain OSError.
"""

from __future__ import annotations

import contextlib
import errno
import itertools
import os
import shutil
import signal
import stat
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

# the signals deferred while a folder's files are renamed into place (Ctrl-C, SIGTERM, SIGHUP)
_DEFERRED = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}


def fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):  # not every file system lets a directory be fsynced
        fsync_file(path)


def temporary_name(dest: Path) -> Path:
    """Where ``dest`` is written first: beside it, hidden, its suffix kept (matplotlib takes
    a figure's format from it)."""
    return dest.with_name(f".{dest.stem}.tmp-{os.getpid()}{dest.suffix}")


def _renamable(dest: Path) -> bool:
    """False for a destination that is not a regular file (/dev/full, /dev/stdout, a FIFO):
    it is written in place, as asked; a rename would replace the device."""
    try:
        return stat.S_ISREG(dest.stat().st_mode)
    except FileNotFoundError:
        return True


def _names_a_file(exc: OSError) -> bool:
    """Python's OSError names its file in ``filename``; h5py's in its message."""
    return exc.filename is not None or "name = '" in str(exc)


def naming(exc: OSError, path: Path) -> OSError:
    """``exc`` made to name ``path`` when it names no file (a failed write, flush or
    fsync): the same exception, so that chained errors still show which came first."""
    if not _names_a_file(exc) and exc.errno is not None:
        exc.filename = str(path)
    return exc


@contextlib.contextmanager
def named(path: str | Path) -> Iterator[None]:
    """An OSError in the block that names no file names ``path`` (the file it writes: a
    figure, a table, in a folder ``replaced_folder`` builds)."""
    try:
        yield
    except OSError as exc:
        naming(exc, Path(path))
        raise


@contextlib.contextmanager
def replaced(dest: str | Path, tmp: Path | None = None) -> Iterator[Path]:
    """Yield the path to write ``dest``'s new content to (``tmp``, by default
    ``temporary_name(dest)``); when the block ends without an exception, fsync it and rename
    it over ``dest`` (then fsync the folder). On any exception, Ctrl-C included, the
    temporary is removed and ``dest`` is untouched. A non-regular ``dest`` is yielded
    itself."""
    dest = Path(dest)
    if not _renamable(dest):
        try:
            yield dest
        except OSError as exc:
            naming(exc, dest)
            raise
        return
    tmp = tmp or temporary_name(dest)
    try:
        yield tmp
        fsync_file(tmp)
        os.replace(tmp, dest)
        fsync_dir(dest.parent)
    except OSError as exc:
        if exc.filename is not None and Path(os.fsdecode(exc.filename)) == tmp:
            exc.filename, exc.filename2 = str(dest), None  # the file asked for, not its temporary
        naming(exc, dest)
        raise
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(dest: str | Path, data, tmp: Path | None = None) -> None:
    """``data`` (bytes, a memoryview) as the whole of ``dest``: ``replaced`` with plain
    ``os.write`` calls."""
    with replaced(dest, tmp) as path:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            view = memoryview(data).cast("B")
            while view:
                view = view[os.write(fd, view):]
        finally:
            os.close(fd)


@contextlib.contextmanager
def hdf5_image(name: str | Path) -> Iterator:
    """An h5py.File built in memory (HDF5's core driver, no backing store; ``name`` only
    labels it); when the block ends, ``image[0]`` of the yielded (file, image) holds the
    bytes a file written whole would hold. Memory: twice the file's size while its image is
    taken (HDF5's buffer and the image)."""
    import h5py

    # a name HDF5 never opens on disk, unique among the files open in this process
    f = h5py.File(f"{name}.in-memory-{os.getpid()}-{next(_IN_MEMORY)}", "w", driver="core",
                  backing_store=False)
    image: list = []
    try:
        yield f, image
        f.flush()
        image.append(f.id.get_file_image())
    finally:
        f.close()


@contextlib.contextmanager
def hdf5_file(dest: str | Path, tmp: Path | None = None) -> Iterator:
    """An h5py.File built in memory (``hdf5_image``) and written whole to ``dest`` when the
    block ends: the disk sees one ``write_bytes``, never a write by libhdf5."""
    with hdf5_image(dest) as (f, image):
        yield f
    write_bytes(dest, image[0], tmp)


_IN_MEMORY = itertools.count()


@contextlib.contextmanager
def folder(path: str | Path) -> Iterator[Path]:
    """``path`` made a folder (with its parents) for files written one by one as a long
    command goes (converge's figures); the folders it made are removed again, when empty,
    if the block fails: a failure before the first file leaves nothing."""
    path = Path(path)
    made = [p for p in (path, *path.parents) if not p.exists()]
    path.mkdir(parents=True, exist_ok=True)
    try:
        yield path
    except BaseException:
        for p in made:  # the deepest first
            with contextlib.suppress(OSError):
                p.rmdir()
        raise


def _stage(dest: Path) -> Path:
    return dest.with_name(f".{dest.name}.tmp-{os.getpid()}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's
    return True


def _remove_orphans(dest: Path) -> None:
    """The temporary folders of ``dest`` left by processes that were killed (SIGKILL, power
    loss): removed; one of a live process (another report into the same folder) is not."""
    prefix = f".{dest.name}.tmp-"
    with contextlib.suppress(OSError):
        for p in dest.parent.glob(f"{prefix}*"):
            pid = p.name[len(prefix):]
            if pid.isdigit() and p.is_dir() and not _alive(int(pid)):
                shutil.rmtree(p, ignore_errors=True)


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Ctrl-C, SIGTERM and SIGHUP held back until the block ends (then delivered)."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _DEFERRED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _in_dest(exc: OSError, stage: Path, dest: Path) -> OSError:
    """An OSError of building ``dest`` made to name what the user asked for: a file of the
    temporary folder as the file of ``dest`` it becomes; no file, or a folder above, as
    ``dest``."""
    name = exc.filename
    if exc.errno is None or (name is None and _names_a_file(exc)):
        return exc
    if name is not None:
        p = Path(os.fsdecode(name))
        if p == stage or stage in p.parents:
            name = dest / p.relative_to(stage)
        elif p in dest.parents:
            name = dest
        else:
            return exc
    exc.filename = str(name if name is not None else dest)
    exc.filename2 = None  # a failed rename into place: the file it was to become
    return exc


def refuse_replacing_inputs(option: str, out_dir: str | Path, names: Iterable[str],
                            inputs: dict[str, str | Path]) -> None:
    """A GranchainError in one line, before anything runs, when a file a command writes into
    ``out_dir`` (``names``) is one of its ``inputs`` (label: path): `calibrate
    DIR/calibrated.yaml data.csv -o DIR` replaced the config it was given with its result
    (and deleted it when it wrote none)."""
    from granchain.errors import GranchainError

    out = Path(out_dir).resolve()
    given = {label: Path(path).resolve() for label, path in inputs.items()}
    for name in names:
        for label, path in given.items():
            if path == out / name:
                raise GranchainError(
                    f"{option} {out_dir}: expected a folder whose outputs replace none of the "
                    f"inputs, got the folder of {label} {inputs[label]} (its {name} is one of "
                    "the outputs); give another folder")


@contextlib.contextmanager
def replaced_folder(dest: str | Path,
                    stale: Callable[[str], bool] = lambda name: False) -> Iterator[Path]:
    """Yield a temporary folder to write ``dest``'s files into; when the block ends without
    an exception, they become ``dest``'s. On any exception (a full disk, Ctrl-C) the
    temporary folder is removed and ``dest`` is untouched.

    A new (or empty) ``dest``: the folder is renamed whole. An existing ``dest`` keeps what
    is not written anew (a ``plot`` figure, a ``converge`` folder, a store): the new files
    are renamed over the old ones one by one, with Ctrl-C, SIGTERM and SIGHUP held back
    until that ends, and the earlier files for which ``stale(name)`` is true that were not
    written anew are removed (a figure an earlier report drew and this one cannot); only a
    kill or power loss among those renames can leave old and new files mixed.
    """
    dest = Path(dest)
    if dest.is_symlink():
        dest = dest.resolve()  # the folder it names is written, the link stays a link
    stage = _stage(dest)
    try:
        if dest.exists() and not dest.is_dir():
            raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(dest))
        if stage.exists():
            shutil.rmtree(stage)  # left by a killed process with this pid
        _remove_orphans(dest)
        dest.parent.mkdir(parents=True, exist_ok=True)
        stage.mkdir()
        yield stage
        for p in stage.iterdir():
            if p.is_file():
                fsync_file(p)
        with _signals_deferred():
            if not dest.exists() or not any(dest.iterdir()):
                os.replace(stage, dest)  # whole: a rename over an empty folder is allowed
            else:
                new = {p.name for p in stage.iterdir()}
                for name in sorted(new):
                    os.replace(stage / name, dest / name)
                for p in dest.iterdir():
                    if p.name not in new and stale(p.name) and p.is_file():
                        p.unlink()
            fsync_dir(dest)
            fsync_dir(dest.parent)
    except OSError as exc:
        _in_dest(exc, stage, dest)
        raise
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)
