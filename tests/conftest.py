"""Shared fixtures: scenes built from the paper's defaults with small, explicit changes."""

from __future__ import annotations

import dataclasses

import pytest

from granchain.config import build_config


def make_scene(overrides: dict | None = None, mass: float | None = None, offset: float = 0.0):
    """One scene of the default (paper) config with ``overrides`` merged into the raw YAML."""
    raw = {"name": "test", "offsets": [offset]}
    if mass is not None:
        raw["striker"] = {"masses": [mass]}
    for key, value in (overrides or {}).items():
        node = raw
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    scenes = build_config(raw).scenes
    assert len(scenes) == 1
    return scenes[0]


def with_solver(scene, **changes):
    return scene.replace(solver=dataclasses.replace(scene.solver, **changes))


CONSERVATIVE = {"contact.alpha_n": 0.0, "gravity": 0.0, "striker.impact_velocity": 0.443}


@pytest.fixture
def scene_factory():
    return make_scene
