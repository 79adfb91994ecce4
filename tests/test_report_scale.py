"""`granchain report` and `show` at scale (issue 14 item 1): their cost grows with the runs
only through one pass over the summaries, never through each run's history or scene.

The stores are the store benchmark's synthetic ones (benchmarks/bench_store.py ``grow``): a
few runs written through the writer, the rest copies of them, every run its own striker
mass at Δ = 0, one parameter variant.
"""

from __future__ import annotations

import json

import pytest

from benchmarks.bench_store import grow
from granchain.config import build_config
from granchain.keys import replace_path
from granchain.report import figures, variants, write_report
from granchain.report.data import load
from granchain.store import Store

SIZES = (600, 3000)
pytestmark = pytest.mark.filterwarnings("ignore:energy_ratio")


@pytest.fixture(scope="module")
def stores(tmp_path_factory) -> dict[int, object]:
    raw = {"name": "bench", "offsets": ["0 mm"], "striker": {"masses": ["14.1 g"]}}
    base = build_config(raw).scenes[0]
    out = {}
    for n in SIZES:
        path = tmp_path_factory.mktemp(f"scale{n}") / "s.h5"
        grow(path, n, 20, json.dumps(raw, sort_keys=True), base)
        out[n] = path
    return out


def test_report_reads_histories_independent_of_runs(stores, tmp_path, monkeypatch):
    """issue 14 item 1: a report reads the histories of the runs its figures draw (at most
    MAP_ROWS strikers per force map, one per profile), the same number at 600 and 3000 runs;
    it used to read every run's."""
    reads: list[str] = []
    history = Store.run

    def counting(self, run_id):
        reads.append(run_id)
        return history(self, run_id)

    monkeypatch.setattr(Store, "run", counting)
    counts = {}
    for n, path in stores.items():
        reads.clear()
        written = write_report(path, tmp_path / str(n))
        counts[n] = len(set(reads))
        assert "force_maps" in written
        assert len(open(written["summary"]).readlines()) == n + 1
    # the map's 64 rows, the lightest and heaviest strikers' profiles among them
    assert counts == {600: 64, 3000: 64}  # figures.MAP_ROWS


def test_force_map_rows_at_scale(stores, tmp_path):
    """issue 14 item 1: a force map of more than MAP_ROWS striker masses draws MAP_ROWS of
    them evenly in rank, the lightest and the heaviest included, and says so on its axis."""
    masses = [float(m) for m in range(1, 1001)]
    picked = figures.map_masses(masses)
    assert len(picked) == figures.MAP_ROWS
    assert picked[0] == 1.0 and picked[-1] == 1000.0
    assert picked == sorted(set(picked))
    assert figures.map_masses(masses[:13]) == masses[:13]  # the paper's 13: every one
    data = load(stores[3000])
    fig = figures.force_maps(data)
    ax = fig.axes[0]
    assert ax.get_ylabel() == f"striker mass M (g, {figures.MAP_ROWS} of 3000)"
    assert len(ax.get_yticks()) == figures.MAP_TICKS


def test_find_variants_parses_scenes_independent_of_runs(stores, monkeypatch):
    """issue 14 item 1: find_variants parses one scene per grouping key, so a single-variant
    store of 600 or 3000 runs costs the same number of JSON parses (it parsed every run's)."""
    parses = []

    class CountingJson:
        @staticmethod
        def loads(text):
            parses.append(1)
            return json.loads(text)

    monkeypatch.setattr(variants, "json", CountingJson)
    for n, path in stores.items():
        with Store(path) as s:
            attrs = s.run_attrs()
        parses.clear()
        found = variants.find_variants(attrs)
        assert len(found.labels) == n and not found.many
        assert set(found.labels.values()) == {""}
        assert len(parses) == 1


def test_grouping_key_blanks_only_what_a_signature_leaves_out():
    """issue 14 item 1: two scenes share a grouping key only if their signatures are equal:
    the key blanks offset, striker mass and the replica number (and a replica's impact
    speed), and keeps every other field, the masses of the beads and of the top plate too."""
    raw = {"name": "k", "offsets": ["0 mm", "11.4 mm"], "striker": {"masses": ["14.1 g", "1 kg"]},
           "analysis": {"replicas": 1}}
    scenes = build_config(raw).scenes
    keys = {(s.replica > 0, variants.grouping_key(s.to_json(), s.replica > 0)) for s in scenes}
    assert len(keys) == 2  # the configured scenes and their replicas
    for path, value in (("beads.mass", 0.03), ("guides.top_plate.mass", 0.1),
                        ("contact.alpha_n", 0.05), ("striker.impact_velocity", 0.5)):
        changed = replace_path(scenes[0], path, value)
        assert variants.grouping_key(changed.to_json()) != \
            variants.grouping_key(scenes[0].to_json()), path
        assert variants.signature(json.loads(changed.to_json())) != \
            variants.signature(json.loads(scenes[0].to_json())), path
    # a key found twice (a nested field of that name) is not blanked at all
    nested = '{"guides":{"offset":1},"offset":2}'
    assert variants.grouping_key(nested) == nested
