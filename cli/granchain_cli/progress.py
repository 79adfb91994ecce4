"""Sweep progress for `granchain sweep`: a bar on a terminal, one plain line per run otherwise
(logs, CI). A failed run's error always gets a line of its own, above the bar."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

from granchain_cli.options import one_line


def clock(seconds: float) -> str:
    """A duration as MM:SS, or H:MM:SS from an hour on (the bar's own format)."""
    minutes, secs = divmod(max(0, round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes:02d}:{secs:02d}"


def run_label(scene) -> str:
    return f"offset {scene.offset * 1e3:.1f} mm, M {scene.striker.mass * 1e3:.1f} g"


class Progress:
    """``start`` when the plan is known (the bar appears at 0/N), ``update`` per result."""

    def __init__(self, stream=None, clock_s: Callable[[], float] = time.monotonic,
                 tty: bool | None = None):
        self.stream = stream or sys.stderr
        self.tty = (hasattr(self.stream, "isatty") and self.stream.isatty()) if tty is None \
            else tty
        self._clock = clock_s
        self._started = clock_s()
        self._runs_from = self._started  # the ETA's origin: the plan, or the last note after it
        self._bar = None
        self._gone = False  # the stream failed: progress is dropped, the sweep goes on

    def elapsed(self) -> float:
        """Seconds since ``start`` (or since this object was made, if never started)."""
        return self._clock() - self._started

    def start(self, todo: int, skipped: int) -> None:
        """The plan: how many runs will execute, how many the store already holds."""
        self._started = self._runs_from = self._clock()
        if skipped:
            self._print(f"resuming: {skipped} run(s) already stored, {todo} to run")
        elif not self.tty:
            self._print(f"{todo} run(s) to run")
        if self.tty and todo and not self._gone:
            try:
                self._open_bar(todo)
            except OSError:
                self._gone = True

    def update(self, scene, result, done: int, total: int) -> None:
        if self._gone:
            return
        try:
            self._update(scene, result, done, total)
        except OSError:  # stderr gone with its terminal (EIO) or reader (EPIPE): run on
            self._gone = True

    def _update(self, scene, result, done: int, total: int) -> None:
        label = f"{run_label(scene)}: {result.status}"
        if self.tty:
            if self._bar is None:
                self._open_bar(total)
            if result.error:  # tqdm.write clears the bar, prints the line, redraws the bar
                self._bar.write(f"{result.run_id} {label}: {one_line(result.error)}",
                                file=self.stream)
            self._bar.set_postfix_str(label, refresh=False)
            self._bar.update(1)
            return
        elapsed = self.elapsed()
        # the mean time per run since the kernels were ready: a cold compile is not per run
        eta = (self._clock() - self._runs_from) / done * (total - done) if done else 0.0
        self._print(f"[{done}/{total}] {result.run_id} {label} {result.wall_time:.2f} s, "
                    f"elapsed {clock(elapsed)}, ETA {clock(eta)}")
        if result.error:
            self._print(f"  error: {one_line(result.error)}")

    def note(self, line: str) -> None:
        """A line of its own (above the bar on a terminal): what the sweep does before its
        runs, such as compiling kernels."""
        self._runs_from = self._clock()
        if self._gone:
            return
        if self._bar is None:
            self._print(line)
            return
        try:
            self._bar.write(line, file=self.stream)
        except OSError:
            self._gone = True

    def close(self) -> None:
        if self._bar is not None:
            bar, self._bar = self._bar, None
            try:
                bar.close()
            except OSError:
                self._gone = True

    def _open_bar(self, total: int) -> None:
        from tqdm import tqdm

        self._bar = tqdm(total=total, file=self.stream, unit="run")

    def _print(self, line: str) -> None:
        if self._gone:
            return
        try:
            print(line, file=self.stream, flush=True)
        except OSError:
            self._gone = True
