"""granchain animate STORE RUN_ID -o FILE.gif|FILE.mp4: a run's stored state animated."""

from __future__ import annotations

import sys

import click

from granchain_cli.options import OneLineCommand, store_argument


@click.command("animate", cls=OneLineCommand)
@store_argument
@click.argument("run_id")
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False), required=True,
              help="The animation file: .gif, or .mp4 (H.264, the pinned imageio-ffmpeg's "
                   "ffmpeg).")
@click.option("--exaggeration", type=float, default=20.0, show_default=True,
              help="dem-fe: the guides' displacement is drawn times this (stated on "
                   "the frame).")
def command(store, run_id, out, exaggeration) -> None:
    """Animate one run's state histories (solver.state_sample_rate): the beads to scale,
    coloured by their larger contact normal force (N), dem-fe's guides deformed (the
    displacement exaggerated, the factor on the frame), the sensor force with a cursor.

    RUN_ID may be any unique prefix of a run id. One frame per t_state sample; prints the
    file written (written whole: a temporary file renamed).
    """
    from granchain.report.animation import write_animation

    click.echo(str(write_animation(store, run_id, out, progress=sys.stderr.isatty(),
                                    exaggeration=exaggeration)))
