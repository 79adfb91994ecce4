"""Replicas (analysis.replicas): perturbed copies of each scene that measure a derived
quantity's intrinsic spread, carried through the matrix, the store and the report."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from granchain import study
from granchain.config import ConfigError, _StudyBase, build_config
from granchain.report import data, markdown
from granchain.store import Store
from granchain.sweep import run_sweep
from tests.helpers_child import run_measured
from tests.scenes import make_scene


def _raw(replicas: int | None, perturbation: float = 1e-9) -> dict:
    raw = {"name": "replicas", "offsets": [0.0, 40.5e-3],
           "striker": {"masses": [14.1e-3, 28.2e-3]}}
    if replicas is not None:
        raw["analysis"] = {"replicas": replicas, "replica_perturbation": perturbation}
    return raw


def test_replicas_leave_the_configured_run_ids_alone_and_follow_the_matrix():
    plain = build_config(_raw(None)).scenes
    with_two = build_config(_raw(2)).scenes
    assert [s.run_id for s in build_config(_raw(0)).scenes] == [s.run_id for s in plain]
    assert len(with_two) == 3 * len(plain)
    assert [s.run_id for s in with_two[:len(plain)]] == [s.run_id for s in plain]
    replicas = with_two[len(plain):]
    assert len({s.run_id for s in with_two}) == len(with_two)  # every replica runs
    for i, s in enumerate(replicas):
        k, base = divmod(i, len(plain))
        assert s.replica == k + 1 and s.replica_of == plain[base].run_id
        v0 = plain[base].striker.impact_velocity
        assert s.striker.impact_velocity == pytest.approx(v0 * (1 + (k + 1) * 1e-9), rel=1e-15)
        unperturbed = s.replace(striker=plain[base].striker, replica=0, replica_of="")
        assert unperturbed.run_id == plain[base].run_id and unperturbed == with_two[base]


def test_replicas_past_the_study_limit_are_refused_before_any_scene_is_built(monkeypatch):
    """analysis.replicas had no bound: 1e8 replicas of 3 scenes built every replica scene
    (GBs, no answer). scenes x (1 + replicas) past study MAX_POINTS (lowered to 12 here)
    is one line naming analysis.replicas, the count and the limit, before any scene of a
    plain config, a study or a deferred study is built; at the limit the config loads."""
    monkeypatch.setattr(study.axes, "MAX_POINTS", 12)
    assert len(build_config(_raw(2)).scenes) == 12  # 4 scenes x 3: at the limit
    builds = []
    monkeypatch.setattr(_StudyBase, "_build", lambda self, *a: builds.append(1))
    monkeypatch.setattr("granchain.config._expand", lambda *a, **k: builds.append(1))
    cases = [(_raw(3), "4 scenes x (1 + 3 replicas) = 16 runs"),
             (_raw(1) | {"matrix": {"beads.count": [5, 6]}},
              "8 scenes x (1 + 1 replicas) = 16 runs")]
    for deferred in (False, True):  # a deferred study: StudyScenes, built on demand
        monkeypatch.setattr(study, "FULL_CHECK_POINTS", 2 if deferred else 10_000)
        for raw, count in cases:
            start = time.perf_counter()
            with pytest.raises(ConfigError) as exc:
                build_config(raw)
            assert time.perf_counter() - start < 5
            assert str(exc.value) == (f"<config>: analysis.replicas: {count}, more than a "
                                      "study can hold (12); use fewer replicas")
    assert not builds


def test_the_cli_refuses_a_hundred_million_replicas_in_one_line():
    """`granchain sweep configs/smoke.yaml --dry-run --set analysis.replicas=100000000` hung
    building 3e8 scenes: now one line naming the key, the count and the limit, exit 2,
    within seconds (a child, so that a hang fails on its timeout)."""
    code, lines, seconds, _ = run_measured(
        "sweep", "configs/smoke.yaml", "--dry-run", "--set", "analysis.replicas=100000000",
        timeout=60)
    assert (code, lines) == (2, [
        "granchain: error: --set analysis.replicas=100000000: analysis.replicas: 3 scenes x "
        "(1 + 100,000,000 replicas) = 300,000,003 runs, more than a study can hold "
        "(1,000,000); use fewer replicas"])
    assert seconds < 30


def test_spread_of_the_momentum_follows_hertz_scaling(tmp_path):
    """Without gravity a Hertz chain with Tsuji damping is scale-invariant: impact speed x
    (1 + e) scales forces by (1 + e)^(6/5) and times by (1 + e)^(-1/5), so the momentum the
    sensor receives scales with (1 + e). Replicas at e = k eps, k = 0, 1, 2, therefore have a
    standard deviation of eps x (momentum), while the peak force's is (6/5) eps x peak."""
    eps = 1e-3
    raw = {"name": "replicas", "offsets": [0.0], "striker": {"masses": [14.1e-3],
                                                             "impact_velocity": 0.443},
           "gravity": 0.0, "analysis": {"replicas": 2, "replica_perturbation": eps,
                                        "window": "3 ms"}}
    config = build_config(raw)
    store = tmp_path / "replicas.h5"
    run_sweep(config, store)
    table = data.summary_table(Store(store))
    assert list(table["replica"]) == [0, 1, 2]
    base = data.ok_rows(table)
    assert len(base) == 1 and base["replicas_ok"].iloc[0] == 2
    row = base.iloc[0]
    assert row["impulse_Ns_spread"] / row["impulse_Ns"] == pytest.approx(eps, rel=0.02)
    assert row["peak_force_N_spread"] / row["peak_force_N"] == pytest.approx(1.2 * eps, rel=0.1)
    # the spread is the sample standard deviation of the three stored runs
    assert row["energy_J_spread"] == pytest.approx(np.std(table["energy_J"], ddof=1), rel=1e-12)
    assert np.isnan(row["max_deflection_mm_spread"])  # a straight chain has no guide
    md = markdown.pivot_table(table)
    assert md.count("\n") == 2  # one mass row: replicas are not listed as scenes


def test_the_report_quotes_the_deflection_spread_of_curved_scenes():
    import pandas as pd

    rows = [("a", 40.5, 14.1, 0, "", 1.00e-4), ("b", 40.5, 14.1, 1, "a", 1.02e-4),
            ("c", 40.5, 14.1, 2, "a", 0.98e-4), ("s", 0.0, 14.1, 0, "", 0.0)]
    table = pd.DataFrame({
        "run_id": [r[0] for r in rows], "offset_mm": [r[1] for r in rows],
        "striker_mass_g": [r[2] for r in rows], "replica": [r[3] for r in rows],
        "replica_of": [r[4] for r in rows], "status": "ok", "peak_force_N": 100.0,
        "impulse_Ns": 0.02, "energy_J": 3e-5, "energy_ratio": 0.8,
        "max_deflection_mm": [r[5] * 1e3 for r in rows]})
    out = data.with_spread(table)
    base = out[out["run_id"] == "a"].iloc[0]
    assert base["replicas_ok"] == 2
    assert base["max_deflection_mm_spread"] == pytest.approx(0.002, rel=1e-9)  # std of 3
    assert base["peak_force_N_spread"] == 0.0
    assert "its 2 ok replicas" in markdown.replica_note(out)[0]
    assert "0.1 ± 0.002 mm" in markdown.pivot_table(out)


def test_curved_chain_guide_deflection_amplifies_a_perturbation_its_forces_do_not():
    """Why the maximum deflection is reported with a spread: in the undamped soft guides the
    beads' rattling amplifies a 1e-9 change of the impact speed until it shows in the guide's
    slow response, while the force quantities move by the perturbation's own size."""
    from granchain.sweep import execute

    scene = make_scene({}, mass=678e-3, offset=40.5e-3)
    v = scene.striker.impact_velocity
    a = execute(scene)
    b = execute(scene.replace(striker=dataclasses.replace(scene.striker,
                                                          impact_velocity=v * (1 + 1e-9))))
    assert a.status == b.status == "ok"
    for q in ("peak_force_N", "energy_J", "impulse_Ns"):
        assert abs(b.derived[q] / a.derived[q] - 1) < 1e-7, q
    t = a.histories["t_guide"]
    d_a, d_b = a.histories["guide_deflection"], b.histories["guide_deflection"]
    scale = np.abs(d_a).max()
    early, late = t < 5e-3, t > 30e-3
    assert np.abs(d_b - d_a)[early].max() < 1e-6 * scale  # still the perturbation's size
    assert np.abs(d_b - d_a)[late].max() > 1e-4 * scale  # amplified by 1e5 and more
    assert abs(b.derived["max_deflection_m"] / a.derived["max_deflection_m"] - 1) > 1e-5
