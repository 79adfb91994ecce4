"""Shared test support. Scenes come from tests/scenes.py, the one scene builder of the tests
and the benchmarks; its names are re-exported here for the modules that import them from
the conftest."""

from __future__ import annotations

from tests.scenes import CONSERVATIVE, make_scene, reduced_scene, with_solver

__all__ = ["CONSERVATIVE", "make_scene", "reduced_scene", "with_solver"]
