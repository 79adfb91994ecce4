"""granchain show STORE [RUN_ID]: the summary table, or one run.

A run is chosen by a unique prefix of its id, or by ``--offset`` and ``--mass`` (units as
the config reads them); ``--format csv|json`` prints the same data for programs.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import click

from granchain_cli.options import OneLineCommand, UsageLine, store_argument

if TYPE_CHECKING:
    import pandas as pd

    from granchain.quantities import Display
    from granchain.store import Store

HEAD = ("status", "error", "model", "offset_m", "striker_mass_kg", "match_key")
STUDY_FORMAT = "{:.4g}"  # a study column's SI value in the terminal table
FORMATS = ("table", "csv", "json")


def _quantity(kind: str):
    """A click callback reading a length or mass as the config does (granchain.units)."""

    def convert(ctx, param, value):
        if value is None:
            return None
        from granchain.units import UnitError, to_si

        try:
            return to_si(value, kind)
        except UnitError as exc:
            example = "40.5mm" if kind == "length" else "14.1g"
            raise click.BadParameter(f"{exc} (e.g. {example})") from None

    return convert


def selection_options(command):
    """--offset, --mass and --replica: a run by its point in the matrix."""
    command = click.option("--replica", type=click.IntRange(min=0), default=None,
                           help="With --offset and --mass: the replica number (default 0: "
                                "the configured scene).")(command)
    command = click.option("--mass", callback=_quantity("mass"), metavar="MASS",
                           help="Striker mass, e.g. 14.1g (a bare number is in kg).")(command)
    return click.option("--offset", callback=_quantity("length"), metavar="LENGTH",
                        help="Offset Δ, e.g. 40.5mm (a bare number is in m).")(command)


def check_replica(command: str, replica: int | None, offset: float | None,
                  mass: float | None) -> int:
    """The replica number (0 when not given); --replica without both --offset and --mass
    (with RUN_ID, or filtering the summary) chose nothing and was ignored: one line."""
    if replica is not None and (offset is None or mass is None):
        raise UsageLine(f"granchain {command}: --replica {replica}: expected with both "
                        "--offset and --mass (it chooses a replica of their point), got it "
                        f"without them (see: granchain {command} --help)")
    return replica or 0


def pick_run(store: Store, command: str, run_id: str | None, offset: float | None,
             mass: float | None, replica: int | None) -> str:
    """The run id a command's RUN_ID prefix or --offset/--mass choose (one line if not one)."""
    from granchain.report.data import select_run

    if run_id is not None and (offset is not None or mass is not None):
        raise UsageLine(f"granchain {command}: give RUN_ID or --offset/--mass, not both "
                        f"(see: granchain {command} --help)")
    return select_run(store, run_id, offset, mass, check_replica(command, replica, offset,
                                                                 mass))


def show_columns(study: Sequence[tuple[str, str, bool]] = ()
                 ) -> tuple[tuple[str, Display], ...]:
    """(column, display) of the terminal summary: the run's, a study's (``study``: column,
    unit, whether numeric; headed by the dotted key and its SI unit), the quantities', the
    wall time (imported when used: the CLI starts without numpy)."""
    from granchain.quantities import QUANTITIES, Display

    return (
        ("run_id", Display("run_id", "{}")),
        ("offset_mm", Display("Δ mm", "{:.1f}")),
        ("striker_mass_g", Display("M g", "{:g}")),
        *((col, Display(f"{col} {unit}".strip(), STUDY_FORMAT if numeric else "{}"))
          for col, unit, numeric in study),
        ("model", Display("model", "{}")),
        ("status", Display("status", "{}")),
        *((q.column, q.show) for q in QUANTITIES if q.show is not None),
        ("wall_time_s", Display("wall s", "{:.2f}")),
    )


def study_columns(table: pd.DataFrame, attrs: dict[str, dict]) -> list[tuple[str, str, bool]]:
    """(column, SI unit, numeric) of the study columns of ``table`` (granchain.store.
    axis_columns of ``attrs``): each axis and drawn key, then sample where an ensemble is."""
    from granchain.store import axis_columns

    columns = axis_columns(attrs)
    units = columns.attrs["units"]
    out = []
    for col in columns.columns[1:]:
        if col == "sample" and not (table[col] >= 0).any():
            continue
        out.append((col, units.get(col, ""), table[col].dtype.kind in "fiu"))
    return out


def format_summary(table: pd.DataFrame, study: Sequence[tuple[str, str, bool]] = ()) -> str:
    """The summary as an aligned plain-text table (NaN shown as '-'), with ``study``'s
    columns (``study_columns``) after the offset and striker mass."""
    columns = show_columns(study)
    header = [d.header for _, d in columns]
    records = table[[col for col, _ in columns]].to_dict(orient="records")  # no attrs copied
    rows = [[d.cell(r[col], "-") for col, d in columns] for r in records]
    widths = [max(len(h), *(len(c[i]) for c in rows)) if rows else len(h)
              for i, h in enumerate(header)]
    text = ["  ".join(h.rjust(w) if i > 0 else h.ljust(w)
                      for i, (h, w) in enumerate(zip(header, widths, strict=True)))]
    text += ["  ".join(c.rjust(w) if i > 0 else c.ljust(w)
                       for i, (c, w) in enumerate(zip(cells, widths, strict=True)))
             for cells in rows]
    return "\n".join(text)


def version_text(attrs: dict) -> str:
    """The versions a store or a run recorded (granchain.store.VERSION_KEYS, in order), as
    one line: "granchain 0.1.0, numerics 4, ..., h5py 3.16.0"; a key the writer did not
    record (stores before it was added) reads "not recorded"."""
    from granchain.store import VERSION_KEYS

    names = {"kernel_source_hash": "kernel", "run_id_version": "run ids"}
    return ", ".join(f"{names.get(key, key.removesuffix('_version'))} "
                     f"{attrs.get(key, 'not recorded')}" for key in VERSION_KEYS)


def version_lines(root: dict, runs: dict[str, dict]) -> list[str]:
    """The summary's lines on versions: the store's (its root, the last writer of the index
    or the file; none when no index could be read), then each set of versions its runs were
    written with, with its count."""
    from collections import Counter

    from granchain.store import VERSION_KEYS

    lines = [f"store written with: {version_text(root)}"] \
        if any(key in root for key in VERSION_KEYS) else []
    sets = Counter(version_text(a) for a in runs.values())
    if len(sets) == 1:
        ((text, n),) = sets.items()
        lines.append(f"runs written with ({n} run(s)): {text}")
    elif sets:
        lines.append(f"runs written with ({len(sets)} sets of versions):")
        lines += [f"  {n} run(s): {text}" for text, n in sorted(sets.items(),
                                                                key=lambda kv: -kv[1])]
    return lines


def plain(value: Any) -> Any:
    """A value as JSON holds it: numpy scalars as Python numbers, NaN and inf as null."""
    if hasattr(value, "item") and not isinstance(value, (list, dict, str)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def echo_json(value: Any) -> None:
    click.echo(json.dumps(plain(value), indent=2, ensure_ascii=False, allow_nan=False))


@click.command("show", cls=OneLineCommand)
@store_argument
@click.argument("run_id", required=False)
@selection_options
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="table",
              show_default=True,
              help="table: for reading; csv: summary.csv's columns; json: the same as "
                   "records (one run: every attribute, warning and history shape).")
def command(store, run_id, offset, mass, replica, fmt) -> None:
    """Print the store's summary and what is missing or failed, or one run in full.

    RUN_ID may be any unique prefix of a run id; --offset and --mass together choose one
    run by its point in the matrix, either alone filters the summary.
    """
    from granchain.store import Store

    if run_id is None:
        check_replica("show", replica, offset, mass)
    with Store(store) as s:
        if run_id is None and (offset is None or mass is None):
            _summary(s, offset, mass, fmt)
        else:
            _one_run(s, pick_run(s, "show", run_id, offset, mass, replica), fmt)


def _summary(s: Store, offset: float | None, mass: float | None, fmt: str) -> None:
    from granchain.report.data import (
        completeness,
        newest_numerics,
        nothing_selected,
        older_numerics_note,
        recomputed_note,
        select_runs,
        summary_table,
        warning_groups,
        warnings_count_line,
    )
    from granchain.store import StoreError, with_axis_columns

    attrs, older = newest_numerics(s.run_attrs())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the missing ratios are listed below instead
        table = with_axis_columns(summary_table(s, attrs), attrs)
    study = study_columns(table, attrs)
    shown = select_runs(table, offset, mass, None) if offset is not None or mass is not None \
        else table
    if len(table) and not len(shown):  # a filter at no stored point: not "(no runs stored)"
        raise StoreError(nothing_selected(s.path, table, offset, mass, None))
    if fmt == "csv":
        click.echo(shown.to_csv(index=False), nl=False)
        return
    if fmt == "json":
        echo_json(shown.to_dict(orient="records"))
        return
    variants = table.attrs["variants"]
    for label in variants.order or ("",):  # each parameter variant on its own
        rows = shown[shown["variant"] == label]
        if label:
            click.echo(f"{label}:")
        click.echo(format_summary(rows, study) if len(rows) else "(no runs stored)")
        click.echo("")
    for line in completeness(table, attrs).lines():
        click.echo(line)
    if older:
        click.echo(older_numerics_note(older))
    if table.attrs["recomputed"]:
        click.echo(recomputed_note(table.attrs["recomputed"]))
    for w in table.attrs.get("warnings", []):
        click.echo(f"warning: {w}")
    click.echo(warnings_count_line(table))
    for group in warning_groups(table, attrs):
        click.echo(f"  {group.line()}")
    for line in version_lines(s.attrs(), s.run_attrs()):
        click.echo(line)


def _one_run(s: Store, run_id: str, fmt: str) -> None:
    from granchain.quantities import PER_RUN
    from granchain.report.data import current_analysis, recomputed_note

    run = s.run(run_id)
    attrs, recomputed = current_analysis(s, {run_id: run.attrs})
    attrs = dict(attrs[run_id])
    scene = json.loads(attrs.pop("scene", "{}") or "{}")
    attrs.pop("config", None)
    run_warnings = run.warnings
    attrs.pop("warnings", None)
    if fmt == "csv":
        click.echo(_run_row(s, run_id).to_csv(index=False), nl=False)
        return
    if fmt == "json":
        derived = {q.name: attrs.pop(q.name, math.nan) for q in PER_RUN}
        histories = {k: {"units": run.units.get(k, ""), "shape": list(run.arrays[k].shape),
                         "time_base": run.time_bases.get(k, "")} for k in sorted(run.arrays)}
        payload = {"run_id": run_id, "derived": derived, "warnings": run_warnings,
                   "attrs": attrs, "scene": scene, "histories": histories}
        if run.probes is not None:
            from granchain.probes import table_rows
            from granchain.quantities import current_probe_table
            payload["probes"] = table_rows(current_probe_table(run))
        from granchain.quantities import run_wave_profile
        wave = run_wave_profile(run)
        if wave is not None:  # the leading pulse contact by contact (docs/model.md §19)
            payload["wave"] = wave.rows()
        echo_json(payload)
        return
    click.echo(f"run {run_id}")
    for key in HEAD:
        if key in attrs and (key != "error" or attrs[key]):
            click.echo(f"  {key}: {attrs.pop(key)}")
    variant = _variant_of(s, run_id)
    if variant:
        click.echo(f"  variant: {variant}")
    if recomputed:
        click.echo(f"note: {recomputed_note(recomputed)}")
    if run_warnings:
        click.echo(f"warnings ({len(run_warnings)}):")
        for message in run_warnings:
            click.echo(f"  {message}")
    else:
        click.echo("warnings: none")
    click.echo("derived:")
    for q in PER_RUN:  # in the column's unit, named without the stored unit when rescaled
        v = float(attrs.pop(q.name, math.nan))
        text = "-" if not math.isfinite(v) else f"{v * q.column_scale:.6g}"
        label = q.name.rsplit("_", 1)[0] if q.column_scale != 1.0 else q.name
        unit = "" if q.column_unit == "1" else f" {q.column_unit}"
        click.echo(f"  {label}: {text}{unit}")
    if run.probes is not None:  # config sensors: (docs/model.md, "Force probes")
        from granchain.quantities import current_probe_table, probe_table_lines
        click.echo("probes:")
        for line in probe_table_lines(current_probe_table(run)):
            click.echo(f"  {line}")
    from granchain.energy import format_by_contact  # its attributes leave "run:"
    from granchain.store import VERSION_KEYS
    click.echo(format_by_contact(attrs), nl=False)
    click.echo(f"versions: {version_text(attrs)}")
    for key in VERSION_KEYS:
        attrs.pop(key, None)
    click.echo("run:")
    for key in sorted(attrs):
        click.echo(f"  {key}: {attrs[key]}")
    click.echo("scene: " + json.dumps(scene, indent=2, sort_keys=True))
    if run.arrays:
        click.echo("histories:")
        for k in sorted(run.arrays):
            base = run.time_bases.get(k)
            click.echo(f"  {k} [{run.units.get(k, '')}] {run.arrays[k].shape}"
                       + (f" on {base}" if base else ""))
    else:
        click.echo("histories: none stored")


def _variant_of(s: Store, run_id: str) -> str:
    """The run's parameter variant among the store's runs of its version ("": one set)."""
    from granchain.report.data import newest_numerics
    from granchain.report.variants import find_variants

    attrs = s.run_attrs()
    newest = newest_numerics(attrs)[0]
    return find_variants(newest if run_id in newest else attrs).labels.get(run_id, "")


def _run_row(s: Store, run_id: str) -> pd.DataFrame:
    """The summary.csv row of one run (its own version's table when of older numerics)."""
    from granchain.report.data import newest_numerics, summary_table
    from granchain.store import with_axis_columns

    attrs = s.run_attrs()
    newest = newest_numerics(attrs)[0]
    chosen = newest if run_id in newest else {run_id: attrs[run_id]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table = with_axis_columns(summary_table(s, chosen), chosen)
    return table[table["run_id"] == run_id]
