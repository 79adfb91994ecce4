"""Sweep progress (issue 13 item 11): a failed run's error on a line of its own that the next
run's progress does not overwrite, the bar from the start (0/N), elapsed time and ETA in the
plain lines."""

from __future__ import annotations

import io
import re
from types import SimpleNamespace

import pytest
from click.testing import CliRunner

from granchain.models.base import SimulationError
from granchain_cli.main import cli
from granchain_cli.progress import Progress, clock

SMOKE = "configs/smoke.yaml"


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _scene(mass_g: float) -> SimpleNamespace:
    return SimpleNamespace(offset=0.0, striker=SimpleNamespace(mass=mass_g * 1e-3))


def _result(rid: str, error: str = "", wall: float = 1.5) -> SimpleNamespace:
    return SimpleNamespace(run_id=rid, status="failed" if error else "ok", error=error,
                           wall_time=wall)


def test_clock_format():
    """issue 13 item 11: durations as the bar shows them (MM:SS, H:MM:SS past an hour)."""
    assert [clock(s) for s in (0, 9.4, 59.6, 61, 3599, 3600, 3725, -1)] == [
        "00:00", "00:09", "01:00", "01:01", "59:59", "1:00:00", "1:02:05", "00:00"]


def test_plain_lines_have_elapsed_eta_and_the_error_on_its_own_line():
    """issue 13 item 11: non-tty output, exact lines: the plan first, then per run its
    wall time, the elapsed time since the plan and the ETA (mean time per finished run
    times the runs left); a failed run's error on the next line."""
    out, t = io.StringIO(), FakeClock()
    p = Progress(out, clock_s=t)
    p.start(3, 0)
    t.now += 10
    p.update(_scene(14.1), _result("aaaa"), 1, 3)
    t.now += 20
    p.update(_scene(28.2), _result("bbbb", "SimulationError: bad\nsecond line", 0.25), 2, 3)
    t.now += 95
    p.update(_scene(678), _result("cccc"), 3, 3)
    p.close()
    assert out.getvalue().splitlines() == [
        "3 run(s) to run",
        "[1/3] aaaa offset 0.0 mm, M 14.1 g: ok 1.50 s, elapsed 00:10, ETA 00:20",
        "[2/3] bbbb offset 0.0 mm, M 28.2 g: failed 0.25 s, elapsed 00:30, ETA 00:15",
        "  error: SimulationError: bad second line",
        "[3/3] cccc offset 0.0 mm, M 678.0 g: ok 1.50 s, elapsed 02:05, ETA 00:00",
    ]
    assert p.elapsed() == 125


def test_a_kernel_note_is_a_line_and_the_eta_starts_after_it():
    """issue 25 item 3: a note (the kernels a sweep compiles before its runs) is a line of
    its own; the ETA counts the time per run from the last note, not the compile: 100 s of
    compiling then 10 s for the first of 3 runs leaves 20 s, while the elapsed time counts
    from the plan."""
    out, t = io.StringIO(), FakeClock()
    p = Progress(out, clock_s=t)
    p.start(3, 0)
    t.now += 100
    p.note("compiled kernels for chain1d/verlet in 100.0 s")
    t.now += 10
    p.update(_scene(14.1), _result("aaaa"), 1, 3)
    p.close()
    assert out.getvalue().splitlines() == [
        "3 run(s) to run",
        "compiled kernels for chain1d/verlet in 100.0 s",
        "[1/3] aaaa offset 0.0 mm, M 14.1 g: ok 1.50 s, elapsed 01:50, ETA 00:20",
    ]


def test_plain_resume_line_is_kept():
    """issue 13 item 11: a resumed sweep still says what it resumes (meaning unchanged)."""
    out = io.StringIO()
    Progress(out).start(4, 2)
    assert out.getvalue() == "resuming: 2 run(s) already stored, 4 to run\n"


def _screen(raw: str) -> list[str]:
    """What a terminal shows: each line's text after its last carriage return."""
    return [line.rsplit("\r", 1)[-1].rstrip() for line in raw.split("\n")]


def test_tty_bar_from_the_start_and_errors_not_overwritten():
    """issue 13 item 11: on a terminal the bar shows 0/N as soon as the plan is known (on
    main it appeared only when the first run ended), and a failed run's error stays on a
    line of its own above the bar, whatever runs finish after it."""
    term = Terminal()
    p = Progress(term)
    p.start(3, 0)
    assert re.search(r"\|\s*0/3 \[", term.getvalue()), term.getvalue()
    p.update(_scene(14.1), _result("aaaa", "exceeded solver.max_wall_time = 1 s"), 1, 3)
    p.update(_scene(28.2), _result("bbbb"), 2, 3)
    p.update(_scene(678), _result("cccc"), 3, 3)
    p.close()
    screen = _screen(term.getvalue())
    error = "aaaa offset 0.0 mm, M 14.1 g: failed: exceeded solver.max_wall_time = 1 s"
    assert screen.count(error) == 1
    assert re.search(r"\|\s*3/3 \[", screen[screen.index(error) + 1])  # the bar below it


@pytest.fixture
def failing_28g(monkeypatch):
    """The 28.2 g striker's run fails inside the simulation (a scene made to fail)."""
    import granchain.sweep as sweep

    real = sweep.simulate

    def simulate(scene):
        if abs(scene.striker.mass - 0.0282) < 1e-9:
            raise SimulationError("unstable run: made to fail by the test")
        return real(scene)

    monkeypatch.setattr(sweep, "simulate", simulate)


def test_sweep_cli_plain_progress_exact_lines(tmp_path, failing_28g):
    """issue 13 item 11, through `granchain sweep` (non-tty): the plan line, one line per
    run with elapsed and ETA, the failed run's error on its own line, and the end summary
    (done, already stored, failed: same counts as before) with the elapsed time."""
    store = tmp_path / "p.h5"
    r = CliRunner().invoke(cli, ["sweep", SMOKE, "-o", str(store), "--executor", "serial",
                                 "--set", "beads.count=5"], prog_name="granchain")
    assert r.exit_code == 1, r.output
    t = r"elapsed \d\d:\d\d, ETA \d\d:\d\d"
    patterns = [
        r"3 run\(s\) to run",
        rf"\[1/3\] [0-9a-f]{{16}} offset 0\.0 mm, M 14\.1 g: ok \d+\.\d\d s, {t}",
        rf"\[2/3\] [0-9a-f]{{16}} offset 0\.0 mm, M 28\.2 g: failed \d+\.\d\d s, {t}",
        r"  error: unstable run: made to fail by the test",
        rf"\[3/3\] [0-9a-f]{{16}} offset 0\.0 mm, M 678\.0 g: ok \d+\.\d\d s, {t}",
        r"1 run\(s\) failed: see their errors with: granchain store check .*",
    ]
    lines = r.stderr.splitlines()
    assert len(lines) == len(patterns), r.stderr
    for line, pattern in zip(lines, patterns, strict=True):
        assert re.fullmatch(pattern, line), (line, pattern)
    assert re.fullmatch(rf"{re.escape(str(store))}: 3 run\(s\) done, 0 already stored, "
                        r"1 failed, elapsed \d\d:\d\d\n", r.stdout), r.stdout
