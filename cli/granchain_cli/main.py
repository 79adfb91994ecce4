"""The ``granchain`` command: one click group, one module per command."""

from __future__ import annotations

import errno
import signal
import sys
import traceback
from itertools import takewhile

import click

from granchain import __version__
from granchain.errors import GranchainError
from granchain_cli.options import (
    CONTEXT_SETTINGS,
    OneLineGroup,
    as_os_error,
    one_line,
    os_error_text,
)
from granchain_cli.stopping import tell

VERBOSE_FLAGS = ("-v", "--verbose")


def fail(exc: GranchainError | OSError | RuntimeError, verbose: bool) -> None:
    """A user error, or an operating-system error (a read-only folder, a full disk: 'PATH:
    cause'): one line on stderr and exit 2; with -v the full traceback before it."""
    if verbose:
        click.echo("".join(traceback.format_exception(exc)), err=True, nl=False)
    text = str(exc) if isinstance(exc, GranchainError) else os_error_text(as_os_error(exc))
    click.echo(f"granchain: error: {one_line(text)}", err=True)
    sys.exit(2)


def _not_ours(exc: OSError | RuntimeError) -> bool:
    """Left to click, or to a traceback: stdout closed by its reader (``granchain show ... |
    head``: click's own quiet case), and a RuntimeError that is no OS error (a bug)."""
    os_error = as_os_error(exc)
    return os_error is None or os_error.errno == errno.EPIPE


class Group(OneLineGroup):
    """Turns every GranchainError, every OSError, and every bad argument, into one line on
    stderr and exit code 2 (no traceback, no usage dump)."""

    def main(self, args=None, *rest, **kwargs):
        argv = list(sys.argv[1:] if args is None else args)
        try:
            return super().main(argv, *rest, **kwargs)
        except (GranchainError, OSError, RuntimeError) as exc:  # -v is read by hand here
            if not isinstance(exc, GranchainError) and _not_ours(exc):
                raise
            fail(exc, any(a in VERBOSE_FLAGS for a in takewhile(lambda a: a.startswith("-"),
                                                                  argv)))

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            # Ctrl-C in any command: 130, as a shell reports a process SIGINT ended (sweep
            # and calibrate commit their store first: stopping.py). Every output is written
            # whole or not at all (granchain.output_files), so nothing partial is left.
            tell("\ninterrupted")
            sys.exit(128 + signal.SIGINT)
        except (GranchainError, OSError, RuntimeError) as exc:
            if not isinstance(exc, GranchainError) and _not_ours(exc):
                raise
            fail(exc, bool(ctx.params.get("verbose")))


@click.group(cls=Group, context_settings=CONTEXT_SETTINGS, invoke_without_command=True)
@click.version_option(__version__, prog_name="granchain")
@click.option("-v", "--verbose", is_flag=True,
              help="On an error, print the full traceback before the one-line message "
                   "(for bug reports): granchain -v sweep ...")
@click.pass_context
def cli(ctx: click.Context, verbose: bool) -> None:
    """Impacts on chains of spheres in straight and curved elastic guides."""
    if ctx.invoked_subcommand is None:  # `granchain` alone asks what there is: not an error
        click.echo(ctx.get_help())


def _register() -> None:
    from granchain_cli import (
        animate,
        calibrate,
        compare,
        converge,
        export,
        plot,
        report,
        show,
        store,
        sweep,
    )

    for module in (sweep, report, show, store, converge, export, compare, plot, calibrate,
                   animate):
        cli.add_command(module.command)


_register()
