"""Damaged stores: every command reads what survives and says in one line what does not;
a resumed sweep runs the damaged runs again (issue 14 item 2)."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from granchain.store import Store, StoreWriter, check_store, shards_dir
from granchain_cli.main import cli
from tests.helpers_store import make_store, raw_config, synthetic_result

POINTS = dict(offsets_mm=(0.0, 40.5), masses_g=(14.1, 113.0, 678.0))


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    """Six synthetic runs committed in two shards (three runs each), then indexed."""
    path = tmp_path_factory.mktemp("pristine") / "s.h5"
    make_store(path, offsets_mm=(0.0,), masses_g=POINTS["masses_g"])
    make_store(path, **POINTS, missing=[(0.0, m) for m in POINTS["masses_g"]])
    return path


def copy_store(src: Path, folder: Path) -> Path:
    """A copy of the store (its index and its shards folder)."""
    dst = folder / src.name
    shutil.copyfile(src, dst)
    shutil.copytree(shards_dir(src), shards_dir(dst))
    return dst


def garble(path: Path, offset: int, n: int = 16) -> None:
    with open(path, "r+b") as fh:
        fh.seek(offset)
        fh.write(b"\xa5" * n)


def _run_location(store: Path, which: int = 0) -> tuple[str, Path, h5py.Group]:
    s = Store(store)
    rid = sorted(s.run_ids())[which]
    entry = s._catalog().entries[rid]
    return rid, entry.file, entry


def damage(store: Path, kind: str) -> set[str]:
    """Damage a copy in place; the run ids it makes unreadable."""
    rid, shard, _ = _run_location(store)
    if kind == "object header":
        with h5py.File(shard, "r") as f:
            addr = h5py.h5o.get_info(f["runs"][rid].id).addr
        garble(shard, addr, 64)
        return {rid}
    if kind == "data":
        with h5py.File(shard, "r") as f:
            info = f["runs"][rid]["t"].id.get_chunk_info(0)
        garble(shard, info.byte_offset, info.size)
        return {rid}
    if kind == "index records":
        with h5py.File(store, "r") as f:
            info = f["records"].id.get_chunk_info(0)
        garble(store, info.byte_offset, info.size)
        return set()
    if kind == "index superblock":
        garble(store, 0, 64)
        return set()
    if kind == "shard missing":
        lost = {r for r, e in Store(store)._catalog().entries.items() if e.file == shard}
        shard.unlink()
        return lost
    if kind == "shard garbage":
        lost = {r for r, e in Store(store)._catalog().entries.items() if e.file == shard}
        garble(shard, 0, shard.stat().st_size)
        return lost
    raise ValueError(kind)


KINDS = ["object header", "data", "index records", "index superblock", "shard missing",
         "shard garbage"]


@pytest.mark.parametrize("kind", KINDS)
def test_every_command_reads_what_survives(tmp_path, pristine, kind):
    """issue 14 item 2: damage at several offsets (a run's object header, its data, the
    index's records, the index's superblock, a shard missing or overwritten): show, report,
    export, store check and sweep --dry-run read the rest and say what is lost in one
    line; nothing exits 2 while something is readable."""
    store = copy_store(pristine, tmp_path)
    everything = set(Store(pristine).run_ids())
    lost = damage(store, kind)
    runner = CliRunner()

    shown = runner.invoke(cli, ["show", str(store)])
    assert shown.exit_code == 0, shown.output
    assert "Traceback" not in shown.output
    for rid in everything - lost:
        assert rid in shown.output
    warnings = [line for line in shown.output.splitlines() if "granchain: warning:" in line]
    if lost and kind != "data":  # a run's data is only read when the run is
        assert any("cannot be read" in w or "missing" in w for w in warnings), shown.output
    if kind.startswith("index"):
        assert any("index" in w and "shards are read directly" in w for w in warnings)

    report = runner.invoke(cli, ["report", str(store), "-o", str(tmp_path / "r")])
    assert report.exit_code == 0, report.output
    assert "Traceback" not in report.output

    keep = sorted(everything - lost)[0]
    ok = runner.invoke(cli, ["export", str(store), keep, "--csv", str(tmp_path / "k.csv")])
    assert ok.exit_code == 0, ok.output
    for rid in lost:
        bad = runner.invoke(cli, ["export", str(store), rid, "--csv", str(tmp_path / "b.csv")])
        assert bad.exit_code == 2 and "Traceback" not in bad.output
        assert f"run {rid} cannot be read" in bad.output or "no run" in bad.output

    rep = check_store(store)
    assert set(rep.ok) == everything - lost and set(rep.damaged) >= lost
    check = runner.invoke(cli, ["store", "check", str(store)])
    assert check.exit_code == 1 and "Traceback" not in check.output
    assert f"{len(everything - lost)} readable run(s)" in check.output

    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml_of(raw_config(**POINTS)))
    dry = runner.invoke(cli, ["sweep", str(cfg), "-o", str(store), "--dry-run"])
    assert dry.exit_code == 0 and "Traceback" not in dry.output, dry.output


def yaml_of(raw: dict) -> str:
    import yaml

    return yaml.safe_dump(raw)


@pytest.mark.parametrize("kind", ["object header", "data", "shard missing", "shard garbage",
                                  "index superblock"])
def test_a_resume_runs_the_damaged_runs_again(tmp_path, pristine, kind):
    """issue 14 item 2: the writer does not count a damaged run as done; a resume stores
    it anew, and afterwards every run reads in full."""
    store = copy_store(pristine, tmp_path)
    everything = set(Store(pristine).run_ids())
    lost = damage(store, kind)
    with StoreWriter(store) as w:
        assert set(w.statuses()) == everything - lost
    make_store(store, **POINTS)  # the runs again (a sweep would run only the lost ones)
    rep = check_store(store)
    assert set(rep.ok) == everything and not rep.damaged, rep
    orig, now = Store(pristine), Store(store)
    for rid in lost:
        np.testing.assert_array_equal(now.run(rid).arrays["sensor_force"],
                                      orig.run(rid).arrays["sensor_force"])
    shown = CliRunner().invoke(cli, ["show", str(store)])
    assert shown.exit_code == 0 and "granchain: warning" not in shown.output  # index rewritten


@pytest.mark.parametrize("kind", ["object header", "data", "shard missing", "shard garbage",
                                  "index superblock"])
def test_unreadable_runs_are_those_the_writer_runs_again(tmp_path, pristine, kind):
    """issue 16 item 1: Store.unreadable_runs() (what sweep --dry-run reads, without
    changing the store) are the runs a StoreWriter does not count as stored: the runs the
    store lists but those are exactly the writer's."""
    store = copy_store(pristine, tmp_path)
    lost = damage(store, kind)
    s = Store(store)
    unreadable = s.unreadable_runs()
    listed = set(s.run_ids())
    assert set(unreadable) <= lost and all(why.startswith("shard ") for why in unreadable.values())
    if kind in ("object header", "data"):  # the run itself damaged, its shard reads
        assert set(unreadable) == lost
    if kind == "data":  # its records read: listed, though its data is gone
        assert lost <= listed
    with StoreWriter(store) as w:
        assert set(w.statuses()) == listed - set(unreadable)


def test_a_store_with_nothing_readable_exits_2(tmp_path, pristine):
    """issue 14 item 2: exit 2 only where nothing is readable: the index garbled and every
    shard gone."""
    store = copy_store(pristine, tmp_path)
    garble(store, 0, store.stat().st_size)
    shutil.rmtree(shards_dir(store))
    r = CliRunner().invoke(cli, ["show", str(store)])
    assert r.exit_code == 2 and r.output.count("\n") == 1 and "store check" in r.output


def test_a_synthetic_run_reads_back_bit_identical(tmp_path):
    """The synthetic result used above is what the writer stores (a sanity check of the
    helpers: one run, read back bit-identical)."""
    from granchain.config import build_config
    from granchain.sweep import scene_meta

    (scene,) = build_config(raw_config((0.0,), (14.1,))).scenes
    path = tmp_path / "one.h5"
    result = synthetic_result(scene)
    with StoreWriter(path) as w:
        w.write(result, scene.to_json(), "{}", scene_meta(scene))
    np.testing.assert_array_equal(Store(path).run(scene.run_id).arrays["sensor_force"],
                                  result.histories["sensor_force"])
