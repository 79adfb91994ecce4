"""A store as xarray Datasets (``store_datasets``) and as one netCDF file
(``granchain export STORE --netcdf FILE``). xarray is a core dependency; the file needs
h5netcdf too, the optional extra: pip install granchain[xarray].

* ``summary``: ``Store.summary`` over the study's axes. Dimensions ``offset_m``,
  ``striker_mass_kg``, every matrix axis key (the runs' ``axes`` attribute, named by the
  dotted key), ``replica`` when a run is a replica and ``sample`` when a run is an ensemble
  sample; every other column of the summary is a variable on them, with its SI unit in
  ``attrs["units"]`` (quantities also ``long_name``). A cell no run fills is NaN (text "",
  and integer columns become float64 with NaN). Runs that are not points of one grid (two
  runs at one point, e.g. two parameter variants in one store; an axis a run lacks; a grid
  more than GRID_SPARSENESS times larger than the runs, e.g. ``matrix_zip:``) give a
  Dataset over ``run`` instead (its coordinate: the run ids), the axes as coordinates
  along it.
  ``attrs["layout"]`` says which: "grid" or "run".
* ``histories[base]``: one Dataset per time base (``t``, ``t_guide`` ...), dimensions
  ``run`` (its coordinate: the run ids; ``offset_m``, ``striker_mass_kg``, ``replica`` and
  ``sample`` along it) and ``<base>_index``; the time base itself and every history on it
  as float64, each run padded with NaN to the longest run; ``<base>_length`` the number of
  samples each run stores. A 2-D history (contact_forces) gets a dimension ``<name>_j``.
* ``extrema``: the per-run arrays on no time base (the step extrema, max_overlap) over
  ``run`` and ``<name>_j``, NaN-padded.

The netCDF file holds them as groups: ``/summary``, ``/histories/<base>``, ``/extrema``; the
root's attributes name the store and list the time bases (``time_bases``, JSON).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from granchain import output_files
from granchain.errors import GranchainError
from granchain.quantities import QUANTITIES
from granchain.version import __version__

if TYPE_CHECKING:
    import xarray as xr

    from granchain.store import Store

EXTRA = "pip install granchain[xarray]"
GRID_SPARSENESS = 4  # a grid of more cells than this many times the runs: a run dimension
POINT = ("offset_m", "striker_mass_kg")
RUN_COORDS = ("offset_m", "striker_mass_kg", "replica", "sample")
TEXT_FILL = ""
MEANING = {q.name: q.meaning for q in QUANTITIES}


def require_xarray():
    """xarray (and h5netcdf), or a one-line error saying how to install them."""
    try:
        import h5netcdf  # noqa: F401 - the netCDF engine: checked with xarray
        import xarray
    except ImportError as exc:
        raise GranchainError(f"xarray output needs the optional packages xarray and "
                             f"h5netcdf ({exc.name} is not installed): {EXTRA}") from None
    return xarray


@dataclass
class StoreDatasets:
    """A store as Datasets: the summary over the axes, the histories per time base."""

    summary: xr.Dataset
    histories: dict[str, xr.Dataset] = field(default_factory=dict)
    extrema: xr.Dataset | None = None
    # run_id -> why, of the store's runs left out of every group: those that cannot be read
    # (found while reading their histories, or known damaged by the store)
    left_out: dict[str, str] = field(default_factory=dict)


def _json_attr(attrs: dict, key: str) -> dict:
    text = attrs.get(key)
    if not text:
        return {}
    value = json.loads(text) if isinstance(text, str) else text
    return dict(value) if isinstance(value, dict) else {}


def summary_columns(store: Store, run_ids: list[str] | None = None):
    """``Store.summary`` (the rows of ``run_ids``; None: every run) with a column per
    matrix axis key and drawn key (from the runs' ``axes``/``draws`` attributes where the
    summary has none) and ``sample``; and the axis keys."""
    table = store.summary
    units = dict(table.attrs.get("units", {}))
    if run_ids is not None:
        table = table[table["run_id"].isin(run_ids)].reset_index(drop=True)
    attrs = store.run_attrs()
    by_id = [attrs.get(rid, {}) for rid in table["run_id"]]
    axes: list[str] = []
    for a in by_id:
        axes += [k for k in _json_attr(a, "axes") if k not in axes]
    draws = []
    for a in by_id:
        draws += [k for k in _json_attr(a, "draws") if k not in draws and k not in axes]
    for key, source in [(k, "axes") for k in axes] + [(k, "draws") for k in draws]:
        if key not in table:
            table[key] = [float(_json_attr(a, source).get(key, math.nan)) for a in by_id]
    if "sample" not in table:
        table["sample"] = [int(a.get("sample", -1)) for a in by_id]
    table.attrs["units"] = units
    return table, axes


def _unit(units: dict, name: str) -> str:
    if units.get(name):
        return units[name]
    from granchain.keys import unit_of

    return unit_of(name) if "." in name else ""


def _var_attrs(name: str, units: dict) -> dict:
    out = {}
    unit = _unit(units, name)
    if unit:
        out["units"] = unit
    if name in MEANING:
        out["long_name"] = MEANING[name]
    return out


def _as_array(values) -> np.ndarray:
    arr = np.asarray(values)
    if arr.dtype.kind in "OUST":
        return np.asarray([str(v) for v in values], dtype=str)
    return arr


def summary_dataset(store: Store, run_ids: list[str] | None = None) -> xr.Dataset:
    """The summary over the axes (see the module's docstring); ``run_ids``: of those runs."""
    xr = require_xarray()
    table, axes = summary_columns(store, run_ids)
    units = table.attrs["units"]
    dims = [*POINT, *axes]
    if len(table) and (table["replica"] > 0).any():
        dims.append("replica")
    if len(table) and (table["sample"] >= 0).any():
        dims.append("sample")
    coords = {d: np.unique(table[d].to_numpy()) for d in dims}
    points = table[dims].to_numpy()
    cells = math.prod(len(c) for c in coords.values())
    on_grid = (len(table) > 0 and table[dims].notna().all().all()
               and not table.duplicated(dims).any()
               and cells <= GRID_SPARSENESS * len(table))
    base = {"store": str(store.path), "granchain_version": __version__}
    if not on_grid:
        data = {c: ("run", _as_array(table[c]), _var_attrs(c, units))
                for c in table.columns if c != "run_id"}
        ds = xr.Dataset({k: v for k, v in data.items() if k not in dims},
                        coords={"run": ("run", _as_array(table["run_id"])),
                                **{d: data[d] for d in dims}})
        ds.attrs.update(base, layout="run")
        return ds
    index = tuple(np.searchsorted(coords[d], points[:, i].astype(coords[d].dtype))
                  for i, d in enumerate(dims))
    shape = tuple(len(coords[d]) for d in dims)
    full = cells == len(table)
    variables = {}
    for column in table.columns:
        if column in dims:
            continue
        values = _as_array(table[column])
        if values.dtype.kind == "U":
            out = np.full(shape, TEXT_FILL, dtype=values.dtype)
        elif values.dtype.kind in "iub" and full:
            out = np.zeros(shape, dtype=values.dtype)
        else:
            out = np.full(shape, math.nan)
        out[index] = values
        variables[column] = (dims, out, _var_attrs(column, units))
    ds = xr.Dataset(variables, coords={d: (d, coords[d], _var_attrs(d, units)) for d in dims})
    ds.attrs.update(base, layout="grid")
    return ds


def _run_coords(store: Store, run_ids: list[str]) -> dict[str, tuple]:
    attrs = store.run_attrs()
    coords: dict[str, tuple] = {"run": ("run", np.asarray(run_ids, dtype=str))}
    for name in RUN_COORDS:
        default = -1 if name == "sample" else 0 if name == "replica" else math.nan
        values = [attrs.get(rid, {}).get(name, default) for rid in run_ids]
        unit = {"offset_m": "m", "striker_mass_kg": "kg"}.get(name)
        coords[name] = ("run", np.asarray(values), {"units": unit} if unit else {})
    return coords


def _padded(arrays: list[np.ndarray | None]) -> np.ndarray:
    """Arrays of equal ndim (None: absent) stacked along a new first axis, NaN-padded."""
    present = [a for a in arrays if a is not None]
    ndim = present[0].ndim
    shape = tuple(max(a.shape[d] for a in present) for d in range(ndim))
    out = np.full((len(arrays), *shape), math.nan)
    for i, a in enumerate(arrays):
        if a is not None:
            out[(i, *(slice(0, n) for n in a.shape))] = a
    return out


def _extra_dims(name: str, ndim: int) -> list[str]:
    return [f"{name}_j" if d == 1 else f"{name}_j{d}" for d in range(1, ndim)]


def history_datasets(store: Store, run_ids: list[str] | None = None,
                     unreadable: dict[str, str] | None = None
                     ) -> tuple[dict[str, xr.Dataset], xr.Dataset | None]:
    """One Dataset per time base, and the per-run arrays on none (see the docstring);
    ``run_ids``: of those runs (None: every run). A run that cannot be read is left out,
    and added to ``unreadable`` (run_id -> the store's one-line message)."""
    xr = require_xarray()
    per_base: dict[str, dict[str, dict[str, np.ndarray]]] = {}  # base -> run -> name -> array
    extrema: dict[str, dict[str, np.ndarray]] = {}
    units: dict[str, str] = {}
    # the shards open once for every run; a caller's own ``with`` block is left open
    with contextlib.nullcontext() if getattr(store, "_holding", False) else store:
        for rid in store.run_ids() if run_ids is None else sorted(run_ids):
            try:
                run = store.run(rid)
            except GranchainError as exc:  # a damaged run: left out of every group
                if unreadable is not None:
                    unreadable[rid] = str(exc)
                continue
            bases = {run.time_base(n) for n in run.arrays} & set(run.arrays)
            for name, arr in run.arrays.items():
                arr = np.asarray(arr)
                units.setdefault(name, run.units.get(name, ""))
                base = run.time_base(name)
                if name in bases:
                    per_base.setdefault(name, {}).setdefault(rid, {})[name] = arr
                elif base in run.arrays and arr.shape[:1] == run.arrays[base].shape:
                    per_base.setdefault(base, {}).setdefault(rid, {})[name] = arr
                else:
                    extrema.setdefault(rid, {})[name] = arr.reshape(-1)
    out = {}
    for base, runs in sorted(per_base.items()):
        ids = sorted(runs)
        names = sorted({n for r in runs.values() for n in r}, key=lambda n: (n != base, n))
        variables = {}
        for name in names:
            stacked = _padded([runs[rid].get(name) for rid in ids])
            dims = ["run", f"{base}_index", *_extra_dims(name, stacked.ndim - 1)]
            variables[name] = (dims, stacked, {"units": units[name]} if units[name] else {})
        lengths = np.asarray([len(runs[rid][base]) if base in runs[rid] else 0 for rid in ids])
        variables[f"{base}_length"] = ("run", lengths, {"long_name": "samples stored"})
        ds = xr.Dataset(variables, coords=_run_coords(store, ids))
        ds.attrs.update(store=str(store.path), time_base=base)
        out[base] = ds
    ds_extrema = None
    if extrema:
        ids = sorted(extrema)
        names = sorted({n for r in extrema.values() for n in r})
        ds_extrema = xr.Dataset(
            {n: (["run", f"{n}_j"], _padded([extrema[rid].get(n) for rid in ids]),
                 {"units": units[n]} if units[n] else {}) for n in names},
            coords=_run_coords(store, ids))
        ds_extrema.attrs.update(store=str(store.path))
    return out, ds_extrema


def store_datasets(store: Store, histories: bool = True, run_ids: list[str] | None = None
                   ) -> StoreDatasets:
    """A store as xarray Datasets: the summary, and (``histories``) the runs' histories; of the
    runs ``run_ids`` (full ids; None: every run). With histories, every group holds the
    same runs: those that read in full (each run is read); ``left_out`` names the others,
    with the runs the store knows to be damaged (None only). A run of ``run_ids`` that
    cannot be read is a StoreError."""
    from granchain.store import StoreError

    if not histories:
        return StoreDatasets(summary_dataset(store, run_ids))
    unreadable: dict[str, str] = {}
    per_base, extrema = history_datasets(store, run_ids, unreadable)
    if run_ids is not None and unreadable:
        raise StoreError(unreadable[sorted(unreadable)[0]])
    left_out = unreadable if run_ids is not None else store.damaged() | unreadable
    readable = run_ids if not unreadable else \
        [rid for rid in store.run_ids() if rid not in unreadable]
    return StoreDatasets(summary_dataset(store, readable), per_base, extrema, left_out)


def write_netcdf(data: StoreDatasets, path: str | Path) -> Path:
    """One netCDF-4 file (h5netcdf): groups /summary, /histories/<base>, /extrema."""
    xr = require_xarray()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    root = xr.Dataset(attrs={"store": data.summary.attrs.get("store", ""),
                             "granchain_version": __version__,
                             "time_bases": json.dumps(sorted(data.histories)),
                             "extrema": int(data.extrema is not None)})
    groups = [(root, None), (data.summary, "summary"),
              *((ds, f"histories/{base}") for base, ds in data.histories.items()),
              *([(data.extrema, "extrema")] if data.extrema is not None else [])]
    # built in memory, then written whole (output_files: libhdf5 never writes the disk,
    # where a full disk can crash it); an xarray that cannot write netCDF-4 to a file
    # object (before 2025.8) writes the temporary file itself
    buf = io.BytesIO()
    try:
        root.to_netcdf(buf, mode="w", engine="h5netcdf")
    except (TypeError, ValueError):
        with output_files.replaced(path) as tmp:
            for ds, group in groups:
                ds.to_netcdf(tmp, mode="a" if group else "w", group=group, engine="h5netcdf")
        return path
    for ds, group in groups[1:]:
        ds.to_netcdf(buf, mode="a", group=group, engine="h5netcdf")
    with buf.getbuffer() as image:
        output_files.write_bytes(path, image)
    return path


def read_netcdf(path: str | Path) -> StoreDatasets:
    """The Datasets of a file ``write_netcdf`` wrote (loaded into memory)."""
    xr = require_xarray()

    def group(name: str) -> xr.Dataset:
        with xr.open_dataset(path, group=name, engine="h5netcdf") as ds:
            return ds.load()

    with xr.open_dataset(path, engine="h5netcdf") as root:
        bases: list[Any] = json.loads(root.attrs.get("time_bases", "[]"))
        has_extrema = bool(root.attrs.get("extrema", 0))
    return StoreDatasets(group("summary"), {b: group(f"histories/{b}") for b in bases},
                         group("extrema") if has_extrema else None)
