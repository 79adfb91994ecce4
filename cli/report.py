"""granchain report STORE: summary.csv and figures."""

from __future__ import annotations

from pathlib import Path

import click
from granchain_cli.options import store_argument


@click.command("report")
@store_argument
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Report folder (default: reports/<store name>/).")
def command(store, out_dir) -> None:
    """Write summary.csv and PNG figures for the runs in STORE."""
    from granchain.report import write_report

    out_dir = out_dir or str(Path("reports") / Path(store).stem)
    written = write_report(store, out_dir)
    for name, path in written.items():
        click.echo(f"{name}: {path}")
