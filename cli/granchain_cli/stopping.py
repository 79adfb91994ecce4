"""Stopping a command that runs scenes (sweep, calibrate) cleanly: Ctrl-C, SIGTERM or SIGHUP
ends it with its store committed, one line saying how to resume, and exit 128 + signal.

Each of the three (Ctrl-C when its handler was Python's own) is recorded as it arrives and
raised again after the next run's report (``checked``) or at the block's end: Python drops
an exception a signal handler raises inside a ``__del__`` or a weakref callback ("Exception
ignored in ..."), and the command would otherwise run on and exit 0."""

from __future__ import annotations

import contextlib
import shlex
import signal
import sys
from collections.abc import Callable, Iterator, Sequence

import click

# The signals that stop a command cleanly, and what the message calls them. SIGHUP: the
# terminal closed, an ssh connection dropped.
STOP_SIGNALS: dict[int, str] = {signal.SIGTERM: "terminated",
                                signal.SIGHUP: "hung up (SIGHUP: the terminal closed)"}


class Stopped(BaseException):
    """SIGTERM or SIGHUP, turned into an exception so that the store is committed on the way
    out."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


# The stop signals and SIGINTs received in the block, in order: Python swallows an exception
# a handler raises while a weakref callback or a __del__ runs ("Exception ignored in ..."),
# and the command would go on; raise_if_stopped raises the first one's again.
_received: list[int] = []


def _on_sigint(signum, frame) -> None:
    # Python's default_int_handler, recorded. A second Ctrl-C raises again, as it did
    # before: a commit it cuts short leaves the journal, which the next run commits.
    _received.append(signum)
    raise KeyboardInterrupt


def _on_stop_signal(signum, frame) -> None:
    for other in STOP_SIGNALS:  # a second signal must not cut the closing commit short
        signal.signal(other, signal.SIG_IGN)
    _received.append(signum)
    raise Stopped(signum)


def raise_if_stopped() -> None:
    """Raise again the exception of the first signal received in the block (it may have been
    lost): KeyboardInterrupt for SIGINT, Stopped for SIGTERM or SIGHUP."""
    if _received:
        if _received[0] == signal.SIGINT:
            raise KeyboardInterrupt
        raise Stopped(_received[0])


def checked(callback: Callable[..., None]) -> Callable[..., None]:
    """``callback``, then ``raise_if_stopped``: a command's per-run callback, so that a lost
    stop ends it after the run it reports instead of after every run."""
    def call(*args, **kwargs) -> None:
        callback(*args, **kwargs)
        raise_if_stopped()
    return call


def _catch_stop_signals() -> dict[int, object]:
    """Install the handler for every stop signal not ignored (``nohup`` ignores SIGHUP: the
    command then goes on without its terminal, as asked), and the recording SIGINT handler in
    place of Python's default one (SIG_IGN, or a handler of the caller's, is theirs); returns
    the previous handlers."""
    previous = {}
    for signum in STOP_SIGNALS:
        if signal.getsignal(signum) is not signal.SIG_IGN:
            previous[signum] = signal.signal(signum, _on_stop_signal)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        previous[signal.SIGINT] = signal.signal(signal.SIGINT, _on_sigint)
    return previous


def tell(message: str) -> None:
    """A last message on stderr, which may be gone with its terminal (SIGHUP): then none."""
    with contextlib.suppress(OSError):
        click.echo(message, err=True)


@contextlib.contextmanager
def stopping(saved: str, on_stop: Callable[[], None] = lambda: None) -> Iterator[None]:
    """The block with SIGTERM and SIGHUP trapped and SIGINT recorded. Ctrl-C, SIGTERM or
    SIGHUP in it (once the block's own context managers, a StoreWriter, have committed on the
    way out): ``on_stop()`` (close a progress bar, stop the workers), then the one line
    "WHAT: SAVED" on stderr ("interrupted", "terminated", "hung up ..."), exit 130 / 143 / 129.
    """
    previous = _catch_stop_signals()
    _received.clear()
    try:
        yield
        raise_if_stopped()  # a lost stop at the block's end: the same exit
    except (KeyboardInterrupt, Stopped) as exc:
        on_stop()
        stopped = isinstance(exc, Stopped)
        tell(f"\n{STOP_SIGNALS[exc.signum] if stopped else 'interrupted'}: {saved}")
        sys.exit(128 + (exc.signum if stopped else signal.SIGINT))
    finally:
        _received.clear()
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def resume_command(drop: Sequence[str] = ()) -> str:
    """The command line that resumes this one: its own arguments but ``drop``."""
    args = [a for a in sys.argv[1:] if a not in drop]
    return "granchain " + " ".join(shlex.quote(a) for a in args)
