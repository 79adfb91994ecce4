"""Options shared by several commands, and the one error style of every command."""

from __future__ import annotations

import errno
import os
import re
from pathlib import Path

import click

from granchain.errors import GranchainError

# `-h` works wherever `--help` does: subcommands inherit the group's context settings.
CONTEXT_SETTINGS = {"help_option_names": ["-h", "--help"]}

set_option = click.option(
    "--set", "overrides", multiple=True, metavar="KEY=VALUE",
    help="Override a config key (dotted KEY, VALUE parsed as YAML). Repeatable.",
)

workers_option = click.option(
    "--workers", "-j", type=click.IntRange(min=1), default=None,
    help="Worker processes (default: all cores).",
)


def executor_options(command):
    """--workers/-j, --executor and --scheduler: where and on how many workers runs execute
    (granchain.executors); check them with ``check_executor``."""
    from granchain.executors import EXECUTORS

    command = click.option(
        "--scheduler", default=None, metavar="ADDRESS",
        help="dask scheduler address, e.g. tcp://host:8786 (with --executor dask; without "
             "it a local dask cluster is started).")(command)
    command = click.option("--executor", type=click.Choice(list(EXECUTORS)), default="pool",
                           show_default=True, help="Where runs execute.")(command)
    return workers_option(command)


def check_executor(command: str, executor: str, scheduler: str | None) -> None:
    """A --scheduler without --executor dask is refused (one line naming ``command``)."""
    if scheduler and executor != "dask":
        raise UsageLine(f"granchain {command}: --scheduler is only used with --executor dask")


wait_option = click.option(
    "--wait", is_flag=True,
    help="When another sweep is writing the store, wait for it instead of refusing.",
)


class StoreFile(click.ParamType):
    """The path of an HDF5 store: a file, existing or not; a directory is refused by name."""

    name = "store"

    def convert(self, value, param, ctx) -> str:
        path = os.fspath(value)
        if os.path.isdir(path) or path.endswith(("/", os.sep)):
            self.fail(f"expected an HDF5 store file (such as results/paper.h5), got the "
                      f"directory {path!r}", param, ctx)
        if os.path.exists(path) and not os.access(path, os.R_OK):
            raise GranchainError(f"{path}: cannot read the store ({os.strerror(errno.EACCES)})")
        return path


store_argument = click.argument("store", type=StoreFile())


class UsageLine(GranchainError):
    """A bad command-line argument, reported like any user error: one line, exit 2."""


def _one_line(ctx_name: str, exc: click.UsageError) -> UsageLine:
    cmd = exc.ctx.command_path if exc.ctx is not None else ctx_name
    return UsageLine(f"{cmd}: {exc.format_message()} (see: {cmd} --help)")


def _help_and_exit(exc: click.exceptions.NoArgsIsHelpError) -> None:
    """A group given no command: its help on stdout, exit 0 (asking is not an error)."""
    click.echo(exc.ctx.get_help(), color=exc.ctx.color)
    raise click.exceptions.Exit(0)


class OneLineCommand(click.Command):
    """A command whose argument errors end as one line (click prints usage + error)."""

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.UsageError as exc:
            raise _one_line(info_name or self.name, exc) from None


class OneLineGroup(click.Group):
    """A group whose own argument errors, and those of every command under it (whatever
    their class), end as one line; given no command it prints its help."""

    command_class = OneLineCommand

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.exceptions.NoArgsIsHelpError as exc:
            _help_and_exit(exc)
        except click.UsageError as exc:
            raise _one_line(info_name or self.name, exc) from None

    def resolve_command(self, ctx, args):
        try:
            return super().resolve_command(ctx, args)
        except click.UsageError as exc:
            raise _one_line(ctx.command_path, exc) from None

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except click.UsageError as exc:  # a plain click.Command's arguments, or "Missing command"
            raise _one_line(ctx.command_path, exc) from None


def one_line(message: str) -> str:
    """A user error as exactly one line, whatever text (a YAML key with a newline) it quotes."""
    return " ".join(message.replace("\r", "\n").split("\n")).strip()


def echo_config_warnings(warnings: tuple[str, ...] | list[str]) -> None:
    """A config's warnings, each once and on its own line, on stderr (before anything runs)."""
    for warning in dict.fromkeys(warnings):
        click.echo(f"warning: {one_line(warning)}", err=True)


# HDF5 names the file inside the message text of the OSError h5py raises (its ``filename``
# is None): "... (unable to open file: name = 'x.h5', errno = 13, ...)", "filename = 'x.h5'".
_HDF5_FILE_NAME = re.compile(r"\b(?:file)?name = '([^']*)'")


_HDF5_ERRNO = re.compile(r"\berrno = (\d+)")


def as_os_error(exc: BaseException) -> OSError | None:
    """``exc`` as the OSError it is: an OSError, or the RuntimeError h5py raises for a failed
    write inside HDF5 (a copy, a flush, a close: "... errno = 28, error message = ..."); None
    for anything else."""
    if isinstance(exc, OSError):
        return exc
    if isinstance(exc, RuntimeError):
        found = _HDF5_ERRNO.search(str(exc))
        if found and int(found.group(1)):
            return OSError(int(found.group(1)), str(exc))
    return None


def os_error_text(exc: OSError) -> str:
    """An operating-system error as 'PATH: cause' (the cause as strerror gives it), for any
    OSError: Python's own, and h5py's (whose path is only in its message)."""
    path = exc.filename
    if path is None:
        found = _HDF5_FILE_NAME.search(str(exc))
        path = found.group(1) if found else None
    path = None if path is None else os.fsdecode(path) if isinstance(path, bytes) else str(path)
    if exc.errno:
        cause = os.strerror(exc.errno)
    else:
        cause = exc.strerror or one_line(str(exc)) or type(exc).__name__
    if path is None:
        return cause
    if exc.errno in (errno.ENOTDIR, errno.EEXIST):
        blocker = _file_in_the_way(Path(path))
        if blocker == Path(path):
            return f"{path}: is a file, not a folder"
        if blocker is not None:
            return f"{path}: {blocker} is a file, not a folder"
    if exc.filename2 is not None:
        return f"{path} -> {os.fsdecode(exc.filename2)}: {cause}"
    return f"{path}: {cause}"


def _file_in_the_way(path: Path) -> Path | None:
    """The file (not folder) standing where ``path`` needs a folder: ``path`` itself or an
    ancestor; None if there is none."""
    for candidate in (path, *path.parents):
        if candidate.exists():
            return None if candidate.is_dir() else candidate
    return None
