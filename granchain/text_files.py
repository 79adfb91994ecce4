"""A text file a user gives (a config, measured data, its sidecar), read once at the
boundary: a directory, a device or other special file, a missing file, one too big and one
that is not UTF-8 text are each refused in one line naming the file."""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path

# what a path that exists and is neither a regular file nor a directory is, in a message
_SPECIAL = ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
            (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"))


def special_file(path: str | Path) -> str | None:
    """'a character device', 'a FIFO (named pipe)' ... when ``path`` (its symlinks followed)
    is neither a regular file nor a directory; None when it is one of those or is missing.
    Reading such a file blocks (a FIFO) or never ends (/dev/zero): say what it is instead."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None  # missing, unreadable: the caller's own check says so
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    return next((what for test, what in _SPECIAL if test(mode)), "not a regular file")


@dataclass(frozen=True)
class TextFile:
    """A kind of text file, as its messages name it."""

    name: str  # "config file": "P: a directory, not a config file", "P: config file not found"
    limit: int  # bytes: larger is refused
    sized_as: str = ""  # "P: 1.1 MB, more than a <sized_as> can be (1 MB)"; default: name
    hint: str = ""  # after the directory message: " (give a YAML file, e.g. ...)"
    not_text: str = "not a UTF-8 text file"  # "P: <not_text>"


def read_text_file(path: str | Path, kind: TextFile, error: type[Exception]) -> str:
    """The text of the file at ``path`` (UTF-8, a byte-order mark dropped); ``error`` (one
    line, the messages of ``kind``) when it cannot be that."""
    p = Path(path)
    if p.is_dir():
        raise error(f"{p}: a directory, not a {kind.name}{kind.hint}")
    special = special_file(p)
    if special is not None:
        raise error(f"{p}: {special}, not a {kind.name}{kind.hint}")
    if not p.is_file():
        raise error(f"{p}: {kind.name} not found")
    size = p.stat().st_size
    if size > kind.limit:
        raise error(f"{p}: {size / 1e6:.3g} MB, more than a {kind.sized_as or kind.name} can "
                    f"be ({kind.limit / 1e6:g} MB)")
    try:
        return p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise error(f"{p}: {kind.not_text}") from None
