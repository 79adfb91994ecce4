"""The ``granchain`` command: one click group, one module per command."""

from __future__ import annotations

import sys

import click

from granchain import __version__
from granchain.errors import GranchainError
from granchain_cli.options import OneLineGroup, one_line


class Group(OneLineGroup):
    """Turns every GranchainError, and every bad argument, into one line on stderr and exit
    code 2 (no traceback, no usage dump)."""

    def main(self, *args, **kwargs):
        try:
            return super().main(*args, **kwargs)
        except GranchainError as exc:
            click.echo(f"granchain: error: {one_line(str(exc))}", err=True)
            sys.exit(2)

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except GranchainError as exc:
            click.echo(f"granchain: error: {one_line(str(exc))}", err=True)
            sys.exit(2)


@click.group(cls=Group)
@click.version_option(__version__, prog_name="granchain")
def cli() -> None:
    """Impacts on chains of spheres in straight and curved elastic guides."""


def _register() -> None:
    from granchain_cli import converge, export, report, show, store, sweep

    for module in (sweep, report, show, store, converge, export):
        cli.add_command(module.command)


_register()
