"""Is the maximum guide deflection converged at the default settings, as a distribution?

A single run's maximum deflection is not reproducible below 0.2-0.5 %: the beads' rattling
against the undamped guides amplifies any perturbation (docs/accuracy.md), and a change of
dt or mesh is such a perturbation. What a converged simulation can promise is the
distribution: over an ensemble of replicas (impact speed x (1 + k 1e-6), k = 0 ... K - 1)
the mean of the maximum deflection must not move when dt halves or the mesh doubles. This
script runs, for the paper's lightest and heaviest strikers at Δ = 40.5 mm, one ensemble at
the defaults and one per refinement (`solver.dt_safety` 0.5 and 0.25, `guides.elements` 120
and 240, and 120 elements at dt/2 and dt/4), with
`granchain sweep` (resumable: run it again after a stop), and prints each ensemble's mean,
standard deviation and standard error, and each refinement's shift of the mean with its
standard error.

    .venv/bin/python benchmarks/deflection_ensemble.py [--replicas-light 100]
        [--replicas-heavy 100] [--strikers light,heavy] [--settings default,dt/2,...]
        [--set KEY=VALUE ...] [--out reports/paper/deflection-ensemble]

``--set`` changes the physics of every ensemble (for example friction off, to see which
part of the model the discretisation error comes from); use its own ``--out``.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from granchain.store import open_store  # noqa: E402

STRIKERS = {"light": "14.1 g", "heavy": "678 g"}
SETTINGS = {"default": [], "dt/2": ["solver.dt_safety=0.5"], "dt/4": ["solver.dt_safety=0.25"],
            "mesh x2": ["guides.elements=120"], "mesh x4": ["guides.elements=240"],
            "mesh x2 dt/2": ["guides.elements=120", "solver.dt_safety=0.5"],
            "mesh x2 dt/4": ["guides.elements=120", "solver.dt_safety=0.25"]}
PERTURBATION = 1e-6


def ensemble(out: Path, striker: str, setting: str, replicas: int,
             extra: list[str]) -> list[float]:
    """Maximum deflections (m) of one ensemble, running whatever its store still lacks."""
    store = out / f"{striker}-{setting.replace('/', '').replace(' ', '')}.h5"
    sets = ["offsets=[40.5 mm]", f"striker.masses=[{STRIKERS[striker]}]",
            f"analysis.replicas={replicas - 1}",
            f"analysis.replica_perturbation={PERTURBATION:g}", *extra, *SETTINGS[setting]]
    cmd = [str(ROOT / ".venv/bin/granchain"), "sweep", str(ROOT / "configs/paper.yaml"),
           "-o", str(store)]
    for s in sets:
        cmd += ["--set", s]
    subprocess.run(cmd, check=True)
    table = open_store(store).summary
    table = table[table["status"] == "ok"]
    if len(table) != replicas:
        raise SystemExit(f"{store}: {len(table)} of {replicas} runs ok")
    return [float(x) for x in table["max_deflection_m"]]


def stats(x: list[float]) -> tuple[float, float, float]:
    n = len(x)
    mean = sum(x) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in x) / (n - 1))
    return mean, sd, sd / math.sqrt(n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replicas-light", type=int, default=100)
    ap.add_argument("--replicas-heavy", type=int, default=100)
    ap.add_argument("--strikers", default=",".join(STRIKERS))
    ap.add_argument("--settings", default=",".join(SETTINGS))
    ap.add_argument("--set", dest="extra", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", type=Path, default=ROOT / "reports/paper/deflection-ensemble")
    args = ap.parse_args()
    strikers = args.strikers.split(",")
    settings = args.settings.split(",")
    for name, known in ((strikers, STRIKERS), (settings, SETTINGS)):
        bad = [x for x in name if x not in known]
        if bad:
            raise SystemExit(f"expected names from {', '.join(known)}, got {bad[0]!r}")
    args.out.mkdir(parents=True, exist_ok=True)
    counts = {"light": args.replicas_light, "heavy": args.replicas_heavy}
    rows = ["| striker | setting | replicas | mean max δ (mm) | sd / mean | "
            "standard error / mean | mean shift vs default (± 1 s.e.) |",
            "|---|---|---|---|---|---|---|"]
    for striker in strikers:
        base = None
        for setting in settings:
            mean, sd, se = stats(ensemble(args.out, striker, setting, counts[striker],
                                          args.extra))
            if base is None:
                base = (mean, se)
                shift = "–"
            else:
                d = mean / base[0] - 1
                e = math.hypot(se / mean, base[1] / base[0])
                shift = f"{d * 100:+.3f} % ± {e * 100:.3f} %"
            rows.append(f"| {STRIKERS[striker]} | {setting} | {counts[striker]} | "
                        f"{mean * 1e3:.4f} | {sd / mean * 100:.2f} % | {se / mean * 100:.3f} % | "
                        f"{shift} |")
    text = "\n".join(rows)
    print(text)
    (args.out / "ensemble.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
