"""The journal write of a run (issue 25 item 4): attributes written without h5py's per-call
overhead and not read back, the commit taking them from the writer, histories deflated at
level 1. What is stored and read is what it was: same attributes, types and values, same
arrays; a journal file changed after its write is read again; a failed write leaves none."""

from __future__ import annotations

import io
import json
import math
import time
import zlib

import h5py
import numpy as np
import pytest

from granchain import store as store_mod
from granchain.config import build_config
from granchain.store import (
    HISTORY_DEFLATE,
    Store,
    StoreWriter,
    _group_attrs,
    attrs_problem,
    journal_dir,
    write_attrs,
)
from granchain.sweep import scene_meta
from tests.helpers_store import make_store, raw_config, synthetic_result
from tests.scenes import make_scene
from tests.test_store_integrity import flip_attribute

# every kind of value a run's attributes hold, the fast path's edges, and what it leaves
# to h5py (bytes, an int beyond int64, an array)
VALUES = {
    "text": "dem-fe", "empty": "", "unicode": "Δ = 40.5 mm, µ ≤ 0.3 — ok", "json": '{"a": [1, 2]}',
    "float": 0.1, "negative_zero": -0.0, "nan": math.nan, "inf": -math.inf,
    "tiny": 5e-324, "int": 7, "int_min": -2**63, "int_max": 2**63 - 1, "big": 2**63,
    "true": True, "false": False, "f64": np.float64(1 / 3), "f32": np.float32(1 / 3),
    "i64": np.int64(-5), "u8": np.uint8(200), "b": np.bool_(True), "bytes": b"raw",
    "array": np.arange(3.0),
}


def _same(a: dict, b: dict) -> bool:
    """Equal keys, and per key the same type and value (NaN equal to NaN, -0.0 not 0.0)."""
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = a[k], b[k]
        if type(x) is not type(y):
            return False
        if isinstance(x, np.ndarray):
            if x.dtype != y.dtype or x.tobytes() != y.tobytes():
                return False
        elif isinstance(x, float):
            if np.float64(x).tobytes() != np.float64(y).tobytes():
                return False
        elif x != y:
            return False
    return True


def test_attributes_written_fast_are_what_h5py_writes(tmp_path):
    """issue 25 item 4: ``write_attrs`` gives each attribute the HDF5 type, shape and value
    h5py's ``attrs[k] = v`` gives it, and returns exactly what a read hands back (types,
    NaN, -0.0 and all): the digest computed from it is the read-back's. A string holding a
    NUL is refused by both, with h5py's error."""
    with h5py.File(tmp_path / "x.h5", "w") as f:
        slow, fast = f.create_group("slow"), f.create_group("fast")
        for k, v in VALUES.items():
            if k != "big":  # h5py stores 2**63 as uint64: both paths, via h5py
                slow.attrs[k] = v
        values = {k: v for k, v in VALUES.items() if k != "big"}
        returned = write_attrs(fast, values)
        write_attrs(fast.create_group("big"), {"big": VALUES["big"]})
        for k in values:
            a, b = slow.attrs.get_id(k), fast.attrs.get_id(k)
            assert a.get_type() == b.get_type(), k  # H5Tequal: the same HDF5 type
            assert a.shape == b.shape, k
        read = _group_attrs(fast)
        assert _same(read, _group_attrs(slow))
        assert _same(returned, read)
        refused = "VLEN strings do not support embedded NULL"
        with pytest.raises(ValueError, match=refused):
            slow.attrs["nul"] = "a\x00b"
        with pytest.raises(ValueError, match=refused):
            write_attrs(fast, {"nul": "a\x00b"})
        assert "nul" not in slow.attrs and "nul" not in fast.attrs
        assert _same(write_attrs(f.create_group("again"), {"big": 2**63}),
                     _group_attrs(fast["big"]))


def test_the_writer_keeps_what_a_read_of_its_journal_file_gives(tmp_path):
    """issue 25 item 4: the attributes the writer keeps for the commit are those a read of
    the journal file gives (types and values; the digest checks), and a store committed
    from them reads every run as a store committed from re-read files."""
    kept = {}
    cfg = build_config(raw_config((0.0, 40.5), (14.1, 678.0)))
    path = tmp_path / "s.h5"
    with StoreWriter(path, commit_interval=1e9) as w:
        for scene in cfg.scenes:
            w.write(synthetic_result(scene), scene.to_json(), "{}", scene_meta(scene))
        for rid, (_, attrs) in w._journaled.items():
            with h5py.File(journal_dir(path) / f"{rid}.h5", "r") as j:
                read = _group_attrs(j["run"])
            assert _same(attrs, read), rid
            assert attrs_problem(rid, attrs) == "" and "digest" in attrs
            kept[rid] = attrs
    assert len(kept) == 4 and not w._journaled  # the commit took them all
    s = Store(path)
    for rid, attrs in kept.items():
        assert json.dumps(s.run(rid).attrs, sort_keys=True) == json.dumps(attrs, sort_keys=True)


def test_a_journal_file_changed_after_its_write_is_read_again_at_commit(tmp_path, capsys):
    """issue 25 item 4: a journal file changed on disk after the writer wrote it (one bit of
    its peak force, size and mtime kept) is read at the commit, not taken from memory: it
    fails its digest and is set aside, so the shard never holds the changed run."""
    cfg = build_config(raw_config((40.5,), (14.1,)))
    (scene,) = cfg.scenes
    path = tmp_path / "s.h5"
    with StoreWriter(path, commit_interval=1e9) as w:
        result = synthetic_result(scene)
        w.write(result, scene.to_json(), "{}", scene_meta(scene))
        journalled = journal_dir(path) / f"{scene.run_id}.h5"
        flip_attribute(journalled, result.derived["peak_force_N"])
        assert w.commit(force=True) == 0
    assert (f"{journalled}: unreadable journal run set aside (its attributes do not match "
            "their digest)") in capsys.readouterr().err
    assert (journal_dir(path) / f"{scene.run_id}.h5.damaged").exists()
    assert Store(path).run_ids() == []


def test_a_failed_write_leaves_no_journal_file(tmp_path, monkeypatch):
    """issue 25 item 4: a write that fails after its histories (here: its attributes raise)
    leaves no journal file and no temporary, and the run is not reported stored."""
    cfg = build_config(raw_config((40.5,), (14.1,)))
    (scene,) = cfg.scenes
    path = tmp_path / "s.h5"

    def failing(obj, attrs):
        if "scene" in attrs:
            raise OSError("disk went away")
        return real(obj, attrs)

    real = store_mod.write_attrs
    monkeypatch.setattr(store_mod, "write_attrs", failing)
    with StoreWriter(path, commit_interval=1e9) as w:
        with pytest.raises(OSError, match="disk went away"):
            w.write(synthetic_result(scene), scene.to_json(), "{}", scene_meta(scene))
        assert list(journal_dir(path).iterdir()) == []
        assert w.statuses() == {} and w._journaled == {}


def test_histories_deflate_at_level_1_and_a_level_4_store_reads_identically(tmp_path,
                                                                            monkeypatch):
    """issue 25 item 4: histories over 1024 values are gzip level HISTORY_DEFLATE (1) with
    shuffle and Fletcher-32; a store written at the earlier level 4 reads every run with
    the same arrays bit for bit and the same attributes (the write time aside)."""
    assert HISTORY_DEFLATE == 1
    new = make_store(tmp_path / "new.h5", (0.0, 40.5), (14.1, 678.0))
    monkeypatch.setattr(store_mod, "HISTORY_DEFLATE", 4)
    old = make_store(tmp_path / "old.h5", (0.0, 40.5), (14.1, 678.0))
    for path, level in ((new, 1), (old, 4)):
        with h5py.File(path, "r") as f:
            d = f["runs"][Store(path).run_ids()[0]]["t"]
            assert (d.compression, d.compression_opts, d.shuffle, d.fletcher32) == \
                ("gzip", level, True, True)
    a, b = Store(new), Store(old)
    assert a.run_ids() == b.run_ids() and len(a.run_ids()) == 4
    for rid in a.run_ids():
        x, y = a.run(rid), b.run(rid)
        assert x.arrays.keys() == y.arrays.keys()
        for k in x.arrays:
            assert x.arrays[k].dtype == y.arrays[k].dtype
            assert x.arrays[k].tobytes() == y.arrays[k].tobytes(), (rid, k)
        skip = ("written_at", "digest")
        assert _same({k: v for k, v in x.attrs.items() if k not in skip},
                     {k: v for k, v in y.attrs.items() if k not in skip})
        assert x.units == y.units and x.time_bases == y.time_bases


def _journal_images(tmp_path, result, scene, n: int) -> list[bytes]:
    """The journal file of ``result`` written ``n`` times over by one writer."""
    path = tmp_path / f"s{len(list(tmp_path.iterdir()))}.h5"
    out = []
    with StoreWriter(path, commit_interval=1e9) as w:
        for _ in range(n):
            w._last_commit = time.monotonic()
            w.write(result, scene.to_json(), "{}", scene_meta(scene), warnings=["w"])
            out.append((journal_dir(path) / f"{result.run_id}.h5").read_bytes())
    return out


def _contents(image: bytes) -> dict:
    """Every object of an HDF5 file image: a group's attributes; a dataset's attributes,
    type, shape, chunk shape, filters and each chunk's stored bytes (its data if not
    chunked)."""
    def attrs(obj) -> dict:  # comparable: NaN as NaN, -0.0 apart from 0.0, arrays by bytes
        return {k: (type(v).__name__, getattr(v, "dtype", None),
                    v.tobytes() if isinstance(v, np.ndarray) else repr(v))
                for k, v in _group_attrs(obj).items()}

    out = {}
    with h5py.File(io.BytesIO(image), "r") as f:
        def visit(name, obj):
            entry = {"attrs": attrs(obj)}
            if isinstance(obj, h5py.Dataset):
                entry |= {"type": (obj.dtype.str, obj.shape, obj.chunks, obj.compression,
                                   obj.compression_opts, obj.shuffle, obj.fletcher32)}
                if obj.chunks is None:
                    entry["data"] = obj[()].tobytes()
                else:
                    entry["chunks"] = [obj.id.read_direct_chunk(obj.id.get_chunk_info(i)
                                                                .chunk_offset)
                                       for i in range(obj.id.get_num_chunks())]
            out[name] = entry
        out["/"] = {"attrs": attrs(f)}
        f.visititems(visit)
    return out


def test_the_journal_file_holds_what_h5py_writes_chunk_for_chunk(tmp_path, monkeypatch):
    """issue 25 item 4: a journal file written by the fast paths (attributes by h5a, each
    history by h5d with the creation list, type and space of the first one h5py made of
    its shape, its chunks filtered by filtered_chunks, here with zlib's deflate) holds what
    the file h5py's high-level calls write holds (its write time fixed): every group's and
    dataset's attributes, every dataset's type, shape, chunks and filters, and every stored
    chunk byte for byte (only where in the file the chunks sit differs: HDF5's pipeline
    places them when the dataset closes, after its attributes), for a dem-fe run with 2-D
    histories, the first write (nothing cached) and the later ones alike. With ISA-L's
    deflate (the default) the same, but for the chunks' bytes: the values read back bit
    for bit."""
    monkeypatch.setattr(time, "strftime", lambda fmt, *a: "2026-12-24T00:00:00+0000")
    scene = make_scene(offset=40.5e-3, mass=14.1e-3)
    result = synthetic_result(scene)
    result.histories["contact_forces"] = np.outer(result.histories["t"], np.arange(22.0))
    result.meta = {"settle_cached": True, "integrator": "verlet", "settle_iterations": 7}
    store_mod._DATASETS.clear()
    isal = _journal_images(tmp_path, result, scene, 1)[0]
    monkeypatch.setattr(store_mod, "_history_deflate", zlib.compress)
    store_mod._DATASETS.clear()
    fast = _journal_images(tmp_path, result, scene, 3)

    def h5py_attrs(obj, attrs):
        for k, v in attrs.items():
            obj.attrs[k] = v
        return _group_attrs(obj)

    monkeypatch.setattr(store_mod, "write_attrs", h5py_attrs)
    monkeypatch.setattr(store_mod, "_create_history", lambda g, name, arr, options:
                        g.create_dataset(name, data=arr, **options))
    (reference,) = _journal_images(tmp_path, result, scene, 1)
    assert len(reference) > 100_000
    expected = _contents(reference)
    assert sum(len(e.get("chunks", ())) for e in expected.values()) > 20
    assert [_contents(image) == expected for image in fast] == [True, True, True]
    got = _contents(isal)
    assert {k: {**e, "chunks": None} for k, e in got.items()} == {
        k: {**e, "chunks": None} for k, e in expected.items()}
    with h5py.File(io.BytesIO(isal), "r") as a, h5py.File(io.BytesIO(reference), "r") as b:
        names = [k for k, e in expected.items() if "chunks" in e]
        assert all(a[k][()].tobytes() == b[k][()].tobytes() for k in names)


def _image_in_a_worker(result, scene_json: str, meta: dict) -> bytes:
    """journal_image in a spawned process (a pool worker's), its write time fixed."""
    time.strftime = lambda fmt, *a: "2026-12-24T00:00:00+0000"
    return store_mod.journal_image(result, scene_json, "{}", meta, ["w"]).image


def test_a_journal_file_built_in_a_worker_is_the_drivers_byte_for_byte(tmp_path, monkeypatch):
    """issue 25 item 4: the journal file a pool worker builds (store.journal_image in another
    process, as sweep.Journaled runs it) and the driver writes (StoreWriter.write_image) is,
    byte for byte, the file the driver writes itself (StoreWriter.write), its write time
    fixed; the commit then keeps the attributes the worker read back, as a read of the file
    gives them."""
    import concurrent.futures
    import multiprocessing

    monkeypatch.setattr(time, "strftime", lambda fmt, *a: "2026-12-24T00:00:00+0000")
    scene = make_scene(offset=40.5e-3, mass=14.1e-3)
    result = synthetic_result(scene)
    result.histories["contact_forces"] = np.outer(result.histories["t"], np.arange(22.0))
    (driver,) = _journal_images(tmp_path, result, scene, 1)
    with concurrent.futures.ProcessPoolExecutor(
            1, mp_context=multiprocessing.get_context("spawn")) as pool:
        image = pool.submit(_image_in_a_worker, result, scene.to_json(),
                            scene_meta(scene)).result()
    assert len(image) > 100_000 and image == driver
    path = tmp_path / "w.h5"
    with StoreWriter(path, commit_interval=1e9) as w:
        w._last_commit = time.monotonic()
        journal = store_mod.journal_image(result, scene.to_json(), "{}", scene_meta(scene),
                                          ["w"])
        w.write_image(journal)
        assert (journal_dir(path) / f"{result.run_id}.h5").read_bytes() == driver
        with h5py.File(journal_dir(path) / f"{result.run_id}.h5", "r") as f:
            assert _same(_group_attrs(f["run"]), journal.stored)
    assert Store(path).run(result.run_id).attrs["status"] == result.status
