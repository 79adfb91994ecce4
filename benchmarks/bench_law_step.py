"""chain1d's Verlet step before and after the normal-law interface (issue 23 item 2).

Runs the kernel of an older commit (its granchain/core, extracted with ``git archive`` and
imported as a package of its own) and today's on the paper's straight chain at 113 g, in
alternating CPU-time pairs in one process (docs/performance.md), after checking that both
give bit-identical samples; prints each pair and the median ratio new / old. Also times
today's kernel with Thornton's law on every contact.

    .venv/bin/python benchmarks/bench_law_step.py [commit] [pairs]
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from granchain.config import apply_overrides, build_config
from granchain.core import chain1d as new_kernel
from granchain.core import structs as new_structs
from granchain.models.chain1d import build_chain, build_laws, initial_state

STEPS = 400_000
SAMPLE_EVERY = 50


def old_core(commit: str, where: Path):
    """The kernels of ``commit``, importable as ``oldcore``."""
    archive = subprocess.run(["git", "archive", commit, "granchain/core"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(where)], input=archive, check=True)
    (where / "granchain" / "core").rename(where / "oldcore")
    for path in (where / "oldcore").rglob("*.py"):
        path.write_text(path.read_text().replace("granchain.core", "oldcore"))
    sys.path.insert(0, str(where))
    import oldcore.chain1d
    import oldcore.structs

    return oldcore.chain1d, oldcore.structs


def main(commit: str = "ba3f7a9", pairs: int = 15) -> None:
    scene = build_config(apply_overrides({"offsets": [0.0]},
                                         ["striker.masses=[113 g]"])).scenes[0]
    chain = build_chain(scene)
    start = initial_state(scene, chain)
    with tempfile.TemporaryDirectory() as tmp:
        kernel, structs = old_core(commit, Path(tmp))
        old_chain = structs.Chain1d(*chain[:5])

        def run(k, s, ch, laws=None):
            state = s.Chain1dState(height=start.height.copy(), velocity=start.velocity.copy())
            steps = s.Chain1dFixedSteps(dt=2e-9, n_steps=STEPS, sample_every=SAMPLE_EVERY,
                                        energy_scale=1.0, energy_tolerance=1e9)
            samples = s.chain1d_samples(STEPS // SAMPLE_EVERY + 1, chain.mass.shape[0])
            args = (ch, state, steps, samples) if laws is None else (ch, state, steps, samples,
                                                                     laws)
            t0 = time.process_time()
            k.integrate_chain1d(*args)
            return time.process_time() - t0, samples

        run(kernel, structs, old_chain)
        run(new_kernel, new_structs, chain)
        _, a = run(kernel, structs, old_chain)
        _, b = run(new_kernel, new_structs, chain)
        assert (a.contact_force == b.contact_force).all() and (a.energy == b.energy).all()
        ratios = []
        for i in range(pairs):
            first_old = i % 2 == 0
            t1, _ = run(*((kernel, structs, old_chain) if first_old
                          else (new_kernel, new_structs, chain)))
            t2, _ = run(*((new_kernel, new_structs, chain) if first_old
                          else (kernel, structs, old_chain)))
            t_old, t_new = (t1, t2) if first_old else (t2, t1)
            ratios.append(t_new / t_old)
            print(f"pair {i}: old {t_old / STEPS * 1e9:.1f} ns/step, "
                  f"new {t_new / STEPS * 1e9:.1f} ns/step, ratio {t_new / t_old:.4f}")
        print(f"median ratio new / old: {np.median(ratios):.4f} over {pairs} pairs")
    thornton = build_config(apply_overrides({"offsets": [0.0]}, [
        "striker.masses=[113 g]", "contact.normal_law.steel_steel=thornton"])).scenes[0]
    laws = build_laws(thornton)
    run_t = [run(new_kernel, new_structs, chain, laws._replace(state=laws.state.copy()))[0]
             for _ in range(5)]
    print(f"thornton: {min(run_t) / STEPS * 1e9:.1f} ns/step")


if __name__ == "__main__":
    main(*(sys.argv[1:2] or ["ba3f7a9"]), *(int(a) for a in sys.argv[2:3]))
