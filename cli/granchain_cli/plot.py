"""granchain plot STORE RUN_ID... [--quantity Q] [-o FILE]: runs' histories as a figure."""

from __future__ import annotations

import click

from granchain.histories import plot_choices
from granchain_cli.options import OneLineCommand, store_argument

# the histories' declarations name them (granchain.histories: cheap, no numpy)
QUANTITY_CHOICES = tuple(plot_choices())


@click.command("plot", cls=OneLineCommand)
@store_argument
@click.argument("run_ids", nargs=-1, required=True)
@click.option("--quantity", type=click.Choice(QUANTITY_CHOICES), default=None,
              help="The history to draw (energy: every energy_* history) "
                   "[default: sensor_force].")
@click.option("--space-time", "space_time", is_flag=True,
              help="Draw each run's space-time diagram instead: every contact's force "
                   "against the contact's index and time, a panel per run, with the wave "
                   "analysis's fitted arrival line (from contact_forces, which every "
                   "level stores).")
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False), default=None,
              help="Figure file, its format from its suffix: one matplotlib writes (.png, "
                   ".pdf, .svg, .jpeg, ...; another is refused), none: .png is appended "
                   "(default: reports/<store>/plot-<quantity or space-time>-<run id>.png).")
def command(store, run_ids, quantity, space_time, out) -> None:
    """Draw one run's history, or an overlay of several runs.

    RUN_ID may be any unique prefix of a run id. Time in ms, forces in N, the guide
    deflection in mm, energies in mJ; the legend names each run by its offset, striker
    mass, its matrix axis and zip values that differ among the runs drawn, and the other
    keys the runs differ in. Prints the file written (written whole: a temporary file
    renamed). --space-time: contact force against contact index and time (ms), one panel
    per run titled by its label and level, on one colour scale (N).
    """
    from granchain.report.runs import SPACE_TIME, PlotError, write_run_figure

    if space_time and quantity is not None:
        raise PlotError(f"--space-time draws the contact forces: drop --quantity {quantity}")
    click.echo(str(write_run_figure(store, list(run_ids),
                                    SPACE_TIME if space_time else quantity or "sensor_force",
                                    out)))
