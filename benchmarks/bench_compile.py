"""What each kernel's compile costs: one paper dem-fe scene's kernels prepared in an empty
kernel cache, in this process (issue 25 item 3).

    .venv/bin/python benchmarks/bench_compile.py [--tree DIR] [--top 12]

``--tree`` imports granchain from another tree (an archive of main, say) to compare; run
the two alternately, each in a fresh process (a busy machine: compare CPU time, best of
two). Prints the CPU seconds of ``models.base.prepare_kernels`` (the dem-fe/verlet variant:
the settle's kernels and the Verlet kernel), each dispatcher's own compile (numba's compile
events, the compiles nested in it subtracted: a kernel's callees are compiled within it)
and the CPU seconds LLVM spent optimising and generating machine code (numba's code
libraries), the rest being numba's front end (bytecode to typed IR to LLVM IR).
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", default=str(Path(__file__).resolve().parents[1]))
    parser.add_argument("--top", type=int, default=12)
    args = parser.parse_args()
    os.environ["GRANCHAIN_CACHE_DIR"] = tempfile.mkdtemp(prefix="bench-compile-")
    sys.path.insert(0, args.tree)
    from numba.core import codegen, event

    own: collections.Counter[str] = collections.Counter()
    count: collections.Counter[str] = collections.Counter()
    stack: list[list] = []

    class Compiles(event.Listener):
        def on_start(self, ev):
            stack.append([ev.data["dispatcher"].py_func.__qualname__, time.process_time(),
                          0.0])

        def on_end(self, ev):
            name, start, nested = stack.pop()
            total = time.process_time() - start
            own[name] += total - nested
            count[name] += 1
            if stack:
                stack[-1][2] += total

    event.register("numba:compile", Compiles())
    llvm = [0.0]

    def timed(orig):
        def run(self, *a, **k):
            start = time.process_time()
            try:
                return orig(self, *a, **k)
            finally:
                llvm[0] += time.process_time() - start
        return run

    for method in ("_optimize_functions", "_optimize_final_module", "_finalize_final_module"):
        setattr(codegen.CPUCodeLibrary, method, timed(getattr(codegen.CPUCodeLibrary, method)))

    import granchain
    from granchain.models.base import prepare_kernels
    from tests.scenes import make_scene

    if not granchain.__file__.startswith(str(Path(args.tree).resolve())):
        raise SystemExit(f"imported {granchain.__file__}, not {args.tree}'s granchain")
    scene = make_scene({"solver.t_end": "3 ms"}, mass=28.2e-3, offset=40.5e-3, name="bench")
    start = time.process_time()
    done = prepare_kernels(scene)
    cpu = time.process_time() - start
    print(f"{args.tree}: {done.label} prepared in {cpu:.1f} s CPU ({len(done.compiled)} "
          f"signatures compiled); LLVM {llvm[0]:.1f} s of it; load average "
          f"{'/'.join(f'{v:.2f}' for v in os.getloadavg())}")
    for name, seconds in own.most_common(args.top):
        print(f"  {seconds:6.2f} s  {name}" + (f" ({count[name]} signatures)"
                                               if count[name] > 1 else ""))


if __name__ == "__main__":
    main()
