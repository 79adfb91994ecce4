"""granchain show STORE [RUN_ID]: the summary table, or one run."""

from __future__ import annotations

import json
import math
import warnings
from typing import TYPE_CHECKING

import click

from granchain_cli.options import store_argument

if TYPE_CHECKING:
    import pandas as pd

    from granchain.quantities import Display

HEAD = ("status", "error", "model", "offset_m", "striker_mass_kg", "match_key")


def show_columns() -> tuple[tuple[str, Display], ...]:
    """(column, display) of the terminal summary: the run's, the quantities', the wall time
    (imported when used: the CLI starts without numpy)."""
    from granchain.quantities import QUANTITIES, Display

    return (
        ("run_id", Display("run_id", "{}")),
        ("offset_mm", Display("Δ mm", "{:.1f}")),
        ("striker_mass_g", Display("M g", "{:g}")),
        ("model", Display("model", "{}")),
        ("status", Display("status", "{}")),
        *((q.column, q.show) for q in QUANTITIES if q.show is not None),
        ("wall_time_s", Display("wall s", "{:.2f}")),
    )


def format_summary(table: pd.DataFrame) -> str:
    """The summary as an aligned plain-text table (NaN shown as '-')."""
    columns = show_columns()
    header = [d.header for _, d in columns]
    rows = [[d.cell(r[col], "-") for col, d in columns] for _, r in table.iterrows()]
    widths = [max(len(h), *(len(c[i]) for c in rows)) if rows else len(h)
              for i, h in enumerate(header)]
    text = ["  ".join(h.rjust(w) if i > 0 else h.ljust(w)
                      for i, (h, w) in enumerate(zip(header, widths, strict=True)))]
    text += ["  ".join(c.rjust(w) if i > 0 else c.ljust(w)
                       for i, (c, w) in enumerate(zip(cells, widths, strict=True)))
             for cells in rows]
    return "\n".join(text)


@click.command("show")
@store_argument
@click.argument("run_id", required=False)
def command(store, run_id) -> None:
    """Print the store's summary and what is missing or failed, or one run in full."""
    from granchain.quantities import PER_RUN
    from granchain.report.data import (
        completeness,
        current_analysis,
        newest_numerics,
        older_numerics_note,
        recomputed_note,
        summary_table,
    )
    from granchain.store import Store

    s = Store(store)
    if run_id is None:
        attrs, older = newest_numerics(s.run_attrs())
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the missing ratios are listed below instead
            table = summary_table(s, attrs)
        click.echo(format_summary(table) if len(table) else "(no runs stored)")
        click.echo("")
        for line in completeness(table, attrs).lines():
            click.echo(line)
        if older:
            click.echo(older_numerics_note(older))
        if table.attrs["recomputed"]:
            click.echo(recomputed_note(table.attrs["recomputed"]))
        for w in table.attrs.get("warnings", []):
            click.echo(f"warning: {w}")
        return
    run = s.run(run_id)
    attrs, recomputed = current_analysis(s, {run_id: run.attrs})
    attrs = dict(attrs[run_id])
    scene = json.loads(attrs.pop("scene", "{}") or "{}")
    attrs.pop("config", None)
    click.echo(f"run {run_id}")
    for key in HEAD:
        if key in attrs and (key != "error" or attrs[key]):
            click.echo(f"  {key}: {attrs.pop(key)}")
    if recomputed:
        click.echo(f"note: {recomputed_note(recomputed)}")
    click.echo("derived:")
    for q in PER_RUN:  # in the column's unit, named without the stored unit when rescaled
        v = float(attrs.pop(q.name, math.nan))
        text = "-" if not math.isfinite(v) else f"{v * q.column_scale:.6g}"
        label = q.name.rsplit("_", 1)[0] if q.column_scale != 1.0 else q.name
        unit = "" if q.column_unit == "1" else f" {q.column_unit}"
        click.echo(f"  {label}: {text}{unit}")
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
