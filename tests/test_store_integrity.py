"""A store that detects damage it could not see before: every copy of a run's values is
checked where it is read (issue 22 item 4).

A run's attributes carry a digest (``granchain.store.run_digest``), its records in the
index and in its shard hold that digest with the text it covers, every /summary row
carries the digest of its own values, and every array (the small ones too) is chunked
with a Fletcher-32 checksum. The tests flip one bit in each copy, the way it lies on disk
(HDF5 checks the checksums) and the way a checksum cannot see (a value rewritten through
h5py: HDF5 recomputes the checksum; the digest still differs), then run show, report,
export, compare and store check."""

from __future__ import annotations

import csv
import json
import os
import shutil
import struct
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from granchain import store as store_mod
from granchain.store import Store, StoreWriter, check_store, journal_dir, salvage, shards_dir
from granchain_cli.main import cli
from tests import helpers_store
from tests.helpers_store import make_store

DATA = Path(__file__).parent / "data"
POINTS = dict(offsets_mm=(0.0, 40.5), masses_g=(14.1, 113.0, 678.0))


def _with_extrema(scene):
    """The synthetic run with the small per-run arrays every level stores (one value, four
    values): the arrays that were contiguous and unchecked before."""
    result = _synthetic(scene)
    force = result.histories["sensor_force"]
    result.histories |= {"step_peak_force": np.array([force.max()]),
                         "max_overlap": np.array([1e-6, 2e-6, 3e-6, np.nan])}
    result.units |= {"step_peak_force": "N", "max_overlap": "m"}
    return result


_synthetic = helpers_store.synthetic_result


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    """Six synthetic runs (with their small arrays) committed in two shards, indexed."""
    path = tmp_path_factory.mktemp("pristine") / "s.h5"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(helpers_store, "synthetic_result", _with_extrema)
        make_store(path, offsets_mm=(0.0,), masses_g=POINTS["masses_g"])
        make_store(path, **POINTS, missing=[(0.0, m) for m in POINTS["masses_g"]])
    return path


def copy_store(src: Path, folder: Path) -> Path:
    """A copy of the store, its shards keeping their times (the index still vouches)."""
    dst = folder / src.name
    shutil.copy2(src, dst)
    shutil.copytree(shards_dir(src), shards_dir(dst), copy_function=shutil.copy2)
    return dst


def run_in(store: Path, offset_mm: float, mass_g: float) -> tuple[str, Path, dict]:
    """(run id, its shard, its attributes) of the run at a point."""
    s = Store(store)
    for rid, e in s._catalog().entries.items():
        a = e.attrs
        if np.isclose(a["offset_m"], offset_mm * 1e-3) and \
                np.isclose(a["striker_mass_kg"], mass_g * 1e-3):
            return rid, e.file, a
    raise AssertionError("no such run")


def halved(value: float) -> float:
    """``value`` with the lowest bit of its exponent flipped (it halves or doubles)."""
    raw = bytearray(struct.pack("<d", value))
    raw[6] ^= 0x10
    return struct.unpack("<d", bytes(raw))[0]


def flip_raw(path: Path, value: float, start: int = 0, stop: int | None = None) -> None:
    """Flip, in the file's bytes, the exponent's lowest bit of the one float64 ``value``
    stored raw between ``start`` and ``stop``, keeping the file's size and mtime."""
    data = path.read_bytes()
    stop = len(data) if stop is None else stop
    needle = struct.pack("<d", value)
    at = data.find(needle, start, stop)
    assert at >= 0 and data.find(needle, at + 1, stop) < 0, "not one raw copy there"
    st = path.stat()
    with open(path, "r+b") as fh:
        fh.seek(at + 6)
        fh.write(bytes([data[at + 6] ^ 0x10]))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def chunk_ranges(path: Path) -> list[tuple[int, int]]:
    """The byte ranges of every dataset's data in a file (where raw array values lie):
    each chunk, or a contiguous dataset's one block."""
    out: list[tuple[int, int]] = []

    def visit(name, obj):
        if not isinstance(obj, h5py.Dataset):
            return
        if obj.chunks is None:
            at = obj.id.get_offset()
            if at is not None:
                out.append((at, at + obj.id.get_storage_size()))
            return
        for i in range(obj.id.get_num_chunks()):
            info = obj.id.get_chunk_info(i)
            out.append((info.byte_offset, info.byte_offset + info.size))

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return out


def flip_attribute(path: Path, value: float) -> None:
    """Flip the float64 ``value`` where it lies outside every chunk: a run's attribute."""
    data = path.read_bytes()
    needle, ranges = struct.pack("<d", value), chunk_ranges(path)
    hits = []
    at = data.find(needle)
    while at >= 0:
        if not any(lo <= at < hi for lo, hi in ranges):
            hits.append(at)
        at = data.find(needle, at + 1)
    assert len(hits) == 1, hits
    flip_raw(path, value, hits[0], hits[0] + 8)


def flip_chunk_byte(path: Path, dataset: str, keep_mtime: bool = True) -> None:
    """Flip one bit in the middle of the first chunk of ``dataset`` as it lies on disk."""
    with h5py.File(path, "r") as f:
        info = f[dataset].id.get_chunk_info(0)
    st = path.stat()
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + info.size // 2)
        byte = fh.read(1)[0]
        fh.seek(info.byte_offset + info.size // 2)
        fh.write(bytes([byte ^ 0x01]))
    if keep_mtime:
        os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def summary_chunk(path: Path) -> tuple[int, int]:
    with h5py.File(path, "r") as f:
        info = f["summary"].id.get_chunk_info(0)
    return info.byte_offset, info.byte_offset + info.size


def rewrite_row(path: Path, rid: str, value: float) -> None:
    """The run's /summary row with peak_force_N flipped, written back through h5py (HDF5
    recomputes the chunk's checksum: only the row's digest can tell)."""
    with h5py.File(path, "r+") as f:
        table = f["summary"][()]
        (i,) = np.flatnonzero(table["run_id"] == rid.encode())
        row = table[i:i + 1].copy()
        assert row["peak_force_N"][0] == value
        row["peak_force_N"] = halved(value)
        f["summary"][i:i + 1] = row


def rewrite_record(path: Path, rid: str, value: float) -> None:
    """The run's record with one bit of one digit of its peak force flipped ('4' <-> '5'),
    written back through h5py (the chunk's checksum recomputed)."""
    with h5py.File(path, "r+") as f:
        ids = [x.decode() for x in f["summary"]["run_id"]]
        i = ids.index(rid)
        text = f["records"][i]
        old = f'"peak_force_N": {value!r}'.encode()
        assert text.count(old) == 1
        digits = bytearray(old)
        first = len(b'"peak_force_N": ')
        digits[first] ^= 0x01  # 4 -> 5: 455.6 N becomes 555.6 N
        f["records"][i] = text.replace(old, bytes(digits))


def drop_index(store: Path) -> None:
    """Remove STORE: every shard is then read from its own tables."""
    store.unlink()


RUNNER = CliRunner()


def invoke(*args):
    """A command's result; never a traceback, never an exception but its exit."""
    result = RUNNER.invoke(cli, [str(a) for a in args])
    assert "Traceback" not in result.output, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), \
        repr(result.exception)
    return result


def warnings_of(result) -> list[str]:
    return [line for line in result.stderr.splitlines() if line.startswith("granchain: ")]


# (copy, how): where the bit is flipped
COPIES = [
    ("attribute", "raw"),  # the run's attributes in its shard's object header
    ("attribute", "raw, mtime changed"),  # the same, the index no longer vouching
    ("shard row", "rewrite"),  # the shard's /summary (the index removed: read)
    ("shard row", "raw"),
    ("shard record", "rewrite"),  # the shard's /records (the index removed)
    ("shard record", "raw"),
    ("index row", "rewrite"),
    ("index row", "raw"),
    ("index record", "rewrite"),
    ("index record", "raw"),
]


def flip(store: Path, copy: str, how: str, rid: str, shard: Path, value: float) -> None:
    target = store if copy.startswith("index") else shard
    if copy == "attribute":
        flip_attribute(shard, value)
        if "mtime" in how:  # the index no longer vouches: its runs' attributes are read
            os.utime(shard)
    elif copy.endswith("row"):
        if how == "raw":
            flip_raw(target, value, *summary_chunk(target))
        else:
            rewrite_row(target, rid, value)
    elif how == "raw":
        flip_chunk_byte(target, "records")
    else:
        rewrite_record(target, rid, value)
    if copy.startswith("shard"):
        drop_index(store)


@pytest.mark.parametrize(("copy", "how"), COPIES)
def test_a_flipped_bit_in_any_copy_of_a_derived_value_is_never_shown(tmp_path, pristine,
                                                                      copy, how):
    """issue 22 item 4: one flipped bit in a run's stored peak force (its attribute, its
    /summary row or its record, in the index or in its shard; on disk, or rewritten so that
    HDF5's checksum agrees) never reaches show, report, export or compare: the run is read
    from an intact copy, or left out when none is, with one line saying which; store check
    lists the damaged copy and exits 1. (At e2f98d4 the attribute and record flips halve the
    peak force in show and report, and store check finds nothing in any of them.)"""
    store = copy_store(pristine, tmp_path)
    rid, shard, attrs = run_in(store, 40.5, 113.0)
    value = attrs["peak_force_N"]
    wrong = {halved(value), float(f"5{repr(value)[1:]}")}
    flip(store, copy, how, rid, shard, value)
    # the run's attributes have no intact copy: it is damaged, left out where they are read
    # (every reader of its histories; the summary too once the index stops vouching for
    # its shard); each reader sees what it reads and no more
    exported = copy != "attribute"
    left_out = how == "raw, mtime changed"

    shown = invoke("show", store, "--format", "csv")
    assert shown.exit_code == 0, shown.output
    rows = {r["run_id"]: r for r in csv.DictReader(shown.stdout.splitlines())}
    assert (rid not in rows) == left_out
    assert all(float(r["peak_force_N"]) not in wrong for r in rows.values() if r["peak_force_N"])
    if not left_out:
        assert float(rows[rid]["peak_force_N"]) == value
    lines = warnings_of(shown)
    if copy == "attribute" and not left_out:
        assert not lines  # its attributes are not what the summary reads
    else:
        assert len(lines) == 1, shown.stderr  # one line: the one kind
        if how == "raw" and copy.startswith("index"):  # a whole table fails its checksum
            assert "the index's records cannot be read (a chunk fails its checksum" \
                in lines[0]
        else:
            assert rid in lines[0]
    if left_out:
        assert "1 run(s) do not match their digest" in lines[0]
    if copy == "attribute":
        one = invoke("show", store, rid)
        errors = [line for line in one.stderr.splitlines() if "error:" in line]
        assert one.exit_code == 2 and len(errors) == 1, one.stderr
        assert f"run {rid} cannot be read" in errors[0]
        assert "its attributes do not match their digest" in errors[0]

    report = invoke("report", store, "-o", tmp_path / "r")
    assert report.exit_code == 0
    with open(tmp_path / "r" / "summary.csv") as fh:
        reported = {r["run_id"]: r for r in csv.DictReader(fh)}
    assert (rid not in reported) == left_out
    if not left_out:
        assert float(reported[rid]["peak_force_N"]) == value

    nc = tmp_path / "x.nc"
    export = invoke("export", store, "--netcdf", nc)
    assert export.exit_code == (0 if exported else 1), export.output
    from granchain.netcdf import read_netcdf

    data = read_netcdf(nc)
    ids = set(data.histories["t"]["run"].values)
    assert (rid in ids) == exported
    peaks = list(data.summary["peak_force_N"].values.ravel())
    assert not set(peaks) & wrong and (value in peaks) == exported

    compared = invoke("compare", store, pristine, "-o", tmp_path / "c")
    assert compared.exit_code == 0, compared.output
    assert ("unmatched: none" in compared.stdout) != left_out
    assert not any(f"{w:.4g}" in compared.stdout for w in wrong)

    check = invoke("store", "check", store)
    assert check.exit_code == 1, check.output
    assert rid in check.stdout or how == "raw"  # a whole table unreadable: named as such


def test_export_of_a_damaged_shard_holds_exactly_the_readable_runs(tmp_path, pristine):
    """issue 22 item 4: a shard where one run's attributes and another run's data are
    damaged: export --netcdf leaves both out of every group (summary, histories, extrema),
    names them in one line and exits 1; --partial writes the same file and exits 0. (At
    e2f98d4 it exits 0 and keeps the run whose histories it dropped in the summary.)"""
    store = copy_store(pristine, tmp_path)
    bad_attrs, shard, attrs = run_in(store, 40.5, 113.0)
    flip_attribute(shard, attrs["peak_force_N"])
    bad_data, shard2, _ = run_in(store, 40.5, 678.0)
    assert shard2 == shard
    flip_chunk_byte(shard, f"runs/{bad_data}/sensor_force")
    everything = set(Store(pristine).run_ids())
    readable = everything - {bad_attrs, bad_data}
    from granchain.netcdf import read_netcdf

    for partial in (False, True):
        nc = tmp_path / f"x{partial}.nc"
        args = ["export", store, "--netcdf", nc] + (["--partial"] if partial else [])
        r = invoke(*args)
        assert r.exit_code == (0 if partial else 1), r.output
        data = read_netcdf(nc)
        assert set(data.summary["run_id"].values.ravel()) - {""} == readable
        assert set(data.histories["t"]["run"].values) == readable
        assert set(data.extrema["run"].values) == readable
        line = [w for w in warnings_of(r) if "leaves out" in w]
        assert len(line) == 1 and "2 run(s)" in line[0]
        assert bad_attrs in line[0] and bad_data in line[0]
        assert ("exit 1" in line[0]) != partial


@pytest.mark.parametrize("written", ["with digests", "before digests"])
def test_a_byte_damaged_scene_is_a_damaged_run_not_a_traceback(tmp_path, pristine, written):
    """issue 22 item 4: a few bytes of a run's scene JSON overwritten in its shard: show,
    report, compare and export leave that run out with one line, no JSONDecodeError (at
    e2f98d4 show, report and compare raise it); the same in a store written before digests
    (tests/data/pre_digest, by e2f98d4's code), where the JSON itself is checked."""
    if written == "with digests":
        store = copy_store(pristine, tmp_path)
    else:
        store = copy_store(DATA / "pre_digest" / "s.h5", tmp_path)
    (tmp_path / "other").mkdir()
    other = copy_store(store, tmp_path / "other")  # an intact twin to compare with
    everything = set(Store(store).run_ids())
    (shard, *_) = sorted(shards_dir(store).iterdir())
    data = shard.read_bytes()
    at = data.find(b'{"analysis":{"arrival_at"')
    assert at >= 0
    with open(shard, "r+b") as fh:  # one scene's first key no longer quoted
        fh.seek(at + 1)
        fh.write(b"####")
    with h5py.File(shard, "r") as f:
        (lost,) = [rid for rid in f["runs"] if f["runs"][rid].attrs["scene"].startswith("{#")]
    assert lost in everything
    for args in (["show", store], ["report", store, "-o", tmp_path / "r"],
                 ["compare", store, other, "-o", tmp_path / "c"],
                 ["export", store, "--netcdf", tmp_path / "x.nc", "--partial"]):
        r = invoke(*args)
        assert r.exit_code == 0, r.output
        lines = warnings_of(r)
        assert lines and all(lost in line for line in lines), r.stderr
        assert len(lines) == (2 if args[0] == "export" else 1), r.stderr  # + what it left out
    check = invoke("store", "check", store)
    assert check.exit_code == 1 and f"damaged {lost}" in check.stdout


def test_a_flipped_bit_in_a_small_array_is_a_damaged_run(tmp_path, pristine):
    """issue 22 item 4: a bit flipped in a one-value array (step_peak_force, which was
    stored contiguous and unchecked) and one in a gzip'd history: HDF5's Fletcher-32 check
    fails on read, so show RUN and export --csv RUN refuse the run in one line (exit 2),
    report draws a gap and says so once, export --netcdf leaves it out (exit 1), store
    check lists it. (At e2f98d4 export --csv writes the flipped value, exit 0.)"""
    store = copy_store(pristine, tmp_path)
    small, shard, attrs = run_in(store, 0.0, 113.0)
    with h5py.File(shard, "r") as f:
        d = f["runs"][small]["step_peak_force"]
        peak = float(d[0])
        assert d.fletcher32 and d.chunks == (1,)
        where = d.id.get_chunk_info(0).byte_offset
    flip_raw(shard, peak, where, where + 8)
    big, _, _ = run_in(store, 0.0, 678.0)
    flip_chunk_byte(shard, f"runs/{big}/sensor_force")
    for rid, name in ((small, "step_peak_force"), (big, "sensor_force")):
        one = invoke("show", store, rid)
        assert one.exit_code == 2 and f"run {rid} cannot be read" in one.stderr
        assert f"its history '{name}' cannot be read" in one.stderr
        assert len(one.stderr.splitlines()) == 1
        out = invoke("export", store, rid, "--csv", tmp_path / "k.csv")
        assert out.exit_code == 2 and f"run {rid} cannot be read" in out.stderr
    report = invoke("report", store, "-o", tmp_path / "r")
    assert report.exit_code == 0
    gaps = [line for line in report.stderr.splitlines() if "cannot be read" in line]
    assert len(gaps) <= 1, report.stderr  # the runs its figures read: one line
    nc = invoke("export", store, "--netcdf", tmp_path / "x.nc")
    assert nc.exit_code == 1 and "2 run(s)" in nc.stderr
    rep = check_store(store)
    assert set(rep.damaged) == {small, big}


def test_digests_are_one_definition_and_every_copy_carries_them(pristine):
    """issue 22 item 4: the digest in a run's attributes is run_digest of the others (the
    one function writer, readers and check use); both records (index and shard) carry it
    after the canonical JSON they cover; every /summary row's digest is row_digests of its
    values; every array is chunked with Fletcher-32; the layout version is still 2."""
    from granchain.store import row_digests, run_digest

    s = Store(pristine)
    entries = s._catalog().entries
    for path in [pristine, *sorted(shards_dir(pristine).iterdir())]:
        with h5py.File(path, "r") as f:
            assert f.attrs["layout_version"] == 2
            table = f["summary"][()]
            assert [d.encode() for d in row_digests(table)] == list(table["digest"])
            assert f["summary"].fletcher32 and f["records"].fletcher32
            configs = [c.decode() for c in f["configs"][()]]
            for rid, text in zip(table["run_id"], f["records"][()], strict=True):
                rid = rid.decode()
                record = json.loads(text)
                assert record["digest"] == entries[rid].attrs["digest"]
                assert text.endswith(f', "digest": "{record["digest"]}"}}'.encode())
                assert record["config_sha256"] == store_mod._text_sha256(
                    configs[record["config_index"]])
            if "runs" in f and path != pristine:
                for rid in f["runs"]:
                    g = f["runs"][rid]
                    a = {k: store_mod._attr(v) for k, v in g.attrs.items()}
                    assert a["digest"] == run_digest(rid, a)
                    assert all(g[k].fletcher32 and g[k].chunks for k in g)
    rep = check_store(pristine)
    assert rep.intact and not rep.unverified and not rep.copies


def test_a_store_written_before_digests_reads_as_unverified(tmp_path):
    """issue 22 item 4: a store written by e2f98d4's code (tests/data/pre_digest: no
    digests, no checksums) reads as it did: show lists its 4 runs with no warning, store
    check says they are unverified and exits 0; a sweep into it adds verified runs beside
    them and leaves them unverified (no digest is made up for values never checked)."""
    store = copy_store(DATA / "pre_digest" / "s.h5", tmp_path)
    with h5py.File(store, "r") as f:  # the index's stamp vouches again, as when written
        stamps = json.loads(f.attrs["shards"])
    for name, (_, mtime) in stamps.items():
        os.utime(shards_dir(store) / name, ns=(mtime, mtime))
    shown = invoke("show", store)
    assert shown.exit_code == 0 and not warnings_of(shown), shown.output
    old = set(Store(store).run_ids())
    assert len(old) == 4
    check = invoke("store", "check", store)
    assert check.exit_code == 0, check.output
    assert f"{store}: 4 readable run(s) unverified" in check.stdout
    make_store(store, offsets_mm=(0.0,), masses_g=(28.2,))
    rep = check_store(store)
    assert rep.intact and set(rep.unverified) == old
    assert len(rep.ok) + len(rep.failed) == 5
    with h5py.File(store, "r") as f:
        table = f["summary"][()]
        fresh = {r.decode(): d for r, d in zip(table["run_id"], table["digest"], strict=True)}
    assert {rid for rid, d in fresh.items() if d == b""} == old


def test_a_journal_run_that_fails_its_digest_is_set_aside(tmp_path, pristine):
    """issue 22 item 4: a run journaled, then changed on disk (its peak force flipped
    before any commit): readers leave it out with one line, a writer sets it aside and
    does not count it as done."""
    store = copy_store(pristine, tmp_path)
    rid, shard, attrs = run_in(store, 0.0, 14.1)
    journal_dir(store).mkdir()
    journalled = journal_dir(store) / f"{rid}.h5"
    with h5py.File(journalled, "w") as j, h5py.File(shard, "r") as f:
        j.attrs["layout"] = store_mod.JOURNAL_LAYOUT
        f.copy(f["runs"][rid], j, name="run")
    flip_attribute(journalled, attrs["peak_force_N"])
    shown = invoke("show", store, "--format", "csv")
    assert any("journal" in w and rid in w for w in warnings_of(shown)), shown.stderr
    rows = {r["run_id"]: r for r in csv.DictReader(shown.stdout.splitlines())}
    assert float(rows[rid]["peak_force_N"]) == attrs["peak_force_N"]  # its shard's copy
    with StoreWriter(store) as w:
        assert rid in w.statuses()  # the committed copy still counts
    assert (journal_dir(store) / f"{rid}.h5.damaged").exists()


def test_salvage_takes_the_newest_copy_that_matches_its_digest(tmp_path, pristine):
    """issue 22 item 4: a run in two shards (run again) whose newer copy's attributes fail
    their digest: store check lists the run as damaged (its newest copy is the one read),
    salvage keeps the older, intact copy."""
    store = copy_store(pristine, tmp_path)
    rid, shard, attrs = run_in(store, 0.0, 113.0)
    newer = shards_dir(store) / "00000002.h5"
    store_mod._write_shard(newer, [(rid, shard, f"runs/{rid}", attrs)])
    flip_attribute(newer, attrs["peak_force_N"])
    assert "do not match their digest" in check_store(store).damaged[rid]
    new = tmp_path / "saved.h5"
    n = salvage(store, new)
    assert n == len(Store(pristine).run_ids())
    assert Store(new).run_attrs()[rid]["peak_force_N"] == attrs["peak_force_N"]
    assert check_store(new).intact


def test_the_documented_digest_reads_without_granchain(pristine):
    """issue 22 item 4: the digest as docs/store.md defines it for a reader without
    granchain (hashlib and json only) is the digest every run carries."""
    text = (Path(__file__).parent.parent / "docs" / "store.md").read_text()
    block = text.split("To check a run's attributes without granchain")[1]
    code = block.split("```python\n")[1].split("```")[0]
    with h5py.File(pristine, "r") as f:
        for rid in f["runs"]:
            scope = {"run": f["runs"][rid]}
            exec(code, scope)  # noqa: S102 - the documented snippet itself
            assert scope["attrs"]["digest"] == run_in(pristine, *point_of(scope["attrs"]))[2][
                "digest"]


def point_of(attrs: dict) -> tuple[float, float]:
    return attrs["offset_m"] * 1e3, attrs["striker_mass_kg"] * 1e3


def test_bit_rot_under_the_indexed_stamp_is_saved_around(tmp_path, pristine):
    """issue 22 item 4: a bit flipped in a run's attributes on the disk itself (the shard's
    size and time as indexed): a writer, reading the index's rows only, still counts the run
    as done; store check finds it, and salvage leaves it out, so a sweep into the salvaged
    store runs it again (docs/store.md, *Damaged stores*)."""
    store = copy_store(pristine, tmp_path)
    rid, shard, attrs = run_in(store, 40.5, 113.0)
    flip_attribute(shard, attrs["peak_force_N"])
    with StoreWriter(store) as w:
        assert rid in w.statuses()
    assert "do not match their digest" in check_store(store).damaged[rid]
    new = tmp_path / "saved.h5"
    salvage(store, new)
    assert set(Store(new).run_ids()) == set(Store(pristine).run_ids()) - {rid}
    make_store(new, **POINTS)  # the sweep again: the missing run stored anew
    assert check_store(new).intact and rid in Store(new).run_ids()
