"""The Python API (docs/python.md): ``simulate`` one scene in this process into an xarray
Dataset, ``run_sweep`` a config into a store as ``granchain sweep`` does.

Both take the sweep's own path: the config built and checked as the command builds it
(config.config_of, with ``set`` as ``--set``), a run simulated and derived by
sweep.run_point (what every sweep worker runs), its attributes those the store writes
(store.run_attributes), so a Dataset holds what a store of the same scene holds.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from granchain import histories, quantities, sweep
from granchain.assembly import CONTACT_TYPES
from granchain.config import SweepConfig, config_of, set_items, text_si
from granchain.scene import Scene
from granchain.schema import ConfigError, shown
from granchain.study.axes import SHOWN_VALUES, cut, values_text
from granchain.units import UnitError, counted

if TYPE_CHECKING:
    import xarray as xr

    from granchain.models.base import RunResult
    from granchain.store import Store

ConfigLike = str | Path | Mapping[str, Any] | SweepConfig
Overrides = Mapping[str, Any] | Iterable[str] | None


def simulate(config: ConfigLike, set: Overrides = None, offset: float | str | None = None,
             mass: float | str | None = None, replica: int | None = None,
             sample: int | None = None) -> xr.Dataset:
    """Run one scene of ``config`` here (no store, no workers) and return its histories as
    an xarray Dataset (``run_dataset``).

    ``config``: a YAML path, its content as a mapping, or a loaded config; ``set``: the
    overrides ``granchain sweep --set`` takes, as {dotted key: value} (a string value read
    as YAML, as --set reads it) or KEY=VALUE strings. A config of several scenes needs the
    choice: ``offset`` and ``mass`` (SI numbers, or quantities such as "40.5 mm"), a matrix
    axis narrowed to one value with ``set``, ``replica``, ``sample``; without it a
    ConfigError names the choices. Raises SimulationError when the run fails (the message a
    sweep stores with a failed run).
    """
    cfg = config_of(config, set_items(set))
    scene = choose_scene(cfg, offset=offset, mass=mass, replica=replica, sample=sample)
    sweep.validate(cfg, [scene])
    result = sweep.run_point(scene)
    for text in sweep.run_warnings(scene, result):
        warnings.warn(text, stacklevel=3)  # the caller of granchain.<name>
    return run_dataset(scene, result, sweep.config_text(cfg))


def run_sweep(config: ConfigLike, store: str | Path | None = None, set: Overrides = None,
              workers: int | None = 1, executor: str = "pool", retry_failed: bool = False,
              progress: bool = False) -> Store:
    """What ``granchain sweep CONFIG -o STORE --set ...`` does, from Python: run every scene
    of ``config`` the store does not hold yet (a stopped sweep resumes; runs stored as
    failed run again with ``retry_failed``) and return the store, open for reading
    (``.summary``, ``.run(run_id)``, ``.path``). ``store`` defaults to results/<name>.h5;
    ``workers`` and ``executor`` as ``-j`` and ``--executor`` (default: one worker, in
    worker processes); ``progress`` shows a bar (tqdm). Failed runs are stored as failed
    (their errors: the summary's ``status`` and ``error``), not raised.
    """
    from granchain.executors import make_executor
    from granchain.store import Store, StoreWriter

    cfg = config_of(config, set_items(set))
    sweep.validate(cfg, cfg.checked_scenes)
    for text in cfg.warnings:
        warnings.warn(text, stacklevel=3)  # the caller of granchain.<name>
    path = Path(store) if store is not None else Path("results") / f"{cfg.name}.h5"
    sweep.check_store_writable(path)
    on_plan, on_result, close = _bar() if progress else (None, None, lambda: None)
    ex = make_executor(executor, workers)
    try:
        with StoreWriter(path) as writer:
            sweep.run_sweep(cfg, writer, ex, retry_failed, on_result=on_result,
                            on_plan=on_plan)
            ex.close()  # before the final commit, as the command does
            ex = None
    finally:
        if ex is not None:
            ex.close()
        close()
    return Store(path)


def _bar():
    """on_plan, on_result and close of a tqdm bar (a notebook's own where there is one)."""
    from tqdm.auto import tqdm

    bar: list = []

    def on_plan(todo: int, skipped: int) -> None:
        bar.append(tqdm(total=todo, desc=f"{skipped} stored, running", unit="run"))

    def on_result(scene: Scene, result: RunResult, done: int, total: int) -> None:
        bar[0].update(1)

    return on_plan, on_result, lambda: [b.close() for b in bar]


# --- which scene ----------------------------------------------------------------------------

def choose_scene(cfg: SweepConfig, offset: float | str | None = None,
                 mass: float | str | None = None, replica: int | None = None,
                 sample: int | None = None) -> Scene:
    """The one scene of ``cfg`` at the values given (None: any); a ConfigError naming
    the choices when none matches or several remain (one line)."""
    if cfg.deferred:  # too many to build for a choice: narrowed in the config first
        study = cfg.study
        axes = [key for key, values in (("offsets", study.offsets),
                                        ("striker.masses", study.masses)) if len(values) > 1]
        axes += [f"matrix.{key}" if axis.section == "matrix" else axis.section.split("[")[0]
                 for axis in study.axes for key in axis.keys]
        raise ConfigError(f"{cfg.source}: {counted(len(cfg.scenes), 'scene')}, simulate runs "
                          f"one: narrow its axes with set= first "
                          f"({', '.join(dict.fromkeys(axes))})")
    scenes = list(cfg.scenes)
    given = {"offset": offset, "mass": mass, "replica": replica, "sample": sample}
    for name, value in given.items():
        if value is None:
            continue
        kind, of = CHOICES[name]
        wanted = _si(cfg, name, value, kind)
        matching = [s for s in scenes if math.isclose(of(s), wanted, rel_tol=1e-9,
                                                       abs_tol=1e-12)]
        if not matching:
            raise ConfigError(f"{cfg.source}: {name}=: expected {_one_of(scenes, name)}, got "
                              f"{shown(value)}")
        scenes = matching
    unique = {s.run_id: s for s in scenes}
    if len(unique) == 1:
        return scenes[0]
    parts = [f"{name}= {_one_of(scenes, name)}" for name in CHOICES
             if len({CHOICES[name][1](s) for s in scenes}) > 1]
    for key in dict.fromkeys(k for s in scenes for k, _ in s.axes):
        values = [dict(s.axes).get(key) for s in scenes]
        if len({repr(v) for v in values}) > 1:
            texts = cut(values_text(list(dict.fromkeys(values)), _kind(key)), 2 * SHOWN_VALUES)
            parts.append(f"set={{'matrix.{key}': [V]}} for V {_listed(texts)}")
    if not parts:  # scenes that differ in nothing a choice names (draws of an ensemble)
        parts = [f"set= (the scenes differ in {', '.join(_differing(scenes))})"]
    raise ConfigError(f"{cfg.source}: {counted(len(unique), 'scene')}, simulate runs one: "
                      f"choose it with {'; '.join(parts)}")


# choice -> (its units.DIMENSIONS kind, "" for a count; its value in a scene, SI)
CHOICES = {
    "offset": ("length", lambda s: s.offset),
    "mass": ("mass", lambda s: s.striker.mass),
    "replica": ("", lambda s: s.replica),
    "sample": ("", lambda s: s.sample),
}


def _si(cfg: SweepConfig, name: str, value: Any, kind: str) -> float:
    if isinstance(value, str) and kind:
        try:
            return text_si(value, kind)
        except UnitError as exc:
            raise ConfigError(f"{cfg.source}: {name}=: {exc}") from None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise ConfigError(f"{cfg.source}: {name}=: expected a number"
                          f"{' or a quantity' if kind else ''}, got {shown(value)}")
    return float(value)


def _one_of(scenes: list[Scene], name: str) -> str:
    kind, of = CHOICES[name]
    values = list(dict.fromkeys(of(s) for s in scenes))
    texts = values_text(values, kind) if kind else [str(v) for v in values]
    return _listed(cut(texts, 2 * SHOWN_VALUES))  # as sweep --dry-run lists them


def _listed(texts: list[str]) -> str:
    return texts[0] if len(texts) == 1 else f"one of {', '.join(texts)}"


def _kind(key: str) -> str:
    from granchain.keys import resolve

    path = resolve(key)
    return path.field.kind if path is not None else ""


def _differing(scenes: list[Scene]) -> list[str]:
    keys = dict.fromkeys(k for s in scenes for k, _ in s.draws)
    return list(keys) or ["their run ids"]


# --- the Dataset ----------------------------------------------------------------------------

def run_dataset(scene: Scene, result: RunResult, config_json: str) -> xr.Dataset:
    """A run as a Dataset: every history a variable with its unit (``attrs["units"]``) on
    its time base (``t``, ``t_guide``: coordinates with their units), a history with columns
    on a second dimension named by its declaration (histories.History.dimension:
    ``contact`` numbered 0 striker/bead 1 to N bead N/sensor, ``probe``, ``contact_type``
    named by assembly.CONTACT_TYPES, ``bead`` 1 to N, ``axis`` x, y; two for a state
    history of the 2-D levels: ``bead``, ``axis``; else ``<name>_j``), a value found once
    over every step (one column: ``step_peak_force``) a scalar; the probe table (with force
    probes) as ``probe_<field>`` over ``sensor``; the attributes the store writes with the run
    (store.run_attributes: run id, model level, versions, scene and config JSON, every
    derived value) and ``derived_units`` (JSON: each derived value's unit, as the store's
    summary gives it)."""
    import xarray as xr

    from granchain.store import FIELD_UNITS, run_attributes

    bases = set(result.time_bases.values()) | {
        b for per_kernel in histories.TIME_BASES.values() for b in per_kernel.values()}
    coords: dict[str, Any] = {}
    data: dict[str, Any] = {}
    for name, array in result.histories.items():
        array = np.asarray(array)
        attrs = {"units": result.units.get(name, "")}
        if name in bases:
            coords[name] = xr.Variable((name,), array, attrs)
            continue
        base = result.time_bases.get(name)
        dims = (base,) if base else ()
        if not base and array.shape == (1,):
            array = array[0]  # a value found once over every step
        elif array.ndim > len(dims):  # its declared dimensions, as many as it has axes
            for axis, dim in enumerate(_dimensions(name)[:array.ndim - len(dims)],
                                       start=len(dims)):
                dims += (dim,)
                coords.setdefault(dim, _labels(dim, array.shape[axis]))
        data[name] = xr.Variable(dims, array, attrs)
    table = result.probe_table
    if table is not None:
        for field in table.dtype.names:
            column = table[field]
            if column.dtype.kind == "S":
                column = np.char.decode(column)
            data[f"probe_{field}"] = xr.Variable(
                ("sensor",), column, {"units": quantities.PROBE_TABLE_UNITS[field]})
    attrs = run_attributes(result, scene.to_json(), config_json, sweep.scene_meta(scene),
                           sweep.run_warnings(scene, result))
    attrs = {"run_id": result.run_id, **attrs,
             "derived_units": json.dumps({k: FIELD_UNITS.get(k, "") for k in result.derived})}
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _dimensions(name: str) -> list[str]:
    """A history's dimensions after its time base (histories.History.dimension)."""
    try:
        dim = histories.declared(name).dimension
    except KeyError:
        dim = ""
    return dim.split() or [f"{name}_j"]


def _labels(dim: str, n: int):
    import xarray as xr

    if dim == "contact_type" and n == len(CONTACT_TYPES):
        return xr.Variable((dim,), list(CONTACT_TYPES))
    if dim == "axis" and n in (len(histories.AXES), len(histories.AXES3)):
        return xr.Variable((dim,), list(histories.AXES if n == len(histories.AXES)
                                        else histories.AXES3))
    if dim == "guide" and n == len(histories.GUIDES):
        return xr.Variable((dim,), list(histories.GUIDES))
    if dim == "bead":  # beads 1..N
        return xr.Variable((dim,), np.arange(1, n + 1), {"long_name": histories.DIMENSIONS[dim]})
    meaning = histories.DIMENSIONS.get(dim, "column")
    return xr.Variable((dim,), np.arange(n), {"long_name": meaning})


