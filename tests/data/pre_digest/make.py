"""Writes tests/data/pre_digest/s.h5 (+ s.h5.shards/): a small store as granchain wrote it
before run digests and Fletcher-32 checksums (issue 22 item 4). Run it with the code of
e2f98d4 on the path, from a checkout of that commit:

    PYTHONPATH=.:cli .venv/bin/python tests/data/pre_digest/make.py OUT_FOLDER

Three runs of the synthetic config: two ok (one chain1d, one dem-fe with a slow t_guide
history) and one failed; histories of a few samples, so the files stay small.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from granchain import quantities
from granchain.config import build_config
from granchain.models.base import RunResult
from granchain.quantities import AnalysisInputs
from granchain.store import StoreWriter
from granchain.sweep import scene_meta

RAW = {"name": "pre-digest", "offsets": ["0 mm", "40.5 mm"],
       "striker": {"masses": ["14.1 g", "113 g"]}}


def result(scene) -> RunResult:
    if scene.offset == 0 and scene.striker.mass > 0.1:
        return RunResult(run_id=scene.run_id, model="chain1d", status="failed",
                         error="SimulationError: energy grew", derived={})
    t = np.arange(121) * 1e-5
    force = 300.0 * np.clip(np.sin(np.pi * (t - 2e-4) / 3e-4), 0, None) * (t < 5e-4)
    histories = {"t": t, "sensor_force": force, "striker_force": force[::-1].copy(),
                 "energy_error": 1e-9 * np.sin(t / 1e-3),
                 "step_peak_force": np.array([force.max()])}
    units = {"t": "s", "sensor_force": "N", "striker_force": "N", "energy_error": "J",
             "step_peak_force": "N"}
    bases = {"sensor_force": "t", "striker_force": "t", "energy_error": "t"}
    model = "chain1d"
    if scene.offset > 0:
        model = "dem-fe"
        tg = np.arange(31) * 4e-5
        histories |= {"t_guide": tg, "guide_deflection": 1e-6 * np.sin(tg / 2e-4)}
        units |= {"t_guide": "s", "guide_deflection": "m"}
        bases |= {"guide_deflection": "t_guide"}
    out = RunResult(run_id=scene.run_id, model=model, status="ok", dt=1e-6,
                    n_steps=10 * 120, wall_time=0.01, histories=histories, units=units,
                    time_bases=bases)
    out.derived = quantities.derive(histories, AnalysisInputs.of_scene(scene), model)
    return out


def main(folder: Path) -> None:
    cfg = build_config(RAW)
    with StoreWriter(folder / "s.h5") as w:
        for scene in cfg.scenes:
            w.write(result(scene), scene.to_json(), json.dumps(RAW, sort_keys=True),
                    scene_meta(scene))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
