"""granchain sweep CONFIG: expand the run matrix, run it, write the store."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import click

from granchain_cli.options import (
    OneLineCommand,
    StoreFile,
    as_os_error,
    check_executor,
    echo_config_warnings,
    executor_options,
    os_error_text,
    set_option,
    wait_option,
)
from granchain_cli.stopping import checked, resume_command, stopping


@click.command("sweep", cls=OneLineCommand)
@click.argument("config", type=click.Path(path_type=str))
@click.option("-o", "--output", "store", type=StoreFile(), default=None,
              help="HDF5 store (default: results/<name>.h5).")
@executor_options
@click.option("--retry-failed", is_flag=True, help="Run again the runs stored as failed.")
@wait_option
@click.option("--dry-run", is_flag=True,
              help="Check the config and the store, say what would run, run nothing.")
@click.option("--commit-interval", type=click.FloatRange(min=0), default=30.0, hidden=True,
              help="Least seconds between two commits of the journal into the store.")
@set_option
def command(config, store, workers, executor, scheduler, retry_failed, wait, dry_run,
            commit_interval, overrides) -> None:
    """Run every scene of CONFIG not yet in the store (resumes a stopped sweep).

    Exit status: 0 all runs ok, 1 some runs of CONFIG are failed in the store (run now or
    before), 2 bad input, an unusable store or an operating-system error (a read-only
    folder, a full disk), 130/143/129 interrupted (Ctrl-C / SIGTERM / SIGHUP; run again to
    resume).
    """
    from granchain.config import load_config
    from granchain.errors import GranchainError
    from granchain.executors import make_executor
    from granchain.store import StoreWriter
    from granchain.study import FULL_CHECK_POINTS
    from granchain.sweep import (
        check_store_writable,
        plan,
        run_ids,
        run_sweep,
        stored_failures,
        validate,
        worker_imports,
    )
    from granchain.units import counted
    from granchain_cli.progress import Progress, clock

    check_executor("sweep", executor, scheduler)
    # a pool's workers start now, importing the run path while the config loads
    ex = None if dry_run else make_executor(executor, workers, scheduler)
    try:
        if ex is not None:
            ex.start(worker_imports())
        cfg = load_config(config, overrides)
        validate(cfg, cfg.checked_scenes)  # a deferred study: the sweep validates every scene
        echo_config_warnings(cfg.warnings)
        store = store or str(Path("results") / f"{cfg.name}.h5")
        check_store_writable(store)
        if dry_run:
            stored = _peek_store(store)
            if cfg.deferred:
                for line in deferred_listing(cfg, workers, stored, store):
                    click.echo(line)
                return
            todo = plan(cfg, stored.statuses, retry_failed)
            unique = len(set(run_ids(cfg)))
            failed_before = stored_failures(cfg, stored.statuses, todo)
            failed_note = f", {len(failed_before)} of them failed (run them again with " \
                "--retry-failed)" if failed_before else ""
            click.echo(f"{store}: {counted(len(todo), 'run')} to do, "
                       f"{unique - len(todo):,} already stored (of {unique:,}){failed_note}")
            for line in dry_run_listing(cfg, todo, workers, stored):
                click.echo(line)
            return
        if cfg.deferred:  # before the store is locked
            click.echo(f"{store}: {counted(len(cfg.scenes), 'run')} of a matrix of more than "
                       f"{FULL_CHECK_POINTS:,} points: building and checking every one before "
                       "running any (docs/config.md, section 5)")
            validate(cfg)
        resume = resume_command(drop=("--retry-failed",))
        progress = Progress()
        # the workers are stopped (finally, below) and the store committed before the message
        with stopping(f"every finished run is saved in {store}; resume with: {resume}",
                      progress.close):
            try:
                with StoreWriter(store, wait=wait, commit_interval=commit_interval,
                                 on_wait=lambda msg: click.echo(msg, err=True)) as writer:
                    outcome = run_sweep(cfg, writer, ex, retry_failed,
                                        on_result=checked(progress.update),
                                        on_plan=progress.start,
                                        on_kernels=progress.note)
                    ex.close()  # before the final commit: stop workers while it is written
                    ex = None
            except (OSError, RuntimeError) as exc:  # the journal keeps every finished run
                if as_os_error(exc) is None:
                    raise
                progress.close()
                raise GranchainError(f"{os_error_text(_first_os_error(exc))} (writing the "
                                     f"store {store}); every finished run is saved: fix "
                                     f"that, then resume with: {resume}") from exc
            finally:
                if ex is not None:
                    ex.close()
                    ex = None
        progress.close()
        failed, failed_before = outcome.failed, outcome.stored_failed
        before = f" ({len(failed_before)} failed)" if failed_before else ""
        click.echo(f"{store}: {len(outcome.done)} run(s) done, {outcome.skipped} already "
                   f"stored{before}, {len(failed)} failed, elapsed {clock(progress.elapsed())}")
        if outcome.all_failed:
            earlier = f" ({len(failed_before)} of them stored as failed by an earlier sweep)" \
                if failed_before else ""
            click.echo(f"{outcome.all_failed} run(s) failed{earlier}: see their errors with: "
                       f"granchain store check {store}; run them again with: {resume} "
                       f"--retry-failed", err=True)
            sys.exit(1)
    finally:
        if ex is not None:  # a refusal before the runs: its workers stop
            ex.close()


def dry_run_listing(cfg, todo, workers: int | None, stored: PeekedStore) -> list[str]:
    """What a dry run lists after its first line: the axes (``axes_lines``), the run count
    (distinct runs where rows of an ensemble give one), the runs of each model level and
    those to do with their steps, their histories' bytes and the wall time they would take
    (granchain.sweep.estimate_cost), the store's runs of this config when it exists (what a
    resume skips), and the sweep's estimated wall time."""
    import os

    from granchain.config import si_text
    from granchain.sweep import estimate_cost, plan
    from granchain.units import counted

    lines, runs = axes_lines(cfg)
    study = cfg.study
    rows = len(study.points) if study is not None else \
        sum(1 for s in cfg.scenes if s.replica == 0)
    distinct = len({s.run_id for s in cfg.scenes if s.replica == 0})
    replicas = len({s.run_id for s in cfg.scenes}) - distinct
    if distinct < rows:
        runs += f", {distinct:,} distinct ({_collapsed_note(cfg, rows - distinct)})"
    lines.append(runs + (f" + {counted(replicas, 'replica')}" if replicas else ""))
    matrix = plan(cfg, {}, retry_failed=False)  # every run id once
    costs = {cost.level: cost for cost in estimate_cost(todo)}
    for level in estimate_cost(matrix):
        cost = costs.get(level.level)
        if cost is None:
            lines.append(f"  {level.level}: {counted(level.runs, 'run')}, 0 to do")
            continue
        lines.append(f"  {level.level}: {counted(level.runs, 'run')}, {cost.runs:,} to do: "
                     f"{cost.steps:.3g} steps, {si_text(cost.output_bytes, 'B')} of histories, "
                     f"about {clock_text(cost.seconds)} on one worker")
    if stored.exists:
        lines.append(_stored_line(stored, matrix, todo))
    n = workers or os.cpu_count() or 1
    total = sum(cost.seconds for cost in costs.values())
    lines.append(f"estimate: about {clock_text(total / min(n, max(len(todo), 1)))} on "
                 f"{counted(n, 'worker')} (granchain.sweep.STEP_COST_S: docs/cli.md)")
    return lines


def axes_lines(cfg) -> tuple[list[str], str]:
    """The axes of a dry run (offsets and striker masses first, as configured, then a
    study's) with their values in units, an ensemble's design and inputs (``design_lines``);
    and the run count's line, "runs: 4 x 13 = 52", counted from the axes alone."""
    import math

    from granchain.study.axes import SHOWN_VALUES, cut, values_text
    from granchain.units import counted

    study = cfg.study
    if study is not None:  # the nominal values, about which an uncertainty draws
        offsets, masses = values_text(study.offsets, "length"), values_text(study.masses, "mass")
    else:
        offsets = values_text(dict.fromkeys(s.offset for s in cfg.scenes), "length")
        masses = values_text(dict.fromkeys(s.striker.mass for s in cfg.scenes), "mass")
    lines = ["axes:"]
    for key, values in (("offsets", offsets), ("striker.masses", masses)):
        shown = cut(values, 2 * SHOWN_VALUES)  # the paper's 13 masses in full
        lines.append(f"  {key}: {', '.join(shown)} ({counted(len(values), 'value')})")
    sizes = [str(len(offsets)), str(len(masses))]
    rows = 1
    if study is not None:
        lines += [f"  {line}" for axis in study.axes for line in axis.lines()]
        sizes += [str(len(axis)) for axis in study.axes]
        if study.uncertainty is not None:
            lines += design_lines(study.uncertainty, study.sensitivity)
            rows = study.rows
            sizes.append(counted(rows, "row" if study.sensitivity else "sample"))
    product = math.prod(int(size.split()[0]) for size in sizes[:len(sizes) - (rows > 1)])
    count = len(study.points) if study is not None else \
        sum(1 for s in cfg.scenes if s.replica == 0)
    if product * rows == count:
        return lines, f"runs: {' x '.join(sizes)} = {count:,}"
    return lines, f"runs: {count:,}"


def deferred_listing(cfg, workers: int | None, stored: PeekedStore, store: str) -> list[str]:
    """The dry run of a study of more than FULL_CHECK_POINTS points, which builds no more
    than the points at its axes' extremes (granchain.study.extreme_points): the count, the
    axes, what those points bound (steps, histories and wall time, per run by model level
    and in all: granchain.sweep.run_bounds), and what the sweep checks before it runs any."""
    import os

    from granchain.config import least_distinct_runs, si_text
    from granchain.study import FULL_CHECK_POINTS, MAX_CORNERS
    from granchain.sweep import run_bounds
    from granchain.units import counted

    study = cfg.study
    total = len(cfg.scenes)
    replicas = cfg.scenes.replicas
    least = least_distinct_runs(study, replicas)
    checked = cfg.checked_scenes
    lines = [f"{store}: {counted(total, 'run')} planned, a matrix of more than "
             f"{FULL_CHECK_POINTS:,} points: the checks that need every run id (distinct "
             "runs, runs already stored, two points giving one run, the store's exact size) "
             "are done by the sweep, before it runs any (docs/config.md, section 5)"]
    axes, runs = axes_lines(cfg)
    lines += axes + [runs + (f" + {replicas} replica{'s' * (replicas != 1)} of each"
                             if replicas else "")]
    if study.corner_indices:
        lines.append(f"bounds: from the {counted(len(checked), 'point')} at the axes' extremes, "
                     "built and checked (every run lies between them where its steps and "
                     "histories change monotonically along each axis):")
    else:
        lines.append(f"bounds: none; the axes' extremes make {counted(study.corner_count, 'point')}"
                     f", more than a dry run builds ({MAX_CORNERS:,}); the first and the last "
                     "point, built and checked, take:")
    bounds = run_bounds(checked)
    for b in bounds:
        lines.append(f"  {b.level}: {_span(b.steps, '{:.3g}')} steps, "
                     f"{_span(b.output_bytes, 'B')} of histories, about "
                     f"{_span(b.seconds, 's')} on one worker, per run")
    if study.corner_indices:
        steps = _least(bounds, "steps").times(least, total)
        size = _least(bounds, "output_bytes").times(least, total)
        seconds = _least(bounds, "seconds").times(least, total)
        limit = checked[0].solver.max_output_size
        refused = "; the sweep refuses the study if they come to more" \
            if size.most > limit else ""
        lines.append(f"in all: {_span(steps, '{:.3g}')} steps, {_span(size, 'B')} of histories "
                     f"(solver.max_output_size: {si_text(limit, 'B')}{refused})")
        n = workers or os.cpu_count() or 1
        lines.append(f"estimate: about {clock_text(seconds.least / min(n, least))} to "
                     f"{clock_text(seconds.most / min(n, total))} on {counted(n, 'worker')} "
                     "(granchain.sweep.STEP_COST_S: docs/cli.md)")
    if stored.exists:
        lines.append(f"stored: the store holds {counted(len(stored.statuses), 'run')}; which of "
                     "this config's are among them, the sweep finds before it runs any")
    return lines


def _least(bounds, what: str):
    """The least and the most of ``what`` over every level's runs."""
    from granchain.sweep import Span

    spans = [getattr(b, what) for b in bounds]
    return Span(min(s.least for s in spans), max(s.most for s in spans))


def _span(span, unit: str) -> str:
    """'4.6e+04 to 3.1e+05', '1.2 MB to 8 MB', '0.5 s to 3.2 min': one value when equal."""
    def text(v: float) -> str:
        if unit == "s":
            return clock_text(v)
        if unit.startswith("{"):
            return unit.format(v)
        from granchain.config import si_text

        return si_text(v, unit)

    lo, hi = text(span.least), text(span.most)
    return lo if lo == hi else f"{lo} to {hi}"


def design_lines(uq, sens) -> list[str]:
    """An uncertainty section for listings: its design (samples, sampling and seed, or
    Saltelli's N, D and rows per scene), then each input's distribution as written, in the
    order of the unit cube's columns."""
    from granchain.units import counted

    d = uq.dimensions  # a per_bead input is one column per bead
    inputs = counted(len(uq.inputs), "input") + (
        f" ({counted(d, 'column')}: one per bead of a per_bead input)"
        if d != len(uq.inputs) else "")
    if sens is not None:
        order = "first order, total and second order" if sens.second_order else \
            "first order and total"
        form = "N (2D + 2)" if sens.second_order else "N (D + 2)"
        head = (f"uncertainty: {inputs}, Saltelli's design for Sobol' indices "
                f"({order}): N = {sens.samples}, D = {d}, {form} = "
                f"{counted(sens.rows(d), 'row')} per scene, seed {uq.seed}")
    else:
        head = (f"uncertainty: {inputs}, {counted(uq.samples, 'sample')} per "
                f"scene, sampling {uq.sampling}, seed {uq.seed}")
    return [head] + [f"  {inp.key}: {as_written(inp.typed)}" for inp in uq.inputs]


def as_written(value) -> str:
    """A value as a config writes it, in YAML's flow style and spelling: "{normal: [nominal,
    0.5 mm]}", true, null; never a Python repr."""
    from granchain.config import shown

    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {as_written(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(as_written(v) for v in value) + "]"
    return value if isinstance(value, str) else shown(value)


def _collapsed_note(cfg, collapsed: int) -> str:
    """Why ``collapsed`` rows of an ensemble repeat another row's run: the keys a row
    differs in do not enter its scene (most often a straight scene and an offset's draw)."""
    from granchain.study import OFFSET_KEY
    from granchain.units import counted

    seen: set[str] = set()
    straight = 0
    for scene in cfg.scenes:
        if scene.replica == 0:
            straight += scene.run_id in seen and scene.offset == 0
            seen.add(scene.run_id)
    uq = cfg.study.uncertainty if cfg.study is not None else None
    offset_drawn = uq is not None and OFFSET_KEY in uq.keys
    what = f"{counted(collapsed, 'row')} repeat{'s' * (collapsed == 1)} another row's run"
    if straight == collapsed and offset_drawn:
        return f"{what}: a straight scene ignores the offset's draw"
    return f"{what}: the keys they differ in do not enter their scenes"


def _stored_line(stored: PeekedStore, matrix, todo) -> str:
    """How many of the config's runs the store holds, by status, and what a resume runs."""
    from granchain.units import counted

    ids = [scene.run_id for scene in matrix]
    held = [stored.statuses[rid] for rid in ids if rid in stored.statuses]
    ok = held.count("ok")
    again = {scene.run_id for scene in todo}
    retried = sum(1 for rid in ids if rid in again and rid in stored.statuses)
    unreadable = sum(1 for rid in ids if rid in stored.unreadable)
    notes = [f"{retried:,} stored as failed, with --retry-failed"] if retried else []
    notes += [f"{unreadable:,} stored but unreadable"] if unreadable else []
    runs_again = f" ({', '.join(notes)})" if notes else ""
    return (f"stored: {len(held):,} of {counted(len(ids), 'run')} ({ok:,} ok, "
            f"{len(held) - ok:,} failed); a resume runs {len(todo):,}{runs_again}")


def clock_text(seconds: float) -> str:
    """A duration for an estimate: '0.5 s', '42 s', '3.2 min', '1.5 h', '79 d'."""
    if seconds < 60:
        return f"{seconds:.2g} s" if seconds < 10 else f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{seconds / 60:.2g} min"
    if seconds < 48 * 3600:
        return f"{seconds / 3600:.2g} h"
    days = seconds / 86400
    return f"{days:.2g} d" if days < 100 else f"{days:,.0f} d"


def _first_os_error(exc: BaseException) -> OSError:
    """The first of chained OS errors: a failed journal write, not the failed commit it
    caused on the way out (both are in the -v traceback)."""
    first = as_os_error(exc)
    while exc.__context__ is not None and as_os_error(exc.__context__) is not None:
        exc = exc.__context__
        first = as_os_error(exc)
    return first


@dataclass(frozen=True)
class PeekedStore:
    """A store as a sweep of it would find it, read without changing it (a dry run)."""

    exists: bool
    statuses: dict[str, str]  # run_id -> status of every run read in full (StoreWriter's)
    unreadable: frozenset[str]  # runs the store holds that cannot be read: they run again


def _peek_store(store: str) -> PeekedStore:
    """The statuses a StoreWriter would find, read-only: a run the store lists but cannot
    read in full (Store.unreadable_runs, checked as the writer checks it) is not stored, a
    sweep runs it again."""
    from granchain.store import Store

    if not Path(store).exists():
        return PeekedStore(False, {}, frozenset())
    s = Store(store)
    table = s.summary
    statuses = dict(zip(table["run_id"], table["status"], strict=True))
    unreadable = s.unreadable_runs()
    for rid in unreadable:
        statuses.pop(rid, None)
    return PeekedStore(True, statuses, frozenset(unreadable))
