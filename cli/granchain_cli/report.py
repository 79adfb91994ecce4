"""granchain report STORE: summary.csv, PNG figures and report.md."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import click

from granchain_cli.options import store_argument


@click.command("report")
@store_argument
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Report folder (default: reports/<store name>/).")
@click.option("--x", "x", metavar="KEY", default=None,
              help="Draw the energy, energy ratio and deflection figures against KEY: "
                   "offset, striker.mass (the default) or a dotted config key the runs "
                   "differ in (a matrix axis, a parameter variant's key).")
@click.option("--series", metavar="KEY", default=None,
              help="One line per value of KEY (default: offset).")
@click.option("--facet", metavar="KEY", default=None,
              help="One panel per value of KEY (default: one panel).")
def command(store, out_dir, x, series, facet) -> None:
    """Write summary.csv, PNG figures and report.md for the runs in STORE.

    Works on a partial store (a sweep still running or stopped): report.md lists the
    planned runs that are missing and the failed runs with their errors. An ensemble
    (an uncertainty: section) draws each quantity's mean, its standard deviation as error
    bars and its 5-95 % band, and writes ensemble.csv.
    """
    from granchain.report import write_report

    out_dir = out_dir or str(Path("reports") / Path(store).stem)
    notes: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        written = write_report(store, out_dir, notes, x, series, facet)  # names what failed
    for line in _one_per_kind([str(w.message) for w in caught]):
        click.echo(f"warning: {line}", err=True)
    for line in notes:  # what report.md says first: variants, runs with warnings
        click.echo(f"note: {line}", err=True)
    for name, path in written.items():
        click.echo(f"{name}: {path}")


# what granchain.report.data says of each damaged run its figures would have drawn
GAP = re.compile(r"^(?P<store>.*): run (?P<rid>[0-9a-f]{16}) cannot be read \((?P<why>.*)\); "
                 r"see what can be saved with: granchain store check .*; left out of the "
                 r"figures$")


def _one_per_kind(messages: list[str]) -> list[str]:
    """The warnings, those of damaged runs left out of the figures merged into one line (a
    count and the first ids; the full list: granchain store check)."""
    from granchain.store import listing

    gaps = [m for m in map(GAP.match, messages) if m]
    out = [m for m in messages if not GAP.match(m)]
    if gaps:
        ids = sorted({g["rid"] for g in gaps})
        store = gaps[0]["store"]
        out.append(f"{store}: {len(ids)} run(s) cannot be read ({listing(ids, 4)}; "
                   f"{gaps[0]['rid']}: {gaps[0]['why']}): left out of the figures; see what "
                   f"can be saved with: granchain store check {store}")
    return out
