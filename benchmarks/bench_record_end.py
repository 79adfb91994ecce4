"""Does t_end: auto's record hold a heavy striker's peak? The measurement behind the loading
term's margin and the record check's thresholds (issue 22 item 1; docs/model.md section
5.3, docs/validity.md "Does the record hold the peak?").

    .venv/bin/python benchmarks/bench_record_end.py [--quick]

Strikers of 0.1-10 kg (the 2-D levels: 0.5-10 kg) dropped from 1 mm - 1 m (the 2-D levels:
1 mm - 10 cm) on chains of 5-40 beads (the 2-D levels: 5-21), straight and at the paper's
offsets scaled to the chain's height, on chain1d, dem2d (rigid guides) and dem-fe
(solver.guide_periods: 0); solver.max_overlap_ratio is lifted (a heavy striker presses the
beads into the PTFE past it: a validity failure, not the record's). Each run's force record
is made long (analysis.window: 4 loading times or twice the window's end), then cut at
e2f98d4's end (the force window) and at today's (models.base.force_record_end). Per level
and layout: runs, those whose sensor peaks after the window, the largest peak time over the
loading estimate among them, the records cut (peak more than 0.1 % below the long record's)
and how many of them models.base.record_cut flags, the records it flags that are not cut,
and, for strikers of 2 kg and more, the range of the centre of the striker's impulse (the
time by which half of it has passed) over the loading estimate. About 20 minutes on the
project's 2-core machine (--quick: the paper's 21-bead chain only, about 5).
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granchain.models import base  # noqa: E402
from granchain.models.base import SimulationError  # noqa: E402
from granchain.scene import force_window_end, loading_time_estimate
from tests.scenes import make_scene  # noqa: E402

PAPER_OFFSETS = (0.0, 11.4e-3, 24.1e-3, 40.5e-3)  # m, on the paper's 21 beads
GRID = {  # level: (bead counts, masses in kg, drop heights, offsets on 21 beads)
    "chain1d": ((5, 10, 21, 40), (0.1, 0.2, 0.5, 1, 2, 3, 5, 7, 10),
                ("1 mm", "1 cm", "10 cm", "1 m"), (0.0,)),
    "dem2d": ((5, 10, 21), (0.5, 1, 2, 3, 5, 7, 10), ("1 mm", "1 cm", "10 cm"),
              PAPER_OFFSETS),
    "dem-fe": ((5, 10, 21), (0.5, 1, 2, 3, 5, 7, 10), ("1 mm", "1 cm", "10 cm"),
               (0.0, 11.4e-3, 40.5e-3)),
}
LEVEL_KEYS = {"chain1d": {}, "dem2d": {"guides.rigid": True},
              "dem-fe": {"solver.guide_periods": 0}}


def cut_at(t: np.ndarray, f: np.ndarray, end: float) -> tuple[np.ndarray, np.ndarray]:
    j = int(np.searchsorted(t, end * (1 + 1e-12), side="right"))
    return t[:j], f[:j]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the paper's 21-bead chain only")
    args = ap.parse_args()
    counts: dict[str, Counter] = defaultdict(Counter)
    late: dict[str, float] = defaultdict(float)
    centre: dict[str, list[float]] = defaultdict(list)
    for level, (beads, masses, heights, offsets) in GRID.items():
        for n in (21,) if args.quick else beads:
            for offset in (o * n / 21 for o in offsets):
                layout = f"{level} {'straight' if offset == 0 else 'curved'}"
                for height in heights:
                    for mass in masses:
                        keys = {**LEVEL_KEYS[level], "solver.model": level, "beads.count": n,
                                "striker.drop_height": height, "solver.max_overlap_ratio": 1}
                        scene = make_scene(keys, mass=mass, offset=offset)
                        t_load = loading_time_estimate(scene)
                        window = force_window_end(scene)
                        long = max(4 * t_load, 2 * window) - (window - 0.75e-3) + 0.45e-3
                        ref = make_scene({**keys, "analysis.window": f"{long * 1e3:.4f} ms"},
                                         mass=mass, offset=offset)
                        try:
                            run = base.simulate(ref)
                        except SimulationError as exc:
                            print(f"  {layout} {n} beads {mass} kg {height}: {exc}")
                            continue
                        t = run.histories["t"]
                        f = run.histories["sensor_force"] - run.histories["sensor_force"][0]
                        c = counts[layout]
                        c["runs"] += 1
                        if mass >= 2:
                            impulse = np.cumsum(run.histories["striker_force"])
                            half = t[np.searchsorted(impulse, 0.5 * impulse[-1])]
                            centre[layout].append(half / t_load)
                        if t[np.argmax(f)] > window:
                            c["peak after the window"] += 1
                            late[layout] = max(late[layout], t[np.argmax(f)] / t_load)
                        for end, when in ((window, "e2f98d4"),
                                          (base.force_record_end(scene), "now")):
                            tr, fr = cut_at(t, f, end)
                            flagged = base.record_cut(tr, fr, base.FORCE_RISING_FRACTION)
                            if fr.max() < (1 - 1e-3) * f.max():
                                c[f"{when}: cut"] += 1
                                c[f"{when}: cut, flagged"] += bool(flagged)
                            elif flagged:
                                c[f"{when}: flagged, not cut"] += 1
                print(f"{layout}, {n} beads: {dict(counts[layout])}", flush=True)
    print("| level | runs | peak after the window | its time / t_load, max | e2f98d4: cut "
          "(flagged) | now: cut (flagged) | now: flagged, not cut | impulse centre / t_load "
          "(2-10 kg) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for layout, c in counts.items():
        print(f"| {layout} | {c['runs']} | {c['peak after the window']} | "
              f"{late[layout]:.2f} | {c['e2f98d4: cut']} ({c['e2f98d4: cut, flagged']}) | "
              f"{c['now: cut']} ({c['now: cut, flagged']}) | {c['now: flagged, not cut']} | "
              f"{min(centre[layout]):.2f}-{max(centre[layout]):.2f} |")


if __name__ == "__main__":
    main()
