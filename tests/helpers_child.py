"""granchain commands run in a child process, measured: wall time and peak memory."""

from __future__ import annotations

import subprocess
import sys
import textwrap

# Runs a command of granchain in a child, reporting (exit status, wall seconds, peak resident
# kB) on its last stderr line; its address space capped (2 GB) so that a command that expands
# what it should count fails there instead of filling the machine.
CHILD = textwrap.dedent("""
    import resource, sys, time
    resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))
    start = time.perf_counter()
    from click.testing import CliRunner
    from granchain_cli.main import cli
    r = CliRunner().invoke(cli, sys.argv[1:])
    # the peak of this process image (VmHWM): getrusage's ru_maxrss keeps the size of the
    # process that started it (Linux carries it across exec)
    peak = next(line.split()[1] for line in open("/proc/self/status")
                if line.startswith("VmHWM:"))
    print(r.exit_code, time.perf_counter() - start, peak, file=sys.stderr)
    sys.stdout.write(r.output)
""")


def run_measured(*args: str, timeout: float | None = 120) -> tuple[int, list[str], float, float]:
    """(exit status, output lines, seconds, peak MB) of ``granchain ARGS`` in a child."""
    out = subprocess.run([sys.executable, "-c", CHILD, *args], capture_output=True, text=True,
                         timeout=timeout, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    code, seconds, rss = out.stderr.split()[-3:]
    return int(code), out.stdout.splitlines(), float(seconds), float(rss) / 1024


def counting(counts: dict[str, int], name: str, f):
    """``f`` wrapped to count its calls in ``counts[name]``."""
    def wrapped(*args, **kwargs):
        counts[name] = counts.get(name, 0) + 1
        return f(*args, **kwargs)
    return wrapped
