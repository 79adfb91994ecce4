"""SIGHUP (a closed terminal, a dropped ssh connection) stops a sweep like SIGTERM does
(issue 14 item 7): the driver commits, says how to resume and exits 129; the same command
then runs only what is missing. Under ``nohup`` (SIGHUP ignored) the sweep goes on.
Ctrl-C ends every command with exit 130, and leaves no partial output (issue 22 item 5)."""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from granchain.store import Store, check_store, journal_dir
from granchain_cli import stopping
from tests.test_sweep_resume import (
    GRANCHAIN,
    LONG,
    SMOKE,
    _wait_for_runs,
    assert_equal_to_reference,
    sweep_reference,
)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    return sweep_reference(tmp_path_factory)


def _as_from_a_terminal(hangup=signal.SIG_DFL):
    """The child's signals as a terminal's session leaves them (see _default_sigint); with
    ``hangup=SIG_IGN`` as ``nohup`` leaves them."""
    def preexec() -> None:
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGHUP, hangup)
    return preexec


def _sweep(args: list[str], hangup=signal.SIG_DFL) -> subprocess.Popen:
    # its own session: SIGHUP goes to its whole process group (driver and pool workers), as
    # when the terminal closes
    return subprocess.Popen([GRANCHAIN, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=_as_from_a_terminal(hangup),
                            start_new_session=True)


def _hang_up_after(proc: subprocess.Popen, n: int) -> tuple[list[str], str, str]:
    """SIGHUP to the sweep's process group once ``n`` runs are reported; (the runs reported,
    stdout, stderr) when it has ended."""
    try:
        reported = _wait_for_runs(proc, n)
        os.killpg(proc.pid, signal.SIGHUP)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return reported, out, err


def test_sighup_commits_exits_129_and_a_plain_rerun_resumes(tmp_path, reference):
    """issue 14 item 7: SIGHUP to the sweep's process group mid-sweep: exit 129, one message
    saying how to resume, no traceback, the store committed (no journal left) and every run
    reported done in it; the same command then runs only the missing runs, and the store
    equals an uninterrupted sweep's, bit for bit."""
    store = tmp_path / "hup.h5"
    args = ["sweep", SMOKE, "-o", str(store), *LONG, "-j", "2"]
    proc = _sweep(args)
    reported, _, err = _hang_up_after(proc, 3)
    assert proc.returncode == 129, err
    assert "Traceback" not in err
    assert err.splitlines()[-1] == (f"hung up (SIGHUP: the terminal closed): every finished run "
                                    f"is saved in {store}; resume with: granchain "
                                    f"{shlex.join(args)}")
    assert not journal_dir(store).exists()  # committed on the way out
    rep = check_store(store)
    assert rep.intact and not rep.failed and not rep.journal
    stored = set(Store(store).run_ids())
    assert len(reported) == 3 and set(reported) <= stored and len(stored) < 12

    r = subprocess.run([GRANCHAIN, *args], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    assert f"resuming: {len(stored)} run(s) already stored, {12 - len(stored)} to run" in r.stderr
    assert r.stdout.startswith(f"{store}: {12 - len(stored)} run(s) done, {len(stored)} already "
                               "stored, 0 failed, elapsed ")
    assert_equal_to_reference(store, reference)


def test_under_nohup_a_sweep_outlives_sighup(tmp_path):
    """issue 14 item 7 (its guard): SIGHUP ignored when the sweep starts (``nohup``) stays
    ignored: the sweep finishes every run and exits 0."""
    store = tmp_path / "nohup.h5"
    proc = _sweep(["sweep", SMOKE, "-o", str(store), *LONG, "-j", "1"], hangup=signal.SIG_IGN)
    _, out, err = _hang_up_after(proc, 1)
    assert proc.returncode == 0, err
    assert out.startswith(f"{store}: 12 run(s) done, 0 already stored, 0 failed")
    assert len(Store(store).run_ids()) == 12


class _GoneTerminal:
    """A stderr whose terminal has closed: every write fails with EIO."""

    def isatty(self) -> bool:
        return False

    def write(self, text: str) -> int:
        raise OSError(5, "Input/output error")

    def flush(self) -> None:
        raise OSError(5, "Input/output error")


def test_progress_to_a_closed_terminal_is_dropped_and_the_sweep_goes_on():
    """issue 14 item 7: after a hang-up, writes to the terminal fail (EIO); the progress
    lines are dropped instead of ending the sweep with an OSError."""
    from types import SimpleNamespace

    from granchain_cli.progress import Progress

    progress = Progress(stream=_GoneTerminal(), tty=False)
    scene = SimpleNamespace(offset=0.0, striker=SimpleNamespace(mass=0.0141))
    result = SimpleNamespace(run_id="93fabdb3b262d37f", status="failed", error="boom",
                             wall_time=0.5)
    progress.start(2, 0)
    progress.update(scene, result, 1, 2)
    progress.update(scene, result, 2, 2)
    progress.close()
    assert progress._gone


# Each command with arguments it accepts (STORE: a store, CONFIG: a config, DATA: a data
# file); `store check` is a command of the `store` group.
EVERY_COMMAND = {
    "sweep": ["sweep", "CONFIG", "-o", "OUT/s.h5"], "report": ["report", "STORE"],
    "show": ["show", "STORE"], "store check": ["store", "check", "STORE"],
    "converge": ["converge", "CONFIG"], "export": ["export", "STORE", "--csv", "OUT/h.csv"],
    "compare": ["compare", "STORE", "STORE"], "plot": ["plot", "STORE", "0"],
    "calibrate": ["calibrate", "CONFIG", "DATA", "--fit", "contact.alpha_n=0.001:0.1"],
    "store pack": ["store", "pack", "STORE", "OUT/p.h5"],
    "animate": ["animate", "STORE", "0", "-o", "OUT/a.gif"],
}


def test_ctrl_c_exits_130_in_every_command(tmp_path, monkeypatch):
    """issue 22 item 5: Ctrl-C inside any command (KeyboardInterrupt where its work is
    done) ends it with the one line "interrupted" and exit 130, as a shell reports a
    process Ctrl-C ended (it was click's "Aborted!" and exit 1 outside sweep and
    calibrate); every command is covered."""
    from click.testing import CliRunner

    from granchain_cli.main import cli
    from tests.helpers_store import make_store

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    store = make_store(tmp_path / "s.h5", offsets_mm=(0.0,), masses_g=(14.1,))
    data = tmp_path / "d.csv"
    data.write_text("quantity,offset_mm,striker_mass_g,value,std,unit,source\n")
    names = {"STORE": str(store), "CONFIG": SMOKE, "DATA": str(data), "OUT": str(tmp_path)}
    commands = {name: cmd for name, cmd in cli.commands.items() if name != "store"}
    commands |= {f"store {name}": cmd for name, cmd in cli.commands["store"].commands.items()}
    assert set(commands) == set(EVERY_COMMAND)  # a new command must be added here
    for name, cmd in commands.items():
        monkeypatch.setattr(cmd, "callback", interrupted)
        args = [names.get(a.split("/")[0], a.split("/")[0]) + a[len(a.split("/")[0]):]
                for a in EVERY_COMMAND[name]]
        r = CliRunner().invoke(cli, args, prog_name="granchain")
        assert (r.exit_code, r.stdout, r.stderr) == (130, "", "\ninterrupted\n"), name


def _report(store: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([GRANCHAIN, "report", str(store), "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_as_from_a_terminal())


def _interrupt_while_written(proc: subprocess.Popen, out: Path, new: bool = True
                             ) -> tuple[str, str]:
    """SIGINT to ``proc`` as soon as its report's temporary folder exists (or, ``new``,
    its first file in ``out``, where granchain before issue 22 wrote them)."""
    signs = [out.with_name(f".{out.name}.tmp-{proc.pid}")] + ([out / "summary.csv"] if new
                                                               else [])
    try:
        deadline = time.monotonic() + 120
        while not any(p.exists() for p in signs):
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
            time.sleep(0.005)
        proc.send_signal(signal.SIGINT)
        return proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()


def _interrupted_report(store: Path, out: Path, new: bool = True,
                        keep: dict[str, bytes] | None = None) -> tuple[subprocess.Popen, str]:
    """A report sent SIGINT while it writes (``_interrupt_while_written``); tried again, up
    to 5 times, when the report ended before the signal reached it (a loaded machine can
    starve the poll through the whole write): its folder is then put back as it was."""
    for _ in range(5):
        proc = _report(store, out)
        _, err = _interrupt_while_written(proc, out, new)
        if proc.returncode != 0:
            return proc, err
        shutil.rmtree(out)
        for name, data in (keep or {}).items():
            out.mkdir(exist_ok=True)
            (out / name).write_bytes(data)
    return proc, err


def test_ctrl_c_while_a_report_is_written_leaves_no_partial_report(tmp_path):
    """issue 22 item 5: a real Ctrl-C (SIGINT) while `granchain report` writes its figures:
    exit 130, "interrupted" and no traceback; no report folder and no temporary one; into
    the folder of an earlier report, that report stays byte for byte."""
    from tests.helpers_store import make_store

    store = make_store(tmp_path / "s.h5")
    out = tmp_path / "rep"
    proc, err = _interrupted_report(store, out)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.splitlines()[-1] == "interrupted"
    files = sorted(tmp_path.iterdir())  # the store's files only
    assert not out.exists() and not [p for p in files if p.name.startswith(".")]
    assert subprocess.run([GRANCHAIN, "report", str(store), "-o", str(out)],
                          capture_output=True, check=False).returncode == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    proc, err = _interrupted_report(store, out, new=False, keep=before)
    assert proc.returncode == 130, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


class _Finaliser:
    """What a stop signal can land in: its handler then raises inside ``__del__`` (CI saw it
    inside a WeakValueDictionary's callback), where Python prints the exception as ignored
    and goes on."""

    def __del__(self) -> None:
        stopping._on_stop_signal(signal.SIGHUP, None)


@pytest.mark.parametrize("next_run", [True, False])
def test_a_stop_lost_in_a_finaliser_still_stops_the_command(monkeypatch, capsys, next_run):
    """A SIGHUP whose exception Python swallowed (raised in a __del__) still ends the
    command, with its store committed by the block's own context managers: at the next
    per-run callback (``checked``), or where the block ends; on_stop runs, the one line,
    exit 129; and the command's signal handlers are restored."""
    monkeypatch.setattr(sys, "unraisablehook", lambda unraisable: None)
    before = signal.getsignal(signal.SIGHUP)
    closed, after = [], []
    with pytest.raises(SystemExit) as stop:
        with stopping.stopping("saved", lambda: closed.append(True)):
            _Finaliser()  # dropped at once: the handler runs in its __del__, swallowed
            if next_run:
                stopping.checked(lambda: None)()
            after.append(True)
    assert stop.value.code == 128 + signal.SIGHUP and closed == [True]
    assert after == ([] if next_run else [True])
    assert capsys.readouterr().err.splitlines()[-1] == (
        "hung up (SIGHUP: the terminal closed): saved")
    assert signal.getsignal(signal.SIGHUP) == before and not stopping._received


@pytest.fixture
def python_sigint():
    """SIGINT's handler Python's own (``default_int_handler``) for the test, as in a command
    started from a terminal; the one before put back."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


class _CtrlCFinaliser:
    """A real SIGINT delivered while a ``__del__`` runs: its handler's KeyboardInterrupt is
    raised there (``raise_signal`` runs the handler before it returns), and Python prints it
    as ignored and goes on."""

    def __del__(self) -> None:
        signal.raise_signal(signal.SIGINT)


@pytest.mark.parametrize("next_run", [True, False])
def test_a_ctrl_c_lost_in_a_finaliser_still_stops_the_command(monkeypatch, capsys, python_sigint,
                                                              next_run):
    """A Ctrl-C whose KeyboardInterrupt Python swallowed (raised in a __del__) still ends
    the command like any Ctrl-C: at the next per-run callback (``checked``), or where the
    block ends; on_stop runs, the one line "interrupted: ...", exit 130; and SIGINT's handler
    is Python's own again after the block."""
    monkeypatch.setattr(sys, "unraisablehook", lambda unraisable: None)
    closed, after = [], []
    with pytest.raises(SystemExit) as stop:
        with stopping.stopping("saved", lambda: closed.append(True)):
            _CtrlCFinaliser()  # dropped at once: SIGINT in its __del__, swallowed
            if next_run:
                stopping.checked(lambda: None)()
            after.append(True)
    assert stop.value.code == 128 + signal.SIGINT and closed == [True]
    assert after == ([] if next_run else [True])
    assert capsys.readouterr().err.splitlines()[-1] == "interrupted: saved"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert not stopping._received


@pytest.mark.parametrize("first", [signal.SIGINT, signal.SIGHUP], ids=["SIGINT", "SIGHUP"])
def test_of_two_lost_signals_the_first_decides_the_exit(monkeypatch, capsys, python_sigint,
                                                        first):
    """A Ctrl-C and a SIGHUP both swallowed in finalisers: the one received first names the
    stop and its exit (130 or 129)."""
    monkeypatch.setattr(sys, "unraisablehook", lambda unraisable: None)
    with pytest.raises(SystemExit) as stop:
        with stopping.stopping("saved"):
            for lost in ((_CtrlCFinaliser, _Finaliser) if first == signal.SIGINT
                         else (_Finaliser, _CtrlCFinaliser)):
                lost()
    assert stop.value.code == 128 + first
    assert capsys.readouterr().err.splitlines()[-1] == (
        "interrupted: saved" if first == signal.SIGINT
        else "hung up (SIGHUP: the terminal closed): saved")


def _own_sigint(signum, frame) -> None:
    _own_sigint.calls.append(signum)


@pytest.mark.parametrize("handler", [signal.SIG_IGN, _own_sigint], ids=["SIG_IGN", "own"])
def test_a_sigint_handler_not_pythons_own_is_left_alone(handler):
    """SIGINT ignored (SIG_IGN), or handled by the caller's own handler, when the block
    starts stays so through the block and after it: a SIGINT in the block is theirs (ignored,
    or their handler's call), is not recorded, and the block ends normally."""
    _own_sigint.calls = []
    before = signal.signal(signal.SIGINT, handler)
    try:
        with stopping.stopping("saved"):
            assert signal.getsignal(signal.SIGINT) is handler
            signal.raise_signal(signal.SIGINT)
            assert not stopping._received
        assert signal.getsignal(signal.SIGINT) is handler
    finally:
        signal.signal(signal.SIGINT, before)
    assert _own_sigint.calls == ([] if handler is signal.SIG_IGN else [signal.SIGINT])
