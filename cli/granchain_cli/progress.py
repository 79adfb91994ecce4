"""Sweep progress for `granchain sweep`: a bar on a terminal, one plain line per run otherwise
(logs, CI)."""

from __future__ import annotations

import sys


class Progress:
    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._bar = None

    def start(self, todo: int, skipped: int) -> None:
        """The plan: how many runs will execute, how many the store already holds."""
        if skipped:
            print(f"resuming: {skipped} run(s) already stored, {todo} to run",
                  file=self.stream, flush=True)

    def update(self, scene, result, done: int, total: int) -> None:
        label = (f"offset {scene.offset * 1e3:.1f} mm, M {scene.striker.mass * 1e3:.1f} g: "
                 f"{result.status}")
        if self.tty:
            if self._bar is None:
                from tqdm import tqdm

                self._bar = tqdm(total=total, file=self.stream, unit="run")
            self._bar.set_postfix_str(label)
            self._bar.update(1)
        else:
            wall = f"{result.wall_time:.2f} s"
            extra = f" ({result.error})" if result.error else ""
            print(f"[{done}/{total}] {result.run_id} {label} {wall}{extra}", file=self.stream,
                  flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
