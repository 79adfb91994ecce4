"""Options shared by several commands."""

from __future__ import annotations

import click

set_option = click.option(
    "--set", "overrides", multiple=True, metavar="KEY=VALUE",
    help="Override a config key (dotted KEY, VALUE parsed as YAML). Repeatable.",
)

workers_option = click.option(
    "--workers", "-j", type=click.IntRange(min=1), default=None,
    help="Worker processes (default: all cores).",
)

wait_option = click.option(
    "--wait", is_flag=True,
    help="When another sweep is writing the store, wait for it instead of refusing.",
)

store_argument = click.argument(
    "store", type=click.Path(dir_okay=False, path_type=str),
)
