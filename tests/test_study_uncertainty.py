"""Uncertainty ensembles and Saltelli designs through the config and a sweep: reproducible
run ids from the seed, resumption that runs nothing twice, common random numbers paired by
match_key in real runs (issue 16 items 3 and 4)."""

from __future__ import annotations

import copy

import pytest

from granchain.config import build_config
from granchain.report.data import store_ensembles
from granchain.store import Store
from granchain.sweep import match_key, run_sweep

# a reduced chain (tests/scenes.py): five beads, 0.6 ms; straight (chain1d) and curved in
# rigid guides (dem2d)
RAW = {"name": "uq", "offsets": [0.0, "4 mm"], "striker": {"masses": ["56.5 g"]},
       "beads": {"count": 5}, "guides": {"rigid": True},
       "solver": {"t_end": "0.6 ms"}, "analysis": {"window": "0.4 ms", "arrival_at": "0.1 ms"},
       "uncertainty": {"samples": 4, "sampling": "sobol", "seed": 2, "inputs": {
           "striker.drop_height": {"normal": ["nominal", "5 %"]},
           "offsets": {"normal": ["nominal", "0.02 mm"]}}}}


def _raw(**uncertainty) -> dict:
    raw = copy.deepcopy(RAW)
    raw["uncertainty"] |= uncertainty
    return raw


def test_same_seed_same_run_ids_sample_major_with_crn_partners():
    """issue 16 item 3: the same seed gives the same scenes and run ids, another seed others;
    scenes come sample-major (every point's sample 0, then 1 ...); sample k of the curved
    point draws the straight one's drop height and its match_key is the straight sample k's
    run id; the straight point takes no offset draw."""
    scenes = build_config(_raw()).scenes
    assert [s.run_id for s in scenes] == [s.run_id for s in build_config(_raw()).scenes]
    other = build_config(_raw(seed=3)).scenes
    assert not {s.run_id for s in scenes} & {s.run_id for s in other}
    assert [s.sample for s in scenes] == [0, 0, 1, 1, 2, 2, 3, 3]
    for straight, curved in zip(scenes[::2], scenes[1::2], strict=True):
        assert straight.offset == 0 and curved.offset > 0
        s, c = dict(straight.draws), dict(curved.draws)
        assert set(s) == {"striker.drop_height"} and set(c) == {"striker.drop_height",
                                                                 "offsets"}
        assert s["striker.drop_height"] == c["striker.drop_height"]
        assert straight.striker.drop_height == s["striker.drop_height"]
        assert curved.offset == c["offsets"]
        assert match_key(curved) == straight.run_id
    heights = [dict(s.draws)["striker.drop_height"] for s in scenes[::2]]
    assert len(set(heights)) == 4


def test_a_resumed_ensemble_runs_nothing_twice(tmp_path):
    """issue 16 item 3: sweeping 2 Sobol samples, then 4 (scrambled Sobol points with one seed
    share their first 2), then 4 again runs 4, 4 and 0 runs: the second sweep runs only the
    missing samples. In real runs, the energy ratio of sample k over its straight partner k
    (common random numbers, match_key) spreads far less than the energy itself."""
    store = tmp_path / "uq.h5"
    first = run_sweep(build_config(_raw(samples=2)), store)
    assert (len(first.done), first.skipped) == (4, 0)
    second = run_sweep(build_config(_raw(samples=4)), store)
    assert (len(second.done), second.skipped) == (4, 4)
    assert run_sweep(build_config(_raw(samples=4)), store).done == []
    table = Store(store).summary
    assert (table["status"] == "ok").all() and len(table) == 8
    by_id = table.set_index("run_id")
    curved = table[table["offset_m"] > 0].copy()
    straight = by_id.loc[curved["match_key"]]
    assert curved["energy_ratio"].to_numpy() == pytest.approx(
        curved["energy_J"].to_numpy() / straight["energy_J"].to_numpy(), rel=1e-14)
    cv_energy = curved["energy_J"].std() / curved["energy_J"].mean()
    cv_ratio = curved["energy_ratio"].std() / curved["energy_ratio"].mean()
    assert cv_energy > 0.02 and cv_ratio < cv_energy / 10
    # the statistics per study point: grouped under the nominal offset the draws are about
    stats = store_ensembles(Store(store))
    assert stats["offset_mm"].tolist() == [0.0, 4.0]
    assert stats["striker_mass_g"].tolist() == [56.5, 56.5]
    assert stats["n_samples"].tolist() == [4, 4]
    assert stats["energy_ratio_mean"].iloc[0] == 1.0
    assert stats["energy_ratio_mean"].iloc[1] == pytest.approx(curved["energy_ratio"].mean())
    assert stats["energy_J_sd"].iloc[1] == pytest.approx(curved["energy_J"].std())
    assert stats["energy_ratio_q05"].iloc[1] == pytest.approx(
        curved["energy_ratio"].quantile(0.05))


def test_samples_differing_in_a_drawn_striker_mass_alone_are_distinct_scenes():
    """issue 16 item 3: Saltelli rows that differ only in the striker mass (or the offset)
    give scenes of their own drawn mass, not one scene for both."""
    raw = _raw()
    raw["uncertainty"] = {"seed": 2, "inputs": {
        "striker.masses": {"normal": ["nominal", "1 %"]},
        "striker.drop_height": {"normal": ["nominal", "1 %"]}}}
    raw["sensitivity"] = {"samples": 2}
    scenes = build_config(raw).scenes
    assert len(scenes) == 2 * 2 * (2 + 2)
    for s in scenes:
        assert s.striker.mass == dict(s.draws)["striker.masses"]
    assert len({s.run_id for s in scenes}) == len(scenes)


def test_sobol_indices_of_a_stored_saltelli_design(tmp_path):
    """issue 16 item 4: a Saltelli sweep (N = 16, D = 2) gives per scene and quantity S1, ST
    and their CIs from the store; on the straight chain (chain1d, no tangential contact)
    steel-steel friction changes nothing, so its total index is exactly 0, and the drop
    height takes all the energy's variance (S1 = ST = 1, within the CIs); the table and
    charts are written."""
    from granchain.report.sensitivity import store_indices, write_sensitivity

    raw = _raw()
    raw["offsets"] = [0.0]
    raw["uncertainty"] = {"seed": 2, "inputs": {
        "striker.drop_height": {"normal": ["nominal", "5 %"]},
        "contact.friction.steel_steel": {"uniform": [0.05, 0.15]}}}
    raw["sensitivity"] = {"method": "sobol", "samples": 16}
    run_sweep(build_config(raw), tmp_path / "s.h5")
    indices = store_indices(Store(tmp_path / "s.h5"))
    energy = indices[indices["quantity"] == "energy_J"].set_index("input")
    assert list(energy.index) == ["contact.friction.steel_steel", "striker.drop_height"]
    assert (energy["N"] == 16).all() and (energy["D"] == 2).all()
    assert (energy["runs"] == 64).all()
    assert energy.loc["contact.friction.steel_steel", "ST"] == 0.0
    height = energy.loc["striker.drop_height"]
    assert abs(height["ST"] - 1.0) <= height["ST_conf"] and height["ST"] > 0.8
    assert abs(height["S1"] - 1.0) <= height["S1_conf"] and height["S1"] > 0.8
    assert set(indices["quantity"]) == {"energy_J", "peak_force_N"}  # no ratio when straight
    written = write_sensitivity(indices, tmp_path / "out")
    assert set(written) == {"table", "energy_J", "peak_force_N"}
    table = __import__("pandas").read_csv(written["table"])
    assert list(table.columns[:4]) == ["offset_mm", "striker_mass_g", "quantity", "input"]
    assert len(table) == 4


def test_a_per_bead_saltelli_design_has_a_column_per_bead(tmp_path):
    """issue 23 item 7: a per_bead input on a chain of 5 beads is 5 of Saltelli's D columns
    (D = 6 with the drop height: N (D + 2) = 32 rows), named beads.radius[1] ... [5]: row
    AB_j of a base sample differs from its row A in bead j's radius alone (each bead its own
    input); the store's summary holds each bead's draw (in m) and the indices are per bead."""
    from granchain.report.sensitivity import store_indices

    raw = _raw()
    raw["offsets"] = [0.0]
    raw["uncertainty"] = {"seed": 2, "inputs": {
        "striker.drop_height": {"normal": ["nominal", "5 %"]},
        "beads.radius": {"truncnormal": ["nominal", "2 %", "-5 %", "+5 %"], "per_bead": True}}}
    raw["sensitivity"] = {"method": "sobol", "samples": 4}
    config = build_config(raw)
    columns = [f"beads.radius[{k}]" for k in range(1, 6)]
    assert config.study.uncertainty.keys == (*columns, "striker.drop_height")
    scenes = config.scenes
    assert len(scenes) == 4 * (6 + 2)
    a = scenes[0]
    for j in range(5):  # SALib's block: A, AB_1 ... AB_D, B
        ab = scenes[1 + j]
        changed = [k for k in range(5) if ab.beads.radius[k] != a.beads.radius[k]]
        assert changed == [j] and ab.striker.drop_height == a.striker.drop_height
    run_sweep(config, tmp_path / "s.h5")
    summary = Store(tmp_path / "s.h5").summary.set_index("run_id")
    assert all(summary.attrs["units"][c] == "m" for c in columns)
    for s in scenes[:8]:
        assert list(summary.loc[s.run_id, columns]) == list(s.beads.radius)
    indices = store_indices(Store(tmp_path / "s.h5"))
    peak = indices[indices["quantity"] == "peak_force_N"]
    assert list(peak["input"]) == [*columns, "striker.drop_height"]
    assert (peak["D"] == 6).all() and (peak["runs"] == 32).all()


@pytest.mark.parametrize(("change", "message"), [
    ({"sensitivity": {"samples": 4}, "uncertainty": None},
     "<config>: sensitivity: expected an uncertainty: section beside it, whose inputs the "
     "indices are of, got {samples: 4}"),
    ({"sensitivity": {"samples": 4}},
     "<config>: uncertainty.samples: not used with a sensitivity section (Saltelli's design "
     "gives the rows: set sensitivity.samples, its N)"),
    ({"contact": {"alpha_n": {"steel_steel": 0.01, "steel_guide": 0.1}},
      "uncertainty": {"samples": 2, "inputs": {"contact.alpha_n": {"normal": ["nominal",
                                                                              "1 %"]}}}},
     "<config>: uncertainty.inputs.contact.alpha_n: expected a key of one value, got a key "
     "whose roles differ ({steel_steel: 0.01, steel_guide: 0.1}): draw "
     "contact.alpha_n.steel_steel or contact.alpha_n.steel_guide"),
])
def test_sections_that_cannot_go_together_are_refused_in_one_line(change, message):
    """issue 16 items 3 and 4: a sensitivity section without inputs, an ensemble's sample
    count beside Saltelli's, and a per-role key drawn whole where its roles differ."""
    from granchain.config import ConfigError

    raw = _raw()
    for key, value in change.items():
        if value is None:
            raw.pop(key)
        else:
            raw[key] = value
    with pytest.raises(ConfigError) as info:
        build_config(raw)
    assert str(info.value) == message


def test_replicas_of_an_ensemble_are_not_samples(tmp_path):
    """issue 16 item 3: with analysis.replicas, the perturbed replicas follow the study's
    points; the ensemble statistics count each point's samples (replica 0) only, and group
    them at the nominal offset as without replicas."""
    raw = _raw(samples=2)
    raw["analysis"] = dict(raw["analysis"], replicas=1)
    config = build_config(raw)
    assert [s.replica for s in config.scenes] == [0] * 4 + [1] * 4
    store = tmp_path / "uq.h5"
    run_sweep(config, store)
    stats = store_ensembles(Store(store))
    assert stats["offset_mm"].tolist() == [0.0, 4.0]
    assert stats["n_samples"].tolist() == [2, 2]
    base = Store(store).summary
    base = base[(base["replica"] == 0) & (base["offset_m"] > 0)]
    assert stats["energy_J_mean"].iloc[1] == pytest.approx(base["energy_J"].mean(), rel=1e-14)
