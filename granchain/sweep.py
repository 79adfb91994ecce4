"""Sweeps: config -> run matrix -> executor -> store (the driver is the only writer).

``execute`` is what a worker runs for one scene: it never raises, it returns a RunResult
with status "failed" and the error instead, so one bad scene cannot stop a sweep.
"""

from __future__ import annotations

import json
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from granchain import analysis
from granchain.config import SweepConfig
from granchain.executors import Executor, SerialExecutor
from granchain.models import RunResult, SimulationError, select_level, simulate
from granchain.scene import Scene, bead_sensor_hertz, impact_energy
from granchain.store import StoreWriter


def execute(scene: Scene) -> RunResult:
    """Simulate one scene and derive its quantities; failures come back as results."""
    start = time.perf_counter()
    try:
        result = simulate(scene)
        result.derived = analysis.derive(
            result.histories, window=scene.analysis.window,
            arrival_at=scene.analysis.arrival_at,
            arrival_fraction=scene.analysis.arrival_fraction,
            a_wall=bead_sensor_hertz(scene), impact_energy=impact_energy(scene),
        )
    except SimulationError as exc:
        result = _failed(scene, str(exc))
    except Exception as exc:  # noqa: BLE001 - isolate the sweep from any one scene
        last = traceback.extract_tb(exc.__traceback__)[-1]
        where = f"{Path(last.filename).name}:{last.lineno}"
        result = _failed(scene, f"{type(exc).__name__}: {exc} (at {where})")
    result.wall_time = result.wall_time or time.perf_counter() - start
    return result


def _failed(scene: Scene, error: str) -> RunResult:
    return RunResult(run_id=scene.run_id, model=select_level(scene), status="failed",
                     error=error)


def match_key(scene: Scene) -> str:
    """Scenes that differ only in their offset share this key (energy-ratio matching)."""
    return scene.replace(offset=0.0).run_id


def scene_meta(scene: Scene) -> dict:
    return {"offset_m": scene.offset, "striker_mass_kg": scene.striker.mass,
            "match_key": match_key(scene)}


@dataclass
class SweepOutcome:
    total: int
    skipped: int
    done: list[RunResult] = field(default_factory=list)

    @property
    def failed(self) -> list[RunResult]:
        return [r for r in self.done if r.status != "ok"]


def plan(config: SweepConfig, store_statuses: dict[str, str], retry_failed: bool) -> list[Scene]:
    """Scenes still to run: unique run ids not yet stored (or stored as failed, if retried)."""
    todo, seen = [], set()
    for scene in config.scenes:
        rid = scene.run_id
        if rid in seen:
            continue
        seen.add(rid)
        status = store_statuses.get(rid)
        if status == "ok" or (status == "failed" and not retry_failed):
            continue
        todo.append(scene)
    return todo


def run_sweep(
    config: SweepConfig,
    store_path: str | Path,
    executor: Executor | None = None,
    retry_failed: bool = False,
    on_result: Callable[[Scene, RunResult, int, int], None] | None = None,
) -> SweepOutcome:
    """Run what the store is missing; write each result as it arrives."""
    executor = executor or SerialExecutor()
    config_json = json.dumps(config.raw, sort_keys=True, default=str)
    with StoreWriter(store_path) as store:
        todo = plan(config, store.statuses(), retry_failed)
        unique = len({s.run_id for s in config.scenes})
        outcome = SweepOutcome(total=unique, skipped=unique - len(todo))
        for i, (scene, result) in enumerate(executor.map_unordered(execute, todo), start=1):
            store.write(result, scene.to_json(), config_json, scene_meta(scene))
            outcome.done.append(result)
            if on_result is not None:
                on_result(scene, result, i, len(todo))
    return outcome
