"""The HDF5 results store: layout, atomic per-run writes, resume, and the read API.

Layout (``LAYOUT_VERSION`` 1; docs/store.md is the full reference)::

    /                       attrs: layout, layout_version, granchain_version, created
    /runs/<run_id>/         one group per run; run_id = Scene.run_id (hash of the scene)
        attrs               scene (JSON, SI), config (JSON of the source config), model,
                            status (ok | failed), error, offset_m, striker_mass_kg,
                            match_key, granchain_version, numpy_version, numba_version,
                            h5py_version, dt_s, n_steps, wall_time_s, written_at, and every
                            derived value of analysis.derive (peak_force_N, ...)
        <history>           datasets (t, sensor_force, ...); attrs units, time_base
    /summary                one row per run (compound dataset), rebuilt from /runs on demand

Atomicity: a run is written into ``/runs/.partial-<run_id>``, flushed, then renamed to
``/runs/<run_id>`` (one link operation) and the file is closed. A writer killed mid-run
leaves at most a ``.partial-`` group, which readers ignore and the next writer removes.
Only the driver writes, one run at a time, holding an exclusive lock file beside the store.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granchain import __version__
from granchain.errors import GranchainError

LAYOUT = "granchain-store"
LAYOUT_VERSION = 1
PARTIAL = ".partial-"

SUMMARY_FIELDS: tuple[tuple[str, str], ...] = (
    ("run_id", "S16"),
    ("offset_m", "f8"),
    ("striker_mass_kg", "f8"),
    ("model", "S8"),
    ("status", "S8"),
    ("peak_force_N", "f8"),
    ("arrival_s", "f8"),
    ("impulse_Ns", "f8"),
    ("energy_J", "f8"),
    ("max_deflection_m", "f8"),
    ("energy_error_rel", "f8"),
    ("dt_s", "f8"),
    ("n_steps", "i8"),
    ("wall_time_s", "f8"),
    ("match_key", "S16"),
)


class StoreError(GranchainError):
    """A store that cannot be opened, is locked, or is not a granchain store."""


def _versions() -> dict[str, str]:
    import h5py
    import numba

    return {"granchain_version": __version__, "numpy_version": np.__version__,
            "numba_version": numba.__version__, "h5py_version": h5py.__version__}


def _open_h5(path: Path, mode: str, wait: float = 10.0):
    """Open with h5py; while another process holds the file (HDF5 file locks), retry."""
    import h5py

    deadline = time.monotonic() + wait
    while True:
        try:
            return h5py.File(path, mode)
        except (OSError, ValueError) as exc:
            text = str(exc)
            if "lock" in text.lower() and time.monotonic() < deadline:
                time.sleep(0.05)
                continue
            msg = text.split("(")[0].strip() or type(exc).__name__
            raise StoreError(f"{path}: cannot open as an HDF5 store ({msg})") from None


def _check_layout(path: Path, f) -> None:
    layout = f.attrs.get("layout")
    if layout is None and len(f.keys()) == 0:
        return
    if layout != LAYOUT:
        raise StoreError(f"{path}: not a granchain store (no '{LAYOUT}' layout attribute)")
    version = int(f.attrs.get("layout_version", -1))
    if version != LAYOUT_VERSION:
        raise StoreError(f"{path}: store layout version {version}, this granchain reads "
                         f"version {LAYOUT_VERSION}")


def _attr(value):
    """h5py attribute values back to plain Python."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


@dataclass
class StoredRun:
    run_id: str
    attrs: dict
    arrays: dict[str, np.ndarray]
    units: dict[str, str]
    time_bases: dict[str, str]

    @property
    def scene(self) -> dict:
        return json.loads(self.attrs["scene"])

    @property
    def status(self) -> str:
        return self.attrs["status"]


class Store:
    """Read access to a store. Opens the file only for the duration of each call."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise StoreError(f"{self.path}: store not found")
        with self._h5() as f:
            _check_layout(self.path, f)

    @contextlib.contextmanager
    def _h5(self) -> Iterator:
        f = _open_h5(self.path, "r")
        try:
            yield f
        finally:
            f.close()

    def run_ids(self) -> list[str]:
        with self._h5() as f:
            return _complete_runs(f)

    @property
    def summary(self):
        """One row per complete run, from the run attributes (the authoritative copy)."""
        import pandas as pd

        rows = []
        with self._h5() as f:
            for rid in _complete_runs(f):
                a = f["runs"][rid].attrs
                rows.append({name: _attr(a.get(name, _missing(kind)))
                             for name, kind in SUMMARY_FIELDS if name != "run_id"}
                            | {"run_id": rid})
        cols = [name for name, _ in SUMMARY_FIELDS]
        return pd.DataFrame(rows, columns=cols)

    def run(self, run_id: str) -> StoredRun:
        with self._h5() as f:
            if "runs" not in f or run_id not in f["runs"]:
                raise StoreError(f"{self.path}: no run {run_id!r} in this store")
            g = f["runs"][run_id]
            arrays = {k: g[k][()] for k in g}
            units = {k: _attr(g[k].attrs.get("units", "")) for k in g}
            bases = {k: _attr(g[k].attrs.get("time_base", "")) for k in g}
            attrs = {k: _attr(v) for k, v in g.attrs.items()}
        return StoredRun(run_id, attrs, arrays, units, bases)

    def attrs(self) -> dict:
        with self._h5() as f:
            return {k: _attr(v) for k, v in f.attrs.items()}


def _missing(kind: str):
    return "" if kind.startswith("S") else (0 if kind.startswith("i") else math.nan)


def _complete_runs(f) -> list[str]:
    if "runs" not in f:
        return []
    return sorted(k for k in f["runs"] if not k.startswith(PARTIAL))


def open_store(path: str | Path) -> Store:
    return Store(path)


class StoreWriter:
    """The single writer of a store (the sweep driver). Use as a context manager."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._lock_fd: int | None = None

    def __enter__(self) -> StoreWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock_path = self.path.with_name(self.path.name + ".lock")
        fd = os.open(lock_path, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StoreError(f"{self.path}: another sweep is writing this store") from None
        self._lock_fd = fd
        with _open_h5(self.path, "a") as f:
            _check_layout(self.path, f)
            if "layout" not in f.attrs:
                f.attrs["layout"] = LAYOUT
                f.attrs["layout_version"] = LAYOUT_VERSION
                f.attrs["granchain_version"] = __version__
                f.attrs["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
            runs = f.require_group("runs")
            for name in [k for k in runs if k.startswith(PARTIAL)]:
                del runs[name]  # left by a writer that was killed mid-run
        return self

    def __exit__(self, *exc) -> None:
        if self._lock_fd is not None:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = None

    def statuses(self) -> dict[str, str]:
        with _open_h5(self.path, "r") as f:
            return {rid: _attr(f["runs"][rid].attrs.get("status", "")) for rid in
                    _complete_runs(f)}

    def write(self, result, scene_json: str, config_json: str, scene_meta: dict) -> None:
        """Write one run atomically (replacing a stored failed run of the same id)."""
        with _open_h5(self.path, "a") as f:
            runs = f["runs"]
            tmp = PARTIAL + result.run_id
            if tmp in runs:
                del runs[tmp]
            g = runs.create_group(tmp)
            for name, arr in result.histories.items():
                arr = np.asarray(arr)
                kw = {"compression": "gzip", "compression_opts": 4, "shuffle": True} \
                    if arr.size > 1024 else {}
                d = g.create_dataset(name, data=arr, **kw)
                d.attrs["units"] = result.units.get(name, "")
                if name in result.time_bases:
                    d.attrs["time_base"] = result.time_bases[name]
            attrs = {
                "scene": scene_json, "config": config_json, "model": result.model,
                "status": result.status, "error": result.error, "dt_s": result.dt,
                "n_steps": int(result.n_steps), "wall_time_s": float(result.wall_time),
                "written_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                **scene_meta, **_versions(),
            }
            attrs.update({k: v for k, v in result.derived.items()})
            attrs.update({f"meta_{k}": v for k, v in result.meta.items()})
            for k, v in attrs.items():
                g.attrs[k] = v
            f.flush()
            if result.run_id in runs:
                del runs[result.run_id]
            runs.move(tmp, result.run_id)
            _append_summary(f, result.run_id)
            f.flush()


def _append_summary(f, run_id: str) -> None:
    """Add or replace this run's row in /summary (a convenience copy of the run attrs)."""
    dtype = np.dtype(list(SUMMARY_FIELDS))
    a = f["runs"][run_id].attrs
    row = np.zeros(1, dtype=dtype)
    for name, kind in SUMMARY_FIELDS:
        value = run_id if name == "run_id" else _attr(a.get(name, _missing(kind)))
        row[name] = value.encode() if kind.startswith("S") else value
    if "summary" not in f:
        f.create_dataset("summary", data=row, maxshape=(None,), chunks=True)
        return
    table = f["summary"]
    ids = table["run_id"]
    hit = np.flatnonzero(ids == run_id.encode())
    if hit.size:
        table[int(hit[0])] = row[0]
    else:
        table.resize((table.shape[0] + 1,))
        table[-1] = row[0]
