"""granchain show STORE [RUN_ID]: the summary table, or one run."""

from __future__ import annotations

import json

import click
from granchain_cli.options import store_argument


@click.command("show")
@store_argument
@click.argument("run_id", required=False)
def command(store, run_id) -> None:
    """Print the store's summary, or one run's parameters and derived values."""
    import pandas as pd

    from granchain.report import summary_table
    from granchain.store import Store

    s = Store(store)
    if run_id is None:
        table = summary_table(s)
        with pd.option_context("display.max_rows", None, "display.width", 200):
            click.echo(table.drop(columns=["dt_s", "n_steps"]).to_string(index=False))
        return
    run = s.run(run_id)
    attrs = dict(run.attrs)
    scene = json.loads(attrs.pop("scene"))
    attrs.pop("config", None)
    for key in sorted(attrs):
        click.echo(f"{key}: {attrs[key]}")
    click.echo("scene: " + json.dumps(scene, indent=2, sort_keys=True))
    click.echo("histories: " + ", ".join(f"{k} [{run.units[k]}] {run.arrays[k].shape}"
                                         for k in sorted(run.arrays)))
