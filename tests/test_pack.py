"""One file to share (issue 22 item 8): ``granchain store pack STORE OUT.h5`` writes one
self-contained HDF5 file (a layout-1 store: every run in it, no external link) that every
command and plain h5py read with the source deleted, a consistent snapshot while a sweep
writes the source; a sweep into the pack resumes it."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

import granchain.store as store_mod
from granchain.config import build_config, load_config
from granchain.executors import SerialExecutor
from granchain.netcdf import read_netcdf
from granchain.store import LAYOUT, Store, StoreWriter, check_store, pack, shards_dir
from granchain.sweep import run_sweep, scene_meta
from granchain_cli.main import cli
from tests.helpers_store import as_layout_1, make_store, raw_config, synthetic_result

ROOT = Path(__file__).resolve().parents[1]
OFFSETS, MASSES = (0.0, 40.5), (14.1, 113.0, 678.0)
DATA = "quantity,offset_mm,striker_mass_g,value,std,unit\npeak_force,0,14.1,300,15,N\n" \
       "peak_force,40.5,678,900,45,N\n"


def invoke(*args) -> tuple[int, str]:
    r = CliRunner().invoke(cli, [str(a) for a in args], prog_name="granchain")
    return r.exit_code, r.output


def _store_files(path: Path) -> list[Path]:
    """Every file and folder of the store at ``path`` (what mailing STORE alone leaves out)."""
    return sorted(p for p in path.parent.iterdir() if p.name.startswith(path.name))


def _delete(path: Path) -> None:
    for p in _store_files(path):
        shutil.rmtree(p) if p.is_dir() else p.unlink()


def _every_output(a: Path, b: Path, data: Path, rid: str, out: Path) -> dict[str, object]:
    """What show, report, export, compare, plot and store check print and write for the stores
    ``a`` and ``b`` (their folder's path replaced by "<dir>")."""
    out.mkdir()
    got: dict[str, object] = {}
    for name, args in {
        "show": ["show", a], "show csv": ["show", a, "--format", "csv"],
        "show json": ["show", a, "--format", "json"], "show run": ["show", a, rid],
        "show run json": ["show", a, rid, "--format", "json"],
        "report": ["report", a, "-o", out / "report"],
        "export csv": ["export", a, rid, "--csv", out / "run.csv"],
        "export netcdf": ["export", a, "--netcdf", out / "all.nc"],
        "compare": ["compare", a, b, "-o", out / "cmp"],
        "compare data": ["compare", a, data, "-o", out / "data"],
        "plot": ["plot", a, rid, "-o", out / "run.png"],
        "check": ["store", "check", a],
    }.items():
        code, text = invoke(*args)
        got[name] = (code, text.replace(str(a.parent), "<dir>").replace(str(out), "<out>"))
    for rel in ("report/summary.csv", "run.csv", "run.t_guide.csv", "cmp/compare.csv",
                "cmp/unmatched.csv", "data/data_comparison.csv"):
        got[rel] = (out / rel).read_text() if (out / rel).exists() else None
    nc = read_netcdf(out / "all.nc")
    got["netcdf summary"] = nc.summary.drop_attrs().to_dataframe().to_csv()
    got["netcdf t"] = {k: np.asarray(v) for k, v in nc.histories["t"].data_vars.items()}
    got["plot size"] = (out / "run.png").stat().st_size > 10_000
    return got


def _assert_same(before: dict, after: dict) -> None:
    assert before.keys() == after.keys()
    for key, value in before.items():
        if key == "netcdf t":
            for name, arr in value.items():
                np.testing.assert_array_equal(after[key][name], arr)
        else:
            assert after[key] == value, key


def test_a_pack_reads_with_every_command_and_h5py_with_the_source_deleted(tmp_path):
    """issue 22 item 8: STORE is an index and a shards folder, and the index alone (what
    mailing results/paper.h5 sends) holds no run; the pack of STORE is one file, and show
    (table, csv, json, one run), report, export (CSV and netCDF), compare (with another
    store, with measured data), plot and store check print and write from it, with every file of
    the source deleted, exactly what they did from the source; plain h5py reads every run
    from it, without following a single external link."""
    src, packed, alone = tmp_path / "src", tmp_path / "packed", tmp_path / "alone"
    for d in (src, packed, alone):
        d.mkdir()
    a = make_store(src / "a.h5", OFFSETS, MASSES, failed=[(40.5, 113.0)])
    b = make_store(src / "b.h5", OFFSETS, MASSES, extra={"contact": {"alpha_n": 0.05}})
    data = tmp_path / "measured.csv"
    data.write_text(DATA)
    ids = Store(a).run_ids()
    rid = Store(a).summary.query("offset_m > 0 and status == 'ok'")["run_id"].iloc[0]
    arrays = {r: Store(a).run(r).arrays for r in ids}
    attrs = Store(a).run_attrs()
    assert len(_store_files(a)) == 3  # a.h5, a.h5.lock, a.h5.shards/
    before = _every_output(a, b, data, rid, tmp_path / "out_source")

    shutil.copy(a, alone / "a.h5")  # the index alone, mailed
    for store in (a, b):
        code, text = invoke("store", "pack", store, packed / store.name)
        assert (code, text) == (0, f"{packed / store.name}: 6 run(s) packed from {store} "
                                   f"({5 if store == a else 6} ok, {1 if store == a else 0} "
                                   "failed); one self-contained file\n")
    _delete(a), _delete(b)
    assert not any(p.exists() for p in (a, b, shards_dir(a), shards_dir(b)))

    code, text = invoke("show", alone / "a.h5")  # the defect: an index without its runs
    assert "shard 00000000.h5 is missing: its 6 run(s) are left out" in text
    assert Store(alone / "a.h5").run_ids() == []

    pa, pb = packed / "a.h5", packed / "b.h5"
    assert [p.name for p in _store_files(pa)] == ["a.h5"]  # one file
    after = _every_output(pa, pb, data, rid, tmp_path / "out_pack")
    _assert_same(before, after)
    assert before["check"] == (0, "<dir>/a.h5: 6 readable run(s): 5 ok, 1 failed; 0 damaged; "
                                  "0 not yet committed (journal)\n  failed  "
                                  f"{next(r for r in ids if attrs[r]['status'] == 'failed')}  "
                                  "SimulationError: energy grew by 12 % of the impact energy "
                                  "at t = 0.31 ms\n")

    links: list[tuple[str, type]] = []
    with h5py.File(pa, "r") as f:  # h5py alone, from another working directory
        f.visititems_links(lambda name, link: links.append((name, type(link))))
        assert f.attrs["layout"] == LAYOUT and f.attrs["layout_version"] == 1
        assert f.attrs["packed_from"] == str(a)
        assert sorted(x.decode() for x in f["summary"]["run_id"]) == sorted(f["runs"]) == ids
        records = [json.loads(r) for r in f["records"][()]]
        assert [r["status"] for r in records] == [x.decode() for x in f["summary"]["status"]]
        for r in ids:
            g = f["runs"][r]
            assert {k: g[k][()].tolist() for k in g} == \
                {k: v.tolist() for k, v in arrays[r].items()}
            stored = {k: store_mod._attr(v) for k, v in g.attrs.items()}
            assert json.dumps(stored, sort_keys=True) == json.dumps(attrs[r], sort_keys=True)
    assert links and {kind for _, kind in links} == {h5py.HardLink}


WRITER = """
import json, sys, time
from granchain.config import build_config
from granchain.store import StoreWriter
from granchain.sweep import scene_meta
from tests.helpers_store import raw_config, synthetic_result

raw = raw_config((0.0, 40.5), [10.0 + i for i in range(int(sys.argv[2]))])
with StoreWriter(sys.argv[1], commit_interval=0.0) as w:
    print("writing", flush=True)
    for scene in build_config(raw).scenes:
        w.write(synthetic_result(scene), scene.to_json(), json.dumps(raw), scene_meta(scene))
        time.sleep(0.02)
"""


def test_a_pack_is_a_consistent_snapshot_while_a_sweep_writes_the_store(tmp_path):
    """issue 22 item 8: packs taken over and over while another process journals and
    commits 30 runs (a commit as often as the writer allows, the index rewritten along):
    each pack is intact, holds every run it names once and whole (bit-equal to the
    finished store's copy, its tables aligned with its runs), each later pack holds every
    run of the one before, and packs were taken mid-sweep."""
    src = make_store(tmp_path / "s.h5", (0.0,), (5.0,))  # a store exists before the sweep
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, str(script), str(src), "15"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, text=True)
    packs: list[Path] = []
    try:
        assert proc.stdout.readline() == "writing\n"
        while proc.poll() is None:
            p = tmp_path / f"p{len(packs)}.h5"
            pack(src, p)
            packs.append(p)
    finally:
        proc.wait(timeout=120)
    assert proc.returncode == 0
    with Store(src) as final:
        total = final.run_ids()
        arrays = {rid: final.run(rid).arrays for rid in total}
    assert len(total) == 31
    seen: list[list[str]] = []
    for p in packs:
        rep = check_store(p)
        assert rep.intact and not rep.journal and not rep.failed and not rep.damaged
        ids = Store(p).run_ids()
        assert ids == sorted(rep.ok) and set(ids) <= set(total)
        with h5py.File(p, "r") as f:
            assert sorted(x.decode() for x in f["summary"]["run_id"]) == ids == sorted(f["runs"])
            assert len(f["records"]) == len(ids)
            for rid in ids:
                g = f["runs"][rid]
                assert sorted(g) == sorted(arrays[rid])
                for name, arr in arrays[rid].items():
                    np.testing.assert_array_equal(g[name][()], arr)
        assert not seen or set(seen[-1]) <= set(ids)
        seen.append(ids)
    assert any(1 < len(ids) < len(total) for ids in seen), [len(ids) for ids in seen]


def _journalled(path: Path, masses: tuple[float, ...]) -> StoreWriter:
    """A writer that has journalled runs at ``masses`` and not committed them yet."""
    raw = raw_config((0.0,), masses)
    w = StoreWriter(path, commit_interval=1e9).__enter__()
    for scene in build_config(raw).scenes:
        w.write(synthetic_result(scene), scene.to_json(), json.dumps(raw), scene_meta(scene))
    return w


def test_a_commit_during_the_copy_takes_the_snapshot_again(tmp_path, monkeypatch):
    """issue 22 item 8: a commit that takes the journal's runs into a new shard while the
    pack copies them (the journal files gone) makes the pack take its snapshot again: every
    run, committed before or meanwhile, is in the pack once and whole; no temporary file is
    left."""
    src = make_store(tmp_path / "s.h5", (0.0,), (14.1, 28.2))
    w = _journalled(src, (56.5, 113.0))
    assert len(store_mod._journal_files(src)) == 2
    calls = []
    real = store_mod._write_shard

    def commit_first(dest, items, root=None):
        if dest.name.startswith(".p.h5.pack-"):  # the pack's copy, not the writer's commit
            calls.append(len(items))
        if len(calls) == 1 and dest.name.startswith(".p.h5.pack-"):
            assert w.commit(force=True) == 2  # the journal files are deleted
        return real(dest, items, root)

    monkeypatch.setattr(store_mod, "_write_shard", commit_first)
    done = pack(src, tmp_path / "p.h5")
    w.__exit__(None, None, None)
    assert calls == [4, 4] and sorted(done.runs) == Store(src).run_ids()
    rep = check_store(tmp_path / "p.h5")
    assert rep.intact and sorted(rep.ok) == Store(src).run_ids()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.h5", "s.h5", "s.h5.lock",
                                                           "s.h5.shards"]


def test_a_migration_during_the_copy_takes_the_snapshot_again(tmp_path, monkeypatch):
    """issue 22 item 8: packing a layout-1 store while a writer's first commit migrates it
    (the file becomes shard 0 under a new index) takes the snapshot again, from the
    migrated store: the pack holds the old runs and the new one."""
    old = as_layout_1(make_store(tmp_path / "new.h5", (0.0,), (14.1, 28.2)), tmp_path / "o.h5")
    w = _journalled(old, (56.5,))
    calls = []
    real = store_mod._write_shard

    def migrate_first(dest, items, root=None):
        if dest.name.startswith(".p.h5.pack-"):  # the pack's copy, not the writer's commit
            calls.append(len(items))
        if len(calls) == 1 and dest.name.startswith(".p.h5.pack-"):
            w.commit(force=True)
            assert h5py.File(old, "r").attrs["layout_version"] == 2
        return real(dest, items, root)

    monkeypatch.setattr(store_mod, "_write_shard", migrate_first)
    done = pack(old, tmp_path / "p.h5")
    w.__exit__(None, None, None)
    assert calls == [3, 3] and sorted(done.runs) == Store(old).run_ids()
    assert check_store(tmp_path / "p.h5").intact


def test_a_sweep_into_a_pack_resumes_it(tmp_path):
    """issue 22 item 8: a sweep of the same config into the pack (its source deleted) runs
    nothing and leaves the file as it was; a sweep that adds a striker runs that one run
    only, migrating the pack (it becomes shard 0, by a hard link, under a new index: an
    index and a shards folder again) with every old run bit-equal; packing that gives one
    file of every run again."""
    src = tmp_path / "src" / "smoke.h5"
    run_sweep(load_config(ROOT / "configs/smoke.yaml"), src, SerialExecutor())
    p = tmp_path / "share" / "smoke.h5"
    assert invoke("store", "pack", src, p)[0] == 0
    arrays = {rid: Store(src).run(rid).arrays for rid in Store(src).run_ids()}
    _delete(src)
    before = (p.read_bytes(), p.stat().st_mtime_ns, p.stat().st_ino)
    smoke = ROOT / "configs/smoke.yaml"
    code, text = invoke("sweep", smoke, "-o", p, "-j", "1", "--executor", "serial")
    assert code == 0 and "resuming: 3 run(s) already stored, 0 to run" in text
    assert (p.read_bytes(), p.stat().st_mtime_ns, p.stat().st_ino) == before
    assert not shards_dir(p).exists()

    code, text = invoke("sweep", smoke, "-o", p, "-j", "1", "--executor", "serial", "--set",
                        "striker.masses=[14.1 g, 28.2 g, 56.5 g, 678 g]")
    assert code == 0 and "resuming: 3 run(s) already stored, 1 to run" in text, text
    assert (shards_dir(p) / "00000000.h5").stat().st_ino == before[2]  # the pack, linked
    assert sorted(x.name for x in shards_dir(p).iterdir()) == ["00000000.h5", "00000001.h5"]
    with h5py.File(p, "r") as f:
        assert f.attrs["layout_version"] == 2 and len(f["runs"]) == 4
    s = Store(p)
    assert len(s.run_ids()) == 4 and check_store(p).intact
    for rid, arrs in arrays.items():
        for name, arr in arrs.items():
            np.testing.assert_array_equal(s.run(rid).arrays[name], arr)
    code, text = invoke("store", "pack", p, tmp_path / "again.h5")
    assert code == 0 and "4 run(s) packed" in text
    assert Store(tmp_path / "again.h5").attrs()["layout_version"] == 1


def test_pack_refuses_what_it_cannot_write_in_one_line(tmp_path):
    """issue 22 item 8: OUT already there (a file, the store itself, a store's shards
    folder) or a source that is no store: one line, exit 2, nothing written or changed."""
    src = make_store(tmp_path / "s.h5", (0.0,), (14.1,))
    taken = tmp_path / "taken.h5"
    taken.write_bytes(b"mine")
    (tmp_path / "o.h5.shards").mkdir()
    for out, line in [
        (taken, f"{taken}: {taken} already exists; pack writes a new file only"),
        (src, f"{src}: {src} already exists; pack writes a new file only"),
        (tmp_path / "o.h5", f"{tmp_path / 'o.h5'}: {tmp_path / 'o.h5.shards'} already "
                            "exists; pack writes a new file only"),
    ]:
        assert invoke("store", "pack", src, out) == (2, f"granchain: error: {line}\n")
    assert taken.read_bytes() == b"mine" and check_store(src).intact
    missing = tmp_path / "none.h5"
    assert invoke("store", "pack", missing, tmp_path / "x.h5") == (
        2, f"granchain: error: {missing}: store not found\n")
    assert not (tmp_path / "x.h5").exists()


def test_a_damaged_run_is_left_out_and_named(tmp_path):
    """issue 22 item 8: a run whose data do not read (a garbled chunk) is left out of the
    pack and named in one line; the pack holds every other run, intact; exit 1, or 0 with
    --partial."""
    src = make_store(tmp_path / "s.h5", (0.0,), (14.1, 28.2, 678.0))
    (shard,) = shards_dir(src).iterdir()
    with h5py.File(shard, "r") as f:
        victim = sorted(f["runs"])[0]
        info = f["runs"][victim]["sensor_force"].id.get_chunk_info(0)
    with open(shard, "r+b") as fh:
        fh.seek(info.byte_offset)
        fh.write(b"\xff" * info.size)
    for flag, code in (([], 1), (["--partial"], 0)):
        out = tmp_path / f"p{code}.h5"
        r = CliRunner().invoke(cli, ["store", "pack", str(src), str(out),
                                                     *flag])
        assert r.exit_code == code
        assert r.stdout == f"{out}: 2 run(s) packed from {src} (2 ok, 0 failed); one " \
                           "self-contained file\n"
        assert r.stderr == (f"granchain: warning: {src}: 1 run(s) cannot be read ({victim}): "
                            f"left out; see what can be saved with: granchain store check "
                            f"{src}\n")
        rep = check_store(out)
        assert rep.intact and len(rep.ok) == 2 and victim not in rep.ok


@pytest.mark.parametrize("fault", [KeyboardInterrupt(), OSError(28, "No space left on device")])
def test_a_pack_stopped_midway_leaves_no_file(tmp_path, monkeypatch, fault):
    """issue 22 item 8: a pack stopped while it writes (Ctrl-C; a write that fails, here
    raised at the shard writer: the real full disk is item 5's) leaves neither OUT nor a
    temporary file; the source is untouched."""
    src = make_store(tmp_path / "s.h5", (0.0,), (14.1, 28.2))
    real = store_mod._write_shard

    def stop(dest, items, root=None):
        real(dest, items, root)
        raise fault

    monkeypatch.setattr(store_mod, "_write_shard", stop)
    with pytest.raises(type(fault)):
        pack(src, tmp_path / "p.h5")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.h5", "s.h5.lock", "s.h5.shards"]
    assert check_store(src).intact



def test_a_source_that_changes_under_every_attempt_is_one_line(tmp_path, monkeypatch):
    """issue 22 item 8: when every snapshot is overtaken by the source changing under the
    copy (a sweep committing faster than the copy), the pack gives up after 10 attempts
    with one line, exit 2, and writes nothing."""
    src = make_store(tmp_path / "s.h5", (0.0,), (14.1,))
    tries = []

    def always_changed(target, name):
        tries.append(target)
        raise store_mod._Changed

    monkeypatch.setattr(store_mod, "_snapshot", always_changed)
    assert invoke("store", "pack", src, tmp_path / "p.h5") == (
        2, f"granchain: error: {src}: changed under each of 10 attempts to pack it (a sweep "
           "committing faster than the copy); pack it when the sweep has ended\n")
    assert len(tries) == 10 and not (tmp_path / "p.h5").exists()


def test_a_run_whose_attributes_fail_their_digest_is_left_out_of_the_pack(tmp_path):
    """issue 22 items 4 and 8: a bit flipped in a run's stored peak force in its shard (its
    size and mtime kept, so the index's records still vouch for it and show reads them) is
    found by the pack, which copies the run's own group: the run is left out and named as
    failing its digest, never copied; exit 1."""
    from tests.test_store_integrity import flip_attribute

    src = make_store(tmp_path / "s.h5", (0.0,), (14.1, 28.2))
    (shard,) = shards_dir(src).iterdir()
    victim = sorted(Store(src).run_ids())[0]
    flip_attribute(shard, Store(src).run_attrs()[victim]["peak_force_N"])
    out = tmp_path / "p.h5"
    r = CliRunner().invoke(cli, ["store", "pack", str(src), str(out)])
    assert r.exit_code == 1
    assert r.stdout == f"{out}: 1 run(s) packed from {src} (1 ok, 0 failed); one " \
                       "self-contained file\n"
    assert r.stderr == (f"granchain: warning: {src}: 1 run(s) do not match their digest "
                        f"({victim}): left out; see what can be saved with: granchain store "
                        f"check {src}\n")
    assert Store(out).run_ids() == sorted(set(Store(src).run_ids()) - {victim})
    assert check_store(out).intact
