"""Sweeps: config -> run matrix -> executor -> store (the driver is the only writer).

``execute`` is what a worker runs for one scene: it never raises, it returns a RunResult
with status "failed" and the error instead, so one bad scene cannot stop a sweep. A scene
whose worker dies or goes past ``solver.max_wall_time`` comes back as failed too (``lost``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import itertools
import json
import os
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from granchain import probes, quantities
from granchain.config import ConfigError, StudyScenes, SweepConfig
from granchain.errors import GranchainError
from granchain.executors import Executor, SerialExecutor
from granchain.models import registry
from granchain.models.base import (
    KernelsPrepared,
    KernelVariant,
    RunResult,
    SimulationError,
    kernel_variant,
    prepare_kernels,
    prepare_parts,
    run_plan,
    select_level,
    simulate,
)
from granchain.models.plan import RunPlan
from granchain.quantities import AnalysisInputs
from granchain.scene import Scene, transit_time_estimate
from granchain.store import JournalImage, StoreWriter, journal_image


def run_point(scene: Scene) -> RunResult:
    """Simulate one scene and derive what a sweep stores of it: its derived quantities and,
    with force probes, their table. Raises what models.base.simulate raises (``execute``
    turns that into a failed result; granchain.simulate lets it through)."""
    result = simulate(scene)
    result.derived = quantities.derive(result.histories, AnalysisInputs.of_scene(scene),
                                       result.model)
    if probes.has_probes(scene):
        result.probe_table = quantities.probe_table(scene, result.histories)
    return result


def worker_imports() -> tuple[str, ...]:
    """What a pool worker of a sweep imports when it starts (executors' ``start``): this
    module, which its first item unpickles, and every level's (numba and its kernels'
    modules with them), about 0.7 s, paid while the driver loads the config."""
    return (__name__, *dict.fromkeys(level.module for level in registry.LEVELS.values()))


def execute(scene: Scene) -> RunResult:
    """Simulate one scene and derive its quantities (``run_point``); failures come back as
    results."""
    start = time.perf_counter()
    try:
        result = run_point(scene)
        limit = scene.solver.max_wall_time
        elapsed = time.perf_counter() - start
        if limit is not None and elapsed > limit:
            # Serial and dask cannot stop a running kernel: the overrun is reported after it.
            result = _failed(scene, wall_time_error(limit, f"took {elapsed:.3g} s"))
    except SimulationError as exc:
        result = _failed(scene, str(exc))
    except Exception as exc:  # noqa: BLE001 - isolate the sweep from any one scene
        last = traceback.extract_tb(exc.__traceback__)[-1]
        where = f"{Path(last.filename).name}:{last.lineno}"
        result = _failed(scene, f"{type(exc).__name__}: {exc} (at {where})")
    result.wall_time = result.wall_time or time.perf_counter() - start
    return result


def cache_group(scene: Scene) -> tuple:
    """What the per-process caches of the 2-D levels key on first (models.dem._guides: the
    offset, the beads' shape, the guides; the settle's key starts there): a
    study's strikers of one row share it, and the rows changing only the beads' mass, so
    the pool runs them on one worker when it can (``executors``: ``fn.affinity``)."""
    return scene.offset, scene.beads.shape, scene.guides


execute.affinity = cache_group


class Journaled:
    """``run`` (``execute``), then the run's journal file built where it ran
    (store.journal_image: its histories deflated, its digest taken): a local pool's worker
    returns (result, image), and the driver only writes the bytes, so that a second worker
    is not held up by one driver's deflate (docs/performance.md, "Scaling limits"). The same
    bytes as the driver would write; ``written_at`` and ``versions()`` are the worker's, on
    the same machine as the driver's."""

    def __init__(self, run: Callable[[Scene], RunResult], config_json: str):
        self.run, self.config_json = run, config_json
        self.affinity = getattr(run, "affinity", None)

    def __call__(self, scene: Scene) -> tuple[RunResult, JournalImage]:
        result = self.run(scene)
        return result, journal_image(result, *journal_fields(scene, result, self.config_json))


def journal_fields(scene: Scene, result: RunResult, config_json: str) -> tuple:
    """What a run is journaled with besides its result (StoreWriter.write's and
    store.journal_image's arguments): the scene, the sweep's config, the scene's meta and
    the run's warnings as stored; one place for the worker's journal and the driver's."""
    return scene.to_json(), config_json, scene_meta(scene), run_warnings(scene, result)


def _failed(scene: Scene, error: str) -> RunResult:
    return RunResult(run_id=scene.run_id, model=select_level(scene), status="failed",
                     error=error)


def wall_time_error(limit: float, what: str) -> str:
    return f"exceeded solver.max_wall_time = {limit:g} s ({what})"


def wall_time_limit(scene: Scene) -> float | None:
    return scene.solver.max_wall_time


def lost_result(scene: Scene, why: str) -> RunResult:
    """The failed result of a scene whose worker died or was stopped by the executor."""
    if why.startswith("exceeded the wall-time limit"):
        result = _failed(scene, wall_time_error(scene.solver.max_wall_time,
                                                "its worker was stopped"))
        result.wall_time = scene.solver.max_wall_time
        return result
    return _failed(scene, why)


def validate(config: SweepConfig, scenes: Sequence[Scene] | None = None) -> None:
    """Checks that need the model layer (config.py sits below it): t_end vs the transit, of
    ``scenes`` (default: every scene; for a deferred study this builds them all, checking
    every run: config.StudyScenes, once)."""
    deferred = isinstance(config.scenes, StudyScenes) and scenes is None
    if deferred and config.scenes.validated:
        return
    for i, scene in enumerate(config.scenes if scenes is None else scenes):
        t_end = scene.solver.t_end
        if t_end is None:
            continue
        try:
            transit = transit_time_estimate(scene)
        except (ArithmeticError, ValueError):
            continue  # no estimate for this scene: nothing to compare against
        if t_end < transit:
            raise ConfigError(
                f"{config.source}: solver.t_end: expected a time longer than the wave's "
                f"transit of the chain ({transit * 1e3:.3g} ms for scene {i}: offset "
                f"{scene.offset * 1e3:g} mm, striker {scene.striker.mass * 1e3:g} g), "
                f"got {t_end * 1e3:g} ms")
    if deferred:
        config.scenes.validated = True


def config_text(config: SweepConfig) -> str:
    """The config as every run of it is stored (its ``config`` attribute): JSON."""
    return json.dumps(config.raw, sort_keys=True, default=str)


def match_key(scene: Scene) -> str:
    """Scenes that differ only in their offset share this key (energy-ratio matching)."""
    return scene.replace(offset=0.0).run_id


def run_warnings(scene: Scene, result: RunResult) -> list[str]:
    """What is stored with a run: the config's warnings about its scene, then the run's own
    (each once, in that order)."""
    return list(dict.fromkeys([*scene.warnings, *result.warnings]))


def scene_meta(scene: Scene) -> dict:
    """The run attributes that place a scene in its sweep: the matrix's own axes, the
    straight partner, the replica; a study's axes and draws (JSON objects {dotted key: SI
    value}, config order) and its uncertainty sample (-1 outside an ensemble)."""
    return {"offset_m": scene.offset, "striker_mass_kg": scene.striker.mass,
            "match_key": match_key(scene), "replica": scene.replica,
            "replica_of": scene.replica_of,
            "axes": json.dumps(dict(scene.axes), ensure_ascii=False),
            "draws": json.dumps(dict(scene.draws), ensure_ascii=False),
            "sample": scene.sample}


# s per step of one run of the paper's chain (21 beads), by model level: each level's own
# (models.registry.Level.step_cost_s, where it says how it was measured). A run's cost is
# taken linear in its bead count (docs/performance.md).
STEP_COST_S = {level.name: level.step_cost_s for level in registry.LEVELS.values()}
STEP_COST_BEADS = 21


@dataclass(frozen=True)
class LevelCost:
    """What the runs of one model level would cost (``estimate_cost``)."""

    level: str
    runs: int
    steps: int  # config.run_plan's estimate, summed
    seconds: float  # of one worker: steps x step_cost_s x beads / STEP_COST_BEADS
    output_bytes: int = 0  # the histories' bytes (RunPlan.output_bytes), summed


def run_cost(scene: Scene) -> tuple[RunPlan, float]:
    """A scene's run plan (its level's, models.base.run_plan) and the seconds one worker
    would take to step it: steps x the level's step_cost_s x beads / STEP_COST_BEADS."""
    plan = run_plan(scene)
    return plan, plan.steps * plan.step_cost_s * scene.beads.count / STEP_COST_BEADS


def estimate_cost(scenes: Iterable[Scene]) -> list[LevelCost]:
    """The runs of ``scenes`` by model level (in the registry's order): how many, their
    steps (models.base.run_plan), the seconds one worker would take (run_cost) and the
    bytes of their histories."""
    runs: dict[str, list[int]] = {}
    seconds: dict[str, float] = {}
    size: dict[str, int] = {}
    for scene in scenes:
        plan, cost = run_cost(scene)
        runs.setdefault(plan.level, []).append(plan.steps)
        seconds[plan.level] = seconds.get(plan.level, 0.0) + cost
        size[plan.level] = size.get(plan.level, 0) + plan.output_bytes
    return [LevelCost(level, len(runs[level]), sum(runs[level]), seconds[level], size[level])
            for level in registry.LEVELS if level in runs]


@dataclass(frozen=True)
class Span:
    """The least and the most of a quantity."""

    least: float
    most: float

    def times(self, least: int, most: int) -> Span:
        return Span(self.least * least, self.most * most)


@dataclass(frozen=True)
class RunBounds:
    """Per run, what the runs of one model level among some scenes would take."""

    level: str
    steps: Span
    output_bytes: Span
    seconds: Span  # of one worker


def run_bounds(scenes: Sequence[Scene]) -> list[RunBounds]:
    """By model level (in the registry's order), the least and the most steps, histories
    and one worker's seconds of a run of ``scenes`` (run_cost): for a deferred study, of the
    scenes at its axes' extremes (config.SweepConfig.checked_scenes), between which any of
    its runs lies where these change monotonically along each axis (docs/config.md,
    section 5)."""
    by_level: dict[str, list[tuple[int, int, float]]] = {}
    for scene in scenes:
        plan, seconds = run_cost(scene)
        by_level.setdefault(plan.level, []).append((plan.steps, plan.output_bytes, seconds))
    out = []
    for level in registry.LEVELS:
        if level in by_level:
            steps, size, seconds = zip(*by_level[level], strict=True)
            out.append(RunBounds(level, Span(min(steps), max(steps)),
                                 Span(min(size), max(size)), Span(min(seconds), max(seconds))))
    return out


def run_ids(config: SweepConfig) -> Sequence[str]:
    """Every scene's run id, in order (a deferred study: built and checked once, the first
    time: config.StudyScenes.run_ids)."""
    if isinstance(config.scenes, StudyScenes):
        return config.scenes.run_ids()
    return [scene.run_id for scene in config.scenes]


@dataclass
class SweepOutcome:
    total: int
    skipped: int
    done: list[RunResult] = field(default_factory=list)  # as stored, without histories
    stored_failed: list[str] = field(default_factory=list)  # run ids, failed before, not rerun

    @property
    def failed(self) -> list[RunResult]:
        return [r for r in self.done if r.status != "ok"]

    @property
    def all_failed(self) -> int:
        """The runs of the config's matrix that the store holds as failed after this sweep."""
        return len(self.failed) + len(self.stored_failed)


def plan(config: SweepConfig, store_statuses: dict[str, str],
         retry_failed: bool) -> Sequence[Scene]:
    """Scenes still to run: unique run ids not yet stored (or stored as failed, if retried).
    A list; for a deferred study a ``Todo`` that builds them as they are taken."""
    todo, seen = [], set()
    for i, rid in enumerate(run_ids(config)):
        if rid in seen:
            continue
        seen.add(rid)
        status = store_statuses.get(rid)
        if status == "ok" or (status == "failed" and not retry_failed):
            continue
        todo.append(i)
    if isinstance(config.scenes, StudyScenes):
        return Todo(config.scenes, todo)
    return [config.scenes[i] for i in todo]


class Todo(Sequence[Scene]):
    """The scenes of a deferred study still to run (their places in it), built as they are
    taken, TODO_BATCH at a time."""

    def __init__(self, scenes: StudyScenes, indices: list[int]) -> None:
        self.scenes = scenes
        self.indices = indices

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int | slice) -> Any:
        if isinstance(i, slice):
            return self.scenes.at(self.indices[i])
        return self.scenes.at([self.indices[i]])[0]

    def __iter__(self) -> Iterator[Scene]:
        for batch in self.batches():
            yield from batch

    def batches(self) -> Iterator[list[Scene]]:
        for start in range(0, len(self.indices), TODO_BATCH):
            yield self.scenes.at(self.indices[start:start + TODO_BATCH])


# scenes of a deferred study handed to the executor at a time: its workers wait for the
# slowest run of a batch before the next one starts
TODO_BATCH = 4096


def stored_failures(config: SweepConfig, store_statuses: dict[str, str],
                    todo: Sequence[Scene]) -> list[str]:
    """Run ids of the config's matrix stored as failed and not run again (no --retry-failed)."""
    again = {scene.run_id for scene in todo} if isinstance(todo, list) else \
        {run_ids(config)[i] for i in todo.indices}
    unique = dict.fromkeys(run_ids(config))
    return [rid for rid in unique if rid not in again and rid in store_statuses
            and store_statuses[rid] != "ok"]


class StoreAccessError(GranchainError):
    """A store (or its folder) that this process could not write."""


def check_store_writable(path: str | Path) -> None:
    """Refuse, before anything runs, a store a sweep could not write: its folder (or the
    nearest existing ancestor, where the folder would be created) must be a writable folder,
    and the store and its companions (STORE.*: journal, lock) readable and writable.

    Checked with ``access(2)``, which creates nothing (``--dry-run`` uses it too). A
    symlinked store is checked at its target.
    """
    store = Path(path)
    target = Path(os.path.realpath(store))
    folder = target.parent
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise StoreAccessError(f"{store}: cannot create the store's folder {folder}: "
                               f"{existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        where = "the store's folder" if existing == folder else \
            f"the folder that would hold the store's folder {folder}:"
        raise StoreAccessError(f"{store}: cannot write {where} {existing} "
                               f"({_denied_why(existing)})")
    if existing != folder:
        return  # nothing of the store exists yet
    companions = [p for p in _entries(folder)
                  if p.name == target.name or p.name.startswith(target.name + ".")]
    for entry in companions:
        need = os.R_OK | os.W_OK | (os.X_OK if entry.is_dir() else 0)
        if not os.access(entry, need):
            what = "the store" if entry == target else str(entry)
            raise StoreAccessError(f"{store}: cannot read and write {what} "
                                   f"({_denied_why(entry)})")


def _entries(folder: Path) -> list[Path]:
    try:
        return list(folder.iterdir())
    except OSError as exc:
        raise StoreAccessError(f"{folder}: cannot list the store's folder "
                               f"({exc.strerror})") from exc


def _denied_why(path: Path) -> str:
    """Why access(2) refused: a read-only file system, or the permission bits."""
    try:
        read_only = bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except OSError:
        read_only = False
    return os.strerror(errno.EROFS if read_only else errno.EACCES)


def kernel_variants(scenes: Iterable[Scene]) -> dict[KernelVariant, Scene]:
    """The kernel variants ``scenes`` run (models.base.kernel_variant), each with its first
    scene, costliest level first (the registry's last), adaptive integrators first within
    one: the order in which the workers prepare them, so that the longest compiles start
    first."""
    first: dict[KernelVariant, Scene] = {}
    for scene in scenes:
        first.setdefault(kernel_variant(scene), scene)
    levels = list(registry.LEVELS)
    return dict(sorted(first.items(), key=lambda item: (
        -levels.index(item[0].level), not registry.INTEGRATORS[item[0].integrator].adaptive)))


PART_ORDER = ("integrator", "first", "all")  # the pre-pass's queue, by part


def _prepare_part(job: tuple[Scene, str]) -> KernelsPrepared:
    return prepare_kernels(*job)


def _not_prepared(job: tuple[Scene, str], why: str) -> KernelsPrepared:
    return KernelsPrepared(label=kernel_variant(job[0]).label, compiled=(), seconds=0.0,
                           error=why)


def prepare_sweep_kernels(executor: Executor, scenes: Iterable[Scene],
                          prepared: set[KernelVariant],
                          on_kernels: Callable[[str], None] | None = None) -> None:
    """Before the runs: have the workers load, or compile once into the kernel cache, the
    kernels of every variant of ``scenes`` not in ``prepared`` (models.base.prepare_kernels),
    so that no two workers compile the same kernels and each run loads them from the cache;
    a variant whose kernels a sweep prepared before in this cache (core.prepared_marker) is
    not prepared again. One worker per variant, or with two workers or more one per part
    of it (models.base.prepare_parts: a settled dem run's integrator and settle on one, its
    kernels that call no force kernel on another), queued by part (PART_ORDER) then
    costliest variant first. ``on_kernels`` gets one line per variant compiled (its longest
    part's seconds), and one before when the cache holds no kernel at all (a first sweep:
    they all compile). A variant with a part whose scene fails before its kernels load (or
    whose worker dies) is not marked: its runs say why, and compile their kernels
    themselves."""
    from granchain.core import cache_holds_kernels, prepared_marker

    todo = {v: s for v, s in kernel_variants(scenes).items()
            if v not in prepared and not prepared_marker(repr(v)).exists()}
    if not todo:
        return
    say = on_kernels or (lambda line: None)
    if not cache_holds_kernels():
        say(f"compiling kernels for {', '.join(v.label for v in todo)} (once: later sweeps "
            f"load them from {os.environ['NUMBA_CACHE_DIR']}) ...")
    split = getattr(executor, "workers", 1) > 1
    parts = {v: prepare_parts(s) if split else ("all",) for v, s in todo.items()}
    jobs = sorted(((v, part) for v in todo for part in parts[v]),
                  key=lambda job: PART_ORDER.index(job[1]))  # stable: costliest first
    done: dict[KernelVariant, list[KernelsPrepared]] = {v: [] for v in todo}
    for (scene, _), out in executor.map_unordered(
            _prepare_part, [(todo[v], part) for v, part in jobs], lost=_not_prepared):
        v = kernel_variant(scene)
        done[v].append(out)
        if len(done[v]) < len(parts[v]) or any(o.error is not None for o in done[v]):
            continue  # a failed part: its runs report the error, or compile their kernels
        if any(o.compiled for o in done[v]):
            say(f"compiled kernels for {v.label} in {max(o.seconds for o in done[v]):.1f} s")
        with contextlib.suppress(OSError):  # a read-only cache: prepared again next time
            prepared_marker(repr(v)).touch()
    prepared.update(todo)


def run_sweep(
    config: SweepConfig,
    store: str | Path | StoreWriter,
    executor: Executor | None = None,
    retry_failed: bool = False,
    on_result: Callable[[Scene, RunResult, int, int], None] | None = None,
    on_plan: Callable[[int, int], None] | None = None,
    on_kernels: Callable[[str], None] | None = None,
) -> SweepOutcome:
    """Run what the store is missing; journal each result as it arrives.

    ``store`` is a path, or a StoreWriter already entered (the CLI opens it first so that a
    locked or foreign store is refused before any run starts). An executor whose workers
    are processes that share this machine's kernel cache (``prepares_kernels``) first
    prepares the kernels of each batch's variants (``prepare_sweep_kernels``, which tells
    ``on_kernels`` what it compiled).
    """
    validate(config)
    executor = executor or SerialExecutor()
    if not isinstance(store, StoreWriter):
        with StoreWriter(store) as writer:
            return run_sweep(config, writer, executor, retry_failed, on_result, on_plan,
                             on_kernels)
    config_json = config_text(config)
    statuses = store.statuses()
    todo = plan(config, statuses, retry_failed)
    unique = len(set(run_ids(config)))
    outcome = SweepOutcome(total=unique, skipped=unique - len(todo),
                           stored_failed=stored_failures(config, statuses, todo))
    if on_plan is not None:
        on_plan(len(todo), outcome.skipped)
    batches = todo.batches() if isinstance(todo, Todo) else [todo]
    prepared: set[KernelVariant] = set()

    # a local pool's workers build their runs' journal files (Journaled); serial and dask:
    # the driver does (a dask worker's clock and versions are not the driver's machine's)
    fn = Journaled(execute, config_json) if getattr(executor, "journals", False) else execute

    def run_batch(batch: Sequence[Scene]) -> Iterator[tuple[Scene, RunResult]]:
        if getattr(executor, "prepares_kernels", False) and len(batch):
            prepare_sweep_kernels(executor, batch, prepared, on_kernels)
        yield from executor.map_unordered(fn, batch, limit=wall_time_limit, lost=lost_result)

    results = itertools.chain.from_iterable(run_batch(batch) for batch in batches)
    for i, (scene, out) in enumerate(results, start=1):
        if isinstance(out, tuple):  # (result, its journal file): Journaled's
            result, image = out
            store.write_image(image)
        else:  # a result to journal here (and a lost item's, whatever the executor)
            result = out
            store.write(result, *journal_fields(scene, result, config_json))
        # reported only once it is durable in the journal; its histories are in the store, not
        # held here (a sweep of 10^6 runs would hold them all)
        outcome.done.append(dataclasses.replace(result, histories={}))
        if on_result is not None:
            on_result(scene, result, i, len(todo))
    return outcome
