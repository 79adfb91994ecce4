"""One run's time histories as CSV (``granchain export``): every value a stored sample."""

from __future__ import annotations

import contextlib
import csv
from pathlib import Path

import numpy as np

from granchain import output_files
from granchain.errors import GranchainError
from granchain.report.data import one_line
from granchain.store import DEFAULT_TIME_BASE, Store


def export_csv(store_path: str | Path, run_id: str, path: str | Path) -> list[Path]:
    """Write one run's time histories as CSV; returns the files written.

    ``path`` gets the histories sampled on ``t`` (the fast base: sensor and striker force,
    energies ...): a column ``t [s]``, then one column per history, headed ``name [unit]``;
    a 2-D history (e.g. contact_forces, one column per contact) gives ``name[j] [unit]``.
    A history on another time base (the guide's slower ``t_guide``) goes, with its base, to
    a second file beside it, ``<stem>.<base>.csv``: no interpolation, so every exported value
    is a stored sample. Values are written in the shortest form that reads back to the same
    float (``repr``): bit for bit, and 0.1 as ``0.1``.
    """
    run = Store(store_path).run(run_id)
    path = Path(path)
    if DEFAULT_TIME_BASE not in run.arrays:
        why = f" (status {run.status}: {one_line(run.attrs.get('error', ''))})" \
            if run.status != "ok" else ""
        raise _export_error(store_path, run_id, "stores no time histories" + why)
    time_sets = {DEFAULT_TIME_BASE} | {b for b in run.time_bases.values() if b}
    bases: dict[str, list[str]] = {}
    for name in run.arrays:
        if name not in time_sets:
            bases.setdefault(run.time_base(name), []).append(name)
    tables: list[tuple[Path, dict[str, np.ndarray]]] = []
    first = ("sensor_force", "striker_force")
    for base in [DEFAULT_TIME_BASE, *sorted(b for b in bases if b != DEFAULT_TIME_BASE)]:
        if base not in run.arrays:
            continue
        t = run.arrays[base]
        columns = {f"{base} [{run.units.get(base) or 's'}]": t}
        names = sorted(bases.get(base, []), key=lambda n: (first.index(n) if n in first
                                                            else len(first), n))
        for name in names:
            arr = np.asarray(run.arrays[name])
            if arr.shape[:1] != t.shape:
                continue  # not a history on this base (e.g. a stored constant)
            unit = run.units.get(name, "")
            if arr.ndim == 1:
                columns[f"{name} [{unit}]"] = arr
            else:
                flat = arr.reshape(len(t), -1)
                for j in range(flat.shape[1]):
                    columns[f"{name}[{j}] [{unit}]"] = flat[:, j]
        target = path if base == DEFAULT_TIME_BASE else path.with_name(f"{path.stem}.{base}.csv")
        tables.append((target, columns))
    # each file under a temporary name, all renamed once all are written (a full disk or
    # Ctrl-C leaves neither: output_files); the folder only once the run has read in full
    path.parent.mkdir(parents=True, exist_ok=True)
    with contextlib.ExitStack() as stack:
        for target, columns in tables:
            write_exact_csv(stack.enter_context(output_files.replaced(target)), columns)
    return [target for target, _ in tables]


def write_exact_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Columns of equal length as CSV, each float as ``repr`` writes it (the shortest text
    that reads back to the same float; nan, inf and -inf as such)."""
    values = [np.asarray(v).tolist() for v in columns.values()]  # Python floats and ints
    with output_files.named(path), open(path, "w", newline="", encoding="utf-8") as fh:
        out = csv.writer(fh)
        out.writerow(columns)
        out.writerows(zip(*values, strict=True))


def _export_error(store_path, run_id: str, what: str) -> GranchainError:
    return GranchainError(f"{store_path}: run {run_id} {what}")
