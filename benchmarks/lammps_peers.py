"""The paper's straight chain, granchain's chain1d and LAMMPS side by side (issue 25 item 5).

    make bench-peers
    .venv/bin/python benchmarks/lammps_peers.py --lmp .venv-lammps/bin/lmp [--repeats 5]

The chain is configs/paper.yaml's straight one (21 uniform steel beads, 9.53 mm, 28.2 g,
a flat striker, the flat sensor) with one striker (``--mass``, default 113 g) and what
LAMMPS's side needs set alike on both: g = 0 (no settle: every contact just touches at
t = 0, and the paper's v0 = sqrt(2 g h) = 0.443 m/s given as ``striker.impact_velocity``),
damping off (``contact.alpha_n: 0``; chain1d has no friction, LAMMPS none set). The paper's
own solver settings stay: velocity Verlet at chain1d's auto dt, t_end auto, sample_rate
1 MHz. LAMMPS gets the same chain, dt, steps and sample stride
(benchmarks/lammps_chain.py: pair granular, Hertz per type pair, the flat striker and
sensor as per-type-pair coefficients with the flat-contact radius, fix nve/sphere, run
serially with one OpenMP thread) and prints, at the same stride as granchain's samples,
every body's z-force, from which every contact's force follows; granchain stores every
contact's force (``contact_forces``). So both sides write the same output.

Cost, in CPU time (the machine is shared and noisy: wall time is not a measure here), each
side run ``--repeats`` times at two run lengths alternating (the paper's steps, and
LONG_FACTOR times as many): the cost per step is (CPU(long) − CPU(short)) / (the steps
between), start-up, compilation, set-up and the analysis cancelling (each length's
smallest CPU time of the repeats); the cost per run is the paper run's smallest CPU time
whole: granchain's ``models.base.simulate`` in this process (kernels warm: compiled and
loaded before the first timing), LAMMPS's process from its start (user + system, its
children's counters). Wall times (LAMMPS's own ``Loop time``, the kernel's recorded
wall time) are left out: on this loaded machine they ran 0.4-2.5 times the CPU time.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.lammps_chain import (  # noqa: E402
    LAMMPS_OUTPUTS,
    LEVEL,
    history_difference,
    lammps_input,
    lammps_versions,
    run_lammps,
)
from granchain.assembly import assemble  # noqa: E402
from granchain.config import load_config  # noqa: E402
from granchain.models.base import simulate  # noqa: E402
from granchain.scene import Scene  # noqa: E402

PAPER = ROOT / "configs" / "paper.yaml"
V0 = math.sqrt(2 * 9.81 * 0.01)  # m/s: the paper's drop from h = 1 cm, given as a speed
LONG_FACTOR = 4  # the longer run: 4 x the paper's steps (the striker stays in the box)
HISTORY_TOLERANCE = 1e-6  # of each contact's peak: issue 25's target
SPEEDUP_TARGET = 30.0  # chain1d at least 30 x cheaper per step


def peer_overrides(mass: str) -> list[str]:
    """configs/paper.yaml's straight chain as LAMMPS's side holds it (module docstring)."""
    return ["offsets=[0 mm]", f"striker.masses=[{mass}]", "gravity=0 m/s^2",
            "solver.settle=false", "contact.alpha_n=0", f"striker.impact_velocity={V0!r} m/s"]


def peer_scene(mass: str, *overrides: str) -> Scene:
    """The one scene of the paper's straight chain with ``mass``'s striker."""
    scenes = load_config(PAPER, [*peer_overrides(mass), *overrides]).scenes
    if len(scenes) != 1:
        raise ValueError(f"{PAPER.name} with {overrides} gives {len(scenes)} scenes, not 1")
    return scenes[0]


def long_scene(mass: str) -> Scene:
    """``peer_scene(mass)`` run LONG_FACTOR times as many steps (the longer timing run)."""
    plan = LEVEL.plan(peer_scene(mass))
    return peer_scene(mass, f"solver.t_end={LONG_FACTOR * plan.steps * plan.dt!r} s")


def granchain_cpu(scene: Scene) -> float:
    """CPU time (s) of ``models.base.simulate`` of ``scene`` at chain1d, in this process."""
    start = time.process_time()
    simulate(scene, LEVEL)
    return time.process_time() - start


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lmp", default=str(ROOT / ".venv-lammps" / "bin" / "lmp"),
                        help="the lmp of the LAMMPS venv (make bench-lammps builds it)")
    parser.add_argument("--mass", default="113 g", help="the striker (one of the paper's)")
    parser.add_argument("--repeats", type=int, default=5, help="runs of each length per side")
    args = parser.parse_args(argv)
    command = " ".join(shlex.quote(a) for a in [sys.executable, *sys.argv])
    scene = peer_scene(args.mass)
    x, plan = assemble(scene), LEVEL.plan(scene)
    dt, every, steps = plan.dt, plan.strides["t"], plan.steps
    longer = long_scene(args.mass)
    long_steps = LEVEL.plan(longer).steps
    print(f"{PAPER.relative_to(ROOT)} {' '.join(peer_overrides(args.mass))}: {x.count} beads "
          f"({x.radius[1] * 1e3:g} mm, {x.mass[1] * 1e3:g} g), striker "
          f"{x.mass[0] * 1e3:g} g at {scene.striker.impact_velocity:.4g} m/s, pure Hertz, "
          f"velocity Verlet at dt = {dt:.6g} s, {steps} steps, a sample every {every} steps; "
          f"the long run {long_steps} steps")
    print(f"command: {command}")
    print(f"LAMMPS: {lammps_versions(args.lmp)}, serial (one process, one OpenMP thread)")
    simulate(scene, LEVEL)  # compile or load chain1d's kernel before any timing
    lengths = {"short": (scene, steps), "long": (longer, long_steps)}
    cpu: dict[tuple[str, str], list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "forces.txt"
        lammps = run_lammps(args.lmp, lammps_input(scene, str(out)), out)  # the compared
        scripts = {(o, length): lammps_input(scene, str(out), steps=n, output=o)
                   for o in LAMMPS_OUTPUTS for length, (_, n) in lengths.items()}
        for _ in range(args.repeats):  # the sides, outputs and lengths alternate
            for length, (here, _) in lengths.items():
                cpu.setdefault(("granchain", length), []).append(granchain_cpu(here))
                for o in LAMMPS_OUTPUTS:
                    run = run_lammps(args.lmp, scripts[o, length], out, read=False)
                    cpu.setdefault((o, length), []).append(run.cpu_time)
    h = simulate(scene, LEVEL).histories
    if lammps.step.tolist() != list(range(0, steps + 1, every)):
        raise RuntimeError("LAMMPS printed other steps than granchain's samples")
    per_contact = history_difference(h["contact_forces"], lammps.contact_forces)
    wall = np.abs(h["sensor_force"] - lammps.wall_force).max() / h["sensor_force"].max()
    peak = np.abs(h["contact_forces"]).max()
    overall = np.abs(h["contact_forces"] - lammps.contact_forces).max() / peak
    between = long_steps - steps

    def per_step(side: str) -> float:
        return (min(cpu[side, "long"]) - min(cpu[side, "short"])) / between

    def spread(side: str) -> str:
        each = [(b - a) / between * 1e9
                for a, b in zip(cpu[side, "short"], cpu[side, "long"], strict=True)]
        return f"{min(each):.0f}-{max(each):.0f}"

    ours, ours_run = per_step("granchain"), min(cpu["granchain", "short"])
    load = " ".join(Path("/proc/loadavg").read_text().split()[:3])
    print(f"\nCPU time, {args.repeats} alternating repeats of each side, output and length "
          f"(load average at the end: {load}):\n")
    print("| side | output at every sample | cost per step (ns) | per-repeat differences "
          "(ns) | cost per run (s) | LAMMPS / chain1d per step | per run |")
    print("|---|---|---|---|---|---|---|")
    print(f"| granchain chain1d (`models.base.simulate`, warm) | every contact's force "
          f"(`contact_forces`) and the run's other histories | {ours * 1e9:.1f} | "
          f"{spread('granchain')} | {ours_run:.4f} | | |")
    ratios = {}
    for o, what in zip(LAMMPS_OUTPUTS, ("every body's z-force and the wall force (`fix "
                                         "print`: what is compared)",
                                         "every atom's id and z-force (`dump custom`)",
                                         "none"), strict=True):
        theirs, run_cost = per_step(o), min(cpu[o, "short"])
        ratios[o] = theirs / ours
        print(f"| LAMMPS (`lmp -in`, serial, from its start) | {what} | {theirs * 1e9:.0f} | "
              f"{spread(o)} | {run_cost:.3f} | {ratios[o]:.0f}x | {run_cost / ours_run:.0f}x |")
    ratio = ratios["print"]
    print(f"\nhistories at equal dt, the paper's run: the wall force within {wall:.1e} of its "
          f"peak; every contact's within {per_contact.max():.1e} of its own peak "
          f"(worst: contact {int(per_contact.argmax())}), {overall:.1e} of the largest peak "
          f"({peak:.3f} N)")
    ok_history = per_contact.max() <= HISTORY_TOLERANCE
    ok_speed = ratio >= SPEEDUP_TARGET
    print(f"\n{'PASS' if ok_history else 'FAIL'}: every contact's history within "
          f"{HISTORY_TOLERANCE:g} of its peak")
    # the cost target is a benchmark on a noisy machine: reported, not the exit status
    print(f"{'MET' if ok_speed else 'NOT MET'}: chain1d {ratio:.0f}x cheaper per step than "
          f"LAMMPS writing the same output ({'>=' if ok_speed else '<'} {SPEEDUP_TARGET:g}x; "
          f"against LAMMPS writing nothing: {ratios['none']:.0f}x)")
    return 0 if ok_history else 1


if __name__ == "__main__":
    sys.exit(main())
