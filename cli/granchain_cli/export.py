"""granchain export STORE RUN_ID --csv FILE: one run's time histories as CSV."""

from __future__ import annotations

import click

from granchain_cli.options import store_argument


@click.command("export")
@store_argument
@click.argument("run_id")
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False), required=True,
              help="CSV file for the histories on t; histories on another time base (the "
                   "guide's t_guide) go to FILE's stem + .<base>.csv beside it.")
def command(store, run_id, csv_path) -> None:
    """Write RUN_ID's time histories (t and every stored history) as CSV.

    Columns are headed 'name [unit]'; a 2-D history such as contact_forces gives one column
    per contact, 'name[j] [unit]'. Slower time bases are not interpolated: they get their
    own file.
    """
    from granchain.report.export import export_csv

    for path in export_csv(store, run_id, csv_path):
        click.echo(str(path))
