"""Options shared by several commands."""

from __future__ import annotations

import click

from granchain.errors import GranchainError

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


class UsageLine(GranchainError):
    """A bad command-line argument, reported like any user error: one line, exit 2."""


def _one_line(ctx_name: str, exc: click.UsageError) -> UsageLine:
    cmd = exc.ctx.command_path if exc.ctx is not None else ctx_name
    return UsageLine(f"{cmd}: {exc.format_message()} (see: {cmd} --help)")


class OneLineCommand(click.Command):
    """A command whose argument errors end as one line (click prints usage + error)."""

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.UsageError as exc:
            raise _one_line(info_name or self.name, exc) from None


class OneLineGroup(click.Group):
    command_class = OneLineCommand

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.UsageError as exc:
            raise _one_line(info_name or self.name, exc) from None

    def resolve_command(self, ctx, args):
        try:
            return super().resolve_command(ctx, args)
        except click.UsageError as exc:
            raise _one_line(ctx.command_path, exc) from None


def one_line(message: str) -> str:
    """A user error as exactly one line, whatever text (a YAML key with a newline) it quotes."""
    return " ".join(message.replace("\r", "\n").split("\n")).strip()
