"""The study's configs (docs/validation.md, "The study"): configs/rig.yaml is the paper's model
plus the rig's mechanisms at their documented values, and configs/calibrated.yaml differs
from it in the three fitted keys only, each inside its physical bounds."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from granchain.config import load_config

ROOT = Path(__file__).resolve().parents[1]
# the fitted keys and their bounds (benchmarks/validation_study.py, docs/validation.md c)
FITTED = {"alpha_steel_steel": (0.005, 0.077), "top_slide_force": (1.0, 100.0),
          "loss_factor": (0.05, 0.15)}


def _scenes(name: str):
    return load_config(str(ROOT / "configs" / name)).scenes


def test_rig_is_the_paper_matrix_with_the_documented_mechanisms() -> None:
    """issue 17 item 4: the full model carries each mechanism at its documented value
    (docs/model.md 2.5, 2.6, 6.5, 14.2, 15, 16.2) over the paper's 52 scenes."""
    rig, paper = _scenes("rig.yaml"), _scenes("paper.yaml")
    assert [(s.offset, s.striker.mass) for s in rig] == [(s.offset, s.striker.mass)
                                                          for s in paper]
    s = rig[-1]
    assert (s.guides.tubes_per_side, s.guides.tube_angle) == (2, pytest.approx(math.pi / 4))
    assert s.guides.material.name == "ptfe_viscoelastic"
    assert s.guides.material.loss_factor == 0.1
    assert s.guides.top_slide_force == 5.0
    assert s.guides.top_plate.mass is None  # refused with viscoelastic guides
    assert s.contact.damping("steel_steel")[0] == 0.01
    assert s.contact.damping("steel_guide")[0] == 0.217  # e = 0.75 on PTFE
    assert (s.sensor_stiffness, s.sensor_cap_mass) == (1e9, pytest.approx(5.2e-3))
    assert (s.analysis.signal, s.analysis.sensor_bandwidth, s.analysis.preload) == (
        "transducer", 36e3, "subtract")


def _fitted(scene) -> dict[str, float]:
    return {"alpha_steel_steel": scene.contact.damping("steel_steel")[0],
            "top_slide_force": scene.guides.top_slide_force,
            "loss_factor": scene.guides.material.loss_factor}


def test_calibrated_changes_three_keys_within_their_bounds() -> None:
    """issue 17 item 4: configs/calibrated.yaml is the full model with at most three keys
    fitted, each inside its documented range; everything else as in configs/rig.yaml."""
    rig, calibrated = _scenes("rig.yaml"), _scenes("calibrated.yaml")
    assert len(calibrated) == len(rig) == 52
    for a, b in zip(rig, calibrated, strict=True):
        values = _fitted(b)
        for key, (lo, hi) in FITTED.items():
            assert lo <= values[key] <= hi, key
        assert values != _fitted(a)
        same = b.replace(
            contact=dataclasses.replace(b.contact, alpha_n=a.contact.alpha_n),
            guides=dataclasses.replace(b.guides, top_slide_force=a.guides.top_slide_force,
                                       material=a.guides.material))
        assert same.run_id == a.run_id
