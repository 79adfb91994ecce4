"""Is the maximum guide deflection converged at the default settings, as a distribution?

A single run's maximum deflection is not reproducible below 0.2-0.5 %: the beads' rattling
against the undamped guides amplifies any perturbation (docs/accuracy.md), and a change of
dt or mesh is such a perturbation. What a converged simulation can promise is the
distribution: over an ensemble of replicas (impact speed x (1 + k p), k = 0 ... K - 1,
p = --perturbation, 1e-4 by default) the mean of the maximum deflection must not move when
dt halves or the mesh doubles. Replicas 1e-4 apart decorrelate before the maximum forms;
1e-6 apart they share their first 20-30 ms, and each ensemble is then a cloud around its
setting's own early trajectory, whose mean moves with dt by 1 % (docs/accuracy.md). This
script runs, for the paper's lightest and heaviest strikers at Δ = 40.5 mm, one ensemble at
the defaults and one per refinement (`solver.dt_safety` 0.5 and 0.25, `guides.elements` 120
and 240, and 120 elements at dt/2 and dt/4), with
`granchain sweep` (resumable: run it again after a stop), and prints each ensemble's mean,
its spread and the standard error of the mean, and each refinement's shift of the mean with
its standard error. The spread is taken about the linear trend in k: with a large p the
trend is the physics of a faster impact, not scatter. Neighbouring replicas share their
first 20-30 ms and their maxima correlate, so standard errors come from BLOCKS blocks of
consecutive replicas (1.5-3x the naive sd / sqrt(K)): an ensemble's from its block means
about the trend, a shift's from the differences of the two ensembles' block means over the
same k, which also cancels the trend and its curvature.

    .venv/bin/python benchmarks/deflection_ensemble.py [--replicas-light 100]
        [--replicas-heavy 100] [--strikers light,heavy] [--settings default,dt/2,...]
        [--perturbation 1e-4] [--set KEY=VALUE ...] [--out reports/paper/deflection-ensemble]

``--set`` changes the physics of every ensemble (for example friction off, to see which
part of the model the discretisation error comes from) and ``--perturbation`` the replicas'
spacing; give either its own ``--out``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from granchain.store import open_store  # noqa: E402

STRIKERS = {"light": "14.1 g", "heavy": "678 g"}
SETTINGS = {"default": [], "dt/2": ["solver.dt_safety=0.5"], "dt/4": ["solver.dt_safety=0.25"],
            "mesh x2": ["guides.elements=120"], "mesh x4": ["guides.elements=240"],
            "mesh x2 dt/2": ["guides.elements=120", "solver.dt_safety=0.5"],
            "mesh x2 dt/4": ["guides.elements=120", "solver.dt_safety=0.25"],
            "slow x1": ["solver.slow_dt_factor=1"], "slow x2": ["solver.slow_dt_factor=2"],
            "slow x5": ["solver.slow_dt_factor=5"], "slow x10": ["solver.slow_dt_factor=10"]}
DEFAULT_SETTINGS = ("default", "dt/2", "dt/4", "mesh x2", "mesh x2 dt/2")  # ~25 min, 2 cores
PERTURBATION = 1e-4
BLOCKS = 20


def ensemble(out: Path, striker: str, setting: str, replicas: int, extra: list[str],
             perturbation: float = PERTURBATION) -> np.ndarray:
    """Maximum deflections (m) of one ensemble in replica order, running whatever its store
    still lacks."""
    store = out / f"{striker}-{setting.replace('/', '').replace(' ', '')}.h5"
    sets = ["offsets=[40.5 mm]", f"striker.masses=[{STRIKERS[striker]}]",
            f"analysis.replicas={replicas - 1}",
            f"analysis.replica_perturbation={perturbation:g}", *extra, *SETTINGS[setting]]
    cmd = [str(ROOT / ".venv/bin/granchain"), "sweep", str(ROOT / "configs/paper.yaml"),
           "-o", str(store)]
    for s in sets:
        cmd += ["--set", s]
    subprocess.run(cmd, check=True)
    table = open_store(store).summary
    # a store may hold more replicas than asked for: the first ones are this ensemble
    table = table[(table["status"] == "ok") & (table["replica"] < replicas)]
    if len(table) != replicas:
        raise SystemExit(f"{store}: {len(table)} of {replicas} runs ok")
    return table.sort_values("replica")["max_deflection_m"].to_numpy(float)


def _block_means(x: np.ndarray) -> np.ndarray:
    return np.array([b.mean() for b in np.array_split(x, BLOCKS)])


def stats(x: np.ndarray) -> tuple[float, float, float]:
    """(mean, spread about the linear trend in k, standard error of the mean)."""
    k = np.arange(x.size)
    residual = x - np.polyval(np.polyfit(k, x, 1), k)
    return (float(x.mean()), float(residual.std(ddof=2)),
            float(_block_means(residual).std(ddof=1) / np.sqrt(BLOCKS)))


def shift(base: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """Relative shift of the mean of ``x`` from ``base`` over their common replicas, and its
    standard error from the paired differences of block means."""
    n = min(base.size, x.size)
    d = (_block_means(x[:n]) - _block_means(base[:n])) / base[:n].mean()
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(BLOCKS))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replicas-light", type=int, default=100)
    ap.add_argument("--replicas-heavy", type=int, default=100)
    ap.add_argument("--strikers", default=",".join(STRIKERS))
    ap.add_argument("--settings", default=",".join(DEFAULT_SETTINGS),
                    help=f"from {', '.join(SETTINGS)}")
    ap.add_argument("--perturbation", type=float, default=PERTURBATION,
                    help="replica k: impact speed x (1 + k p)")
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
    rows = ["| striker | setting | replicas | mean max δ (mm) | sd / mean (about the trend) | "
            "standard error / mean | mean shift vs default (± 1 s.e., paired blocks) |",
            "|---|---|---|---|---|---|---|"]
    for striker in strikers:
        base = None
        for setting in settings:
            x = ensemble(args.out, striker, setting, counts[striker], args.extra,
                         args.perturbation)
            mean, sd, se = stats(x)
            if base is None:
                base = x
                moved = "–"
            else:
                d, e = shift(base, x)
                moved = f"{d * 100:+.3f} % ± {e * 100:.3f} %"
            rows.append(f"| {STRIKERS[striker]} | {setting} | {x.size} | "
                        f"{mean * 1e3:.4f} | {sd / mean * 100:.2f} % | {se / mean * 100:.3f} % | "
                        f"{moved} |")
    text = "\n".join(rows)
    print(text)
    (args.out / "ensemble.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
