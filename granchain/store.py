"""The HDF5 results store: layout, crash-safe per-run writes, resume, check/salvage, read API.

Layout (``LAYOUT_VERSION`` 2; docs/store.md is the full reference)::

    STORE                   the index, a small HDF5 file
    /                       attrs: layout, layout_version, created, granchain_version, ...,
                            shards (JSON: shard name -> [size, mtime_ns] when indexed)
    /runs/<run_id>          external link to the run's group in its shard (newest copy)
    /shards/<name>          external link to a shard's root
    /summary                one row per indexed run (compound dataset), field ``shard``
    /records, /configs      every indexed run's attributes (JSON, configs stored once)
    STORE.shards/<seq>.h5   one immutable file per commit: /runs/<run_id>/ (attrs and
                            histories), /summary, /records, /configs of its runs
    STORE.journal/<id>.h5   finished runs not yet committed (one small file each)
    STORE.lock              the writer's lock (fcntl), holds the writer's pid

Crash safety (why: an HDF5 file modified in place can be left with torn metadata by a
SIGKILL during a flush, and HDF5 has no journal of its own). No HDF5 file is ever modified
in place; every file is written under a temporary name, fsynced and renamed:

1. *Journal*: each finished run goes to ``STORE.journal/<id>.h5``. A run is reported done
   only after that rename, so a kill at any moment leaves either the whole run or nothing.
2. *Commit*: the journal runs are copied into a new shard ``STORE.shards/<seq>.h5`` (the
   only file a commit writes: its cost does not grow with the store), then the journal
   files are deleted. A run in two shards (a commit redone after a kill, a failed run
   retried) is read from the newest.
3. *Index*: STORE is rewritten (links, summary, records of every run; no run data) when the
   shards outside it hold as many runs as it does, and when a writer closes: amortized O(1)
   per run, and a plain HDF5 reader sees every run once a sweep has ended.

Readers (``Store``) take the index's records for the shards it lists (a shard whose size or
mtime changed since is read from its runs' own attributes, which are authoritative), then
the shards it does not list, then the journal. A missing or unreadable index, shard or run
leaves out what it held, and says so in one line; only a store with nothing readable is an
error. Stores of layout version 1 (one file holding every run) are read as they are and
migrated on a writer's first commit (the old file becomes shard 0, by a hard link).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granchain import output_files, probes, quantities
from granchain.errors import GranchainError
from granchain.filtered_chunks import deflate, write_chunks
from granchain.keys import unit_of
from granchain.output_files import fsync_dir as _fsync_dir
from granchain.scene import NUMERICS_VERSION, RUN_ID_VERSION
from granchain.version import __version__

LAYOUT = "granchain-store"
LAYOUT_VERSION = 2
READ_VERSIONS = (1, 2)  # layout 1: one file holding every run (granchain before shards)
SHARD_LAYOUT = "granchain-shard"
JOURNAL_LAYOUT = "granchain-journal-run"
PARTIAL = ".partial-"
DEFAULT_TIME_BASE = "t"  # the time base of a history without a ``time_base`` attribute

# /summary: the run's identity, every quantity declared stored_summary (in their order),
# then how it ran.
RUN_FIELDS: tuple[tuple[str, str], ...] = (
    ("run_id", "S16"),
    ("offset_m", "f8"),
    ("striker_mass_kg", "f8"),
    ("model", "S8"),
    ("status", "S8"),
)
RUN_TAIL_FIELDS: tuple[tuple[str, str], ...] = (
    ("dt_s", "f8"),
    ("n_steps", "i8"),
    ("wall_time_s", "f8"),
    ("match_key", "S16"),
    ("replica", "i8"),  # 0: a configured scene; k > 0: its k-th perturbed replica
    ("replica_of", "S16"),  # the configured scene's run_id (replicas only)
)
SUMMARY_FIELDS: tuple[tuple[str, str], ...] = (
    *RUN_FIELDS,
    *((q.name, "f8") for q in quantities.QUANTITIES if q.stored_summary),
    *RUN_TAIL_FIELDS,
)
# ``Store.summary``: every per-run column of summary.csv, in its order, in SI (offset_m for
# offset_mm, ...): the run's identity, the contract quantities (energy_ratio among them),
# the other quantities, how it ran, then how many warnings it carries.
TABLE_FIELDS: tuple[tuple[str, str], ...] = (
    *RUN_FIELDS,
    *((q.name, "f8") for q in quantities.QUANTITIES if q.contract),
    *((q.name, "f8") for q in quantities.QUANTITIES if not q.contract),
    *RUN_TAIL_FIELDS[:4],
    ("error", "S"),
    *RUN_TAIL_FIELDS[4:],
    ("n_warnings", "i8"),
)
# The unit of each summary field ("" for text, counts and ratios).
FIELD_UNITS: dict[str, str] = {
    "offset_m": "m", "striker_mass_kg": "kg", "dt_s": "s", "wall_time_s": "s",
    **{q.name: "" if q.unit == "1" else q.unit for q in quantities.QUANTITIES},
}
# The order of summary rows: by offset, then striker mass (replicas after their scene).
ROW_ORDER = ("offset_m", "striker_mass_kg", "replica", "run_id")


class StoreError(GranchainError):
    """A store that cannot be opened, is locked, or is not a granchain store."""


# The libraries whose versions are stored with every run and at the store's root, after
# granchain's own (``VERSION_KEYS``, in that order; ``granchain show`` prints them): what the
# bits of a history depend on (numpy, scipy, numba and the LLVM it compiles with) and what
# wrote them (h5py).
LIBRARIES = ("numpy", "scipy", "numba", "llvmlite", "h5py")
VERSION_KEYS = ("granchain_version", "numerics_version", "run_id_version",
                "kernel_source_hash", *(f"{name}_version" for name in LIBRARIES))


def versions() -> dict[str, str]:
    """granchain's version, numerics, run id version and kernel source hash, then the
    version of each of ``LIBRARIES`` (``<name>_version``)."""
    import h5py
    import llvmlite
    import numba
    import scipy

    from granchain.core import KERNEL_SOURCE_HASH

    found = {"numpy": np, "scipy": scipy, "numba": numba, "llvmlite": llvmlite, "h5py": h5py}
    return {"granchain_version": __version__, "numerics_version": NUMERICS_VERSION,
            "run_id_version": RUN_ID_VERSION, "kernel_source_hash": KERNEL_SOURCE_HASH,
            **{f"{name}_version": found[name].__version__ for name in LIBRARIES}}


_versions = versions  # the old private name


def journal_dir(path: str | Path) -> Path:
    p = Path(path)
    return p.with_name(p.name + ".journal")


def lock_path(path: str | Path) -> Path:
    p = Path(path)
    return p.with_name(p.name + ".lock")


def shards_dir(path: str | Path) -> Path:
    p = Path(path)
    return p.with_name(p.name + ".shards")


def _is_a_store_file(path: Path) -> bool:
    """An existing file that is a granchain store (a layout-2 index, a pack, a layout-1
    store): its shards or journal folder beside it, or its root's layout attribute."""
    if not path.is_file():
        return False
    if shards_dir(path).is_dir() or journal_dir(path).is_dir():
        return True
    import h5py

    try:
        if not h5py.is_hdf5(path):
            return False
        with h5py.File(path, "r", locking=False) as f:
            return _attr(f.attrs.get("layout")) in (LAYOUT, SHARD_LAYOUT, JOURNAL_LAYOUT)
    except (OSError, ValueError):  # unreadable: not known to be a store
        return False


def refuse_writing_over_a_store(option: str, out: str | Path, store: str | Path) -> None:
    """An output ``out`` (given as ``option``, e.g. ``--csv``) that would replace stored runs
    is refused in one line before anything is written: the store ``store`` being read (or
    its symlink's target), a file of its shards or journal folder, its lock, or any other
    granchain store. An export renames its file over what is there (output_files), so
    ``export STORE --netcdf STORE`` replaced the store's index with the netCDF file."""
    dst, target = Path(out).resolve(), Path(store).resolve()
    what = None
    if dst == target:
        what = f"the store {store} itself"
    elif dst.parent == shards_dir(target):
        what = f"a shard of the store {store}"
    elif dst.parent == journal_dir(target):
        what = f"a journal run of the store {store}"
    elif dst == lock_path(target):
        what = f"the lock file of the store {store}"
    elif _is_a_store_file(dst):  # another store, or a shard or journal run of one
        what = f"the granchain store file {out}"
    if what is not None:
        raise StoreError(f"{option} {out}: expected a file that is no part of a granchain "
                         f"store, got {what} (writing there would replace its runs)")


def _journal_files(path: Path) -> dict[str, Path]:
    """Complete journal runs (``<run_id>.h5``); ``.tmp-`` files are unfinished writes."""
    d = journal_dir(path)
    if not d.is_dir():
        return {}
    return {p.name[:-3]: p for p in sorted(d.iterdir())
            if p.name.endswith(".h5") and not p.name.startswith(".")}


def _shard_files(path: Path) -> dict[str, Path]:
    """The committed shards of the store at ``path`` (``<seq>.h5`` in its shards folder),
    oldest first, by their key: the file name (the index names another store's shards by
    their absolute path); ``.tmp-`` files are unfinished."""
    d = shards_dir(path)
    if not d.is_dir():
        return {}
    return {p.name: p for p in sorted(d.iterdir())
            if p.name.endswith(".h5") and not p.name.startswith(".")}


def _seq_of(key: str) -> int:
    """A shard's sequence number (the commits' order), from its name."""
    stem = Path(key).name[:8]
    return int(stem) if stem.isdigit() else -1


def _stamp_of(path: Path) -> list[int] | None:
    with contextlib.suppress(OSError):
        st = path.stat()
        return [st.st_size, st.st_mtime_ns]
    return None


def _identity_of(path: Path) -> tuple[int, ...] | None:
    """A file's inode, size, mtime and ctime: any write or rename since changes the ctime
    (os.utime too), so a file with the same identity holds the same bytes."""
    with contextlib.suppress(OSError):
        st = path.stat()
        return (st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    return None


def _refuse_a_text_file(path: Path, shown) -> None:
    """A StoreError for a file of text given as a store (a CSV, a config: ``sweep -o
    data.csv``), which is no damaged store to salvage: no shards or journal beside it, and
    its first 4 kB UTF-8 without a NUL (an HDF5 file's first bytes hold several)."""
    if shards_dir(path).is_dir() or journal_dir(path).is_dir():
        return
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return
    if not head or b"\0" in head:
        return
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 3:  # not merely a character cut at 4 kB
            return
    raise StoreError(f"{shown}: not a granchain store (a text file; a store is an HDF5 file "
                     "such as results/paper.h5)")


def _open_h5(path: Path, mode: str, wait: float = 10.0, name: Path | None = None):
    """Open with h5py; while another process holds the file (HDF5 file locks), retry.
    ``name``: the path the user gave, for the messages."""
    import h5py

    shown = name or path
    deadline = time.monotonic() + wait
    while True:
        try:
            return h5py.File(path, mode)
        except FileNotFoundError:
            raise StoreError(f"{shown}: store not found") from None
        except (OSError, ValueError) as exc:
            text = str(exc)
            # HDF5's own file lock ("unable to lock file"); not "sblock" of a truncated file
            if "unable to lock" in text.lower() and time.monotonic() < deadline:
                time.sleep(0.05)
                continue
            if "signature" in text or "truncated" in text or "file image" in text:
                _refuse_a_text_file(path, shown)
                what = "truncated or corrupted" if path.stat().st_size else "empty"
                raise StoreError(f"{shown}: not a readable HDF5 file ({what}); see what can be "
                                 f"saved with: granchain store check {shown}") from None
            msg = text.split("(")[0].strip() or type(exc).__name__
            raise StoreError(f"{shown}: cannot open as an HDF5 store ({msg}); see what can be "
                             f"saved with: granchain store check {shown}") from None


def _layout_version(path: Path, f) -> int:
    """The layout version of an opened store file (0: an empty file); a StoreError for a
    foreign file or a version this granchain does not read."""
    layout = _attr(f.attrs.get("layout"))
    if layout is None and len(f.keys()) == 0:
        return 0
    if layout != LAYOUT:
        raise StoreError(f"{path}: not a granchain store (no '{LAYOUT}' layout attribute)")
    version = int(f.attrs.get("layout_version", -1))
    if version not in READ_VERSIONS:
        made_by = _attr(f.attrs.get("granchain_version", "?"))
        raise StoreError(f"{path}: store layout version {version} (written by granchain "
                         f"{made_by}), this granchain {__version__} reads version(s) "
                         f"{', '.join(map(str, READ_VERSIONS))} only; use a matching "
                         "granchain to read it")
    return version


def _attr(value):
    """h5py attribute values back to plain Python."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _why(exc: BaseException) -> str:
    """An exception in a few words, one line."""
    if "filter returned failure" in str(exc):  # HDF5's Fletcher-32 check, or zlib's
        return "a chunk fails its checksum or does not decompress"
    text = str(exc).split("\n")[0].split(" (")[0].strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@dataclass
class StoredRun:
    run_id: str
    attrs: dict
    arrays: dict[str, np.ndarray]
    units: dict[str, str]
    time_bases: dict[str, str]
    # the force probes' table (docs/store.md, "The probe table"); None: the run has none
    probes: np.ndarray | None = None

    @property
    def scene(self) -> dict:
        return json.loads(self.attrs["scene"])

    @property
    def status(self) -> str:
        return self.attrs["status"]

    @property
    def warnings(self) -> list[str]:
        return run_warnings(self.attrs)

    def time_base(self, name: str) -> str:
        """The dataset holding the sample times of history ``name``."""
        return self.time_bases.get(name) or DEFAULT_TIME_BASE


def run_warnings(attrs: dict) -> list[str]:
    """The warnings stored with a run (its ``warnings`` attribute; none before it existed)."""
    text = attrs.get("warnings")
    return list(json.loads(text)) if text else []


class DamagedRun(StoreError):
    """A run whose attributes or arrays fail their check (the message says which)."""


def _read_group(run_id: str, g) -> StoredRun:
    """A run read in full: its attributes checked against their digest (``attrs_problem``),
    its arrays by HDF5 (Fletcher-32 checksums, where stored). DamagedRun when either fails."""
    attrs = {k: _attr(v) for k, v in g.attrs.items()}
    why = attrs_problem(run_id, attrs)
    if why:
        raise DamagedRun(why)
    arrays = {}
    for k in g:
        try:
            arrays[k] = g[k][()]
        except OSError as exc:  # a checksum that fails, a chunk that does not decompress
            raise DamagedRun(f"its history {k!r} cannot be read ({_why(exc)})") from None
    table = arrays.pop(probes.PROBE_TABLE, None)
    why = probe_table_problem(attrs, table)
    if why:
        raise DamagedRun(why)
    units = {k: _attr(g[k].attrs.get("units", "")) for k in arrays}
    bases = {k: _attr(g[k].attrs.get("time_base", "")) for k in arrays}
    return StoredRun(run_id, attrs, arrays, units, bases, table)


def probe_table_problem(attrs: dict, table: np.ndarray | None) -> str:
    """Why a run's probe table cannot be used ("" when it can, or the run has none): the
    attribute PROBE_TABLE_DIGEST, which the run's digest covers, names the table's bytes."""
    recorded = attrs.get(probes.PROBE_TABLE_DIGEST)
    if recorded is None:
        return "" if table is None else "its probe table has no probes_sha256 attribute"
    if table is None:
        return "its probe table is missing"
    if probes.table_digest(table) != recorded:
        return f"its probe table {MISMATCH}"
    return ""


def _group_attrs(g) -> dict:
    return {k: _attr(v) for k, v in g.attrs.items()}


# --- digests: every copy of a run's values checked against what was written ----------------
#
# A run's attributes carry ``digest``: SHA-256 of its id and the canonical JSON of its other
# attributes (``run_digest``), computed once, when the run is journaled. Its records (index
# and shard) hold that JSON byte for byte, so a reader checks a record by hashing its text;
# each /summary row carries the digest of its own values (``row_digests``), written only
# from attributes that matched theirs. Arrays are covered by HDF5's Fletcher-32 filter. A
# run without ``digest`` (stored before digests) is *unverified*, never damaged for that.

DIGEST_PREFIX = b"granchain run digest 1\n"  # the definition's version, hashed with it
MISMATCH = "does not match its digest"  # the words of a digest failure (one copy)
MISMATCH_ATTRS = "do not match their digest"  # (a run's attributes, several runs)
JSON_ATTRS = ("scene", "warnings", "axes", "draws")  # attributes holding JSON text
NOT_DIGESTED = ("digest", "config", "config_index", "config_sha256")


def _text_sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8", "surrogateescape")).hexdigest()


def canonical_attrs(attrs: dict) -> bytes:
    """A run's attributes as canonical JSON (keys sorted, values as stored, UTF-8), ``config``
    replaced by ``config_sha256`` (the runs of a sweep share one config text, stored once
    in /configs); without ``digest``. What ``run_digest`` hashes, and a record's text."""
    plain = {k: _attr(v) for k, v in attrs.items() if k not in NOT_DIGESTED}
    if attrs.get("config") is not None:
        plain["config_sha256"] = _text_sha256(str(attrs["config"]))
    elif "config_sha256" in attrs:
        plain["config_sha256"] = attrs["config_sha256"]
    return json.dumps(plain, ensure_ascii=False, sort_keys=True,
                      default=_attr).encode("utf-8", "surrogateescape")


def _digest_of(run_id: str, canonical: bytes) -> str:
    return hashlib.sha256(DIGEST_PREFIX + run_id.encode() + b"\n" + canonical).hexdigest()


def run_digest(run_id: str, attrs: dict) -> str:
    """The digest of a run's attributes (the one definition: writer, readers and check)."""
    return _digest_of(run_id, canonical_attrs(attrs))


def attrs_problem(run_id: str, attrs: dict) -> str:
    """Why a run's attributes cannot be used ("" when they can): a key every run has is
    missing, a JSON attribute does not parse, or they do not match their ``digest``."""
    for key in ("scene", "status", "model"):
        if key not in attrs:
            return f"attribute {key!r} missing"
    if "digest" in attrs and run_digest(run_id, attrs) != attrs["digest"]:
        return f"its attributes {MISMATCH_ATTRS}"
    for key in JSON_ATTRS:
        text = attrs.get(key)
        if text:
            try:
                json.loads(text)
            except (TypeError, ValueError) as exc:
                return f"its {key!r} attribute is not JSON ({_why(exc)})"
    return ""


def row_digests(table: np.ndarray) -> list[str]:
    """The digest of each /summary row: SHA-256 of its fields other than ``digest``, in the
    table's field order, packed little-endian (text NUL-padded to its width)."""
    names = [n for n in table.dtype.names if n != "digest"]
    packed = np.empty(len(table), dtype=[(n, table.dtype[n].newbyteorder("<"))
                                         for n in names])
    for n in names:
        packed[n] = table[n]
    raw, width = packed.tobytes(), packed.dtype.itemsize
    return [hashlib.sha256(raw[i * width:(i + 1) * width]).hexdigest()
            for i in range(len(table))]


# --- records: every run's attributes as one table (what readers read instead of the runs) ---


def _encode_records(rows: Sequence[tuple[str, dict]]) -> tuple[list[bytes], list[bytes]]:
    """Each run's record: its canonical attributes (``canonical_attrs``), then the index of
    its config in the list of distinct configs and its digest, appended after the sorted
    keys: ``{...canonical..., "config_index": 0, "digest": "..."}``. A StoreError for
    attributes that do not match their digest (what is written is what was checked)."""
    configs: dict[str, int] = {}
    texts = []
    for rid, a in rows:
        body = canonical_attrs(a)
        tail = []
        if a.get("config") is not None:
            tail.append(f'"config_index": {configs.setdefault(a["config"], len(configs))}')
        if "digest" in a:
            if _digest_of(rid, body) != a["digest"]:
                raise StoreError(f"run {rid}: its attributes {MISMATCH_ATTRS}; not written")
            tail.append(f'"digest": "{a["digest"]}"')
        joint = ", " if len(body) > 2 and tail else ""
        texts.append(body[:-1] + (joint + ", ".join(tail)).encode() + b"}")
    return texts, [c.encode() for c in configs]


def _record_problem(run_id: str, text: bytes, a: dict, config_sha: list[str]) -> str:
    """Why a decoded record ``a`` (its text ``text``) cannot be used ("" when it can, or when
    it carries no digest: unverified). The record's own text is hashed up to the tail the
    writer appends; a record written otherwise is checked from its decoded values."""
    digest = a.get("digest")
    if digest is None:
        return ""
    index = a.get("config_index")
    if index is not None:
        if not (isinstance(index, int) and 0 <= index < len(config_sha)):
            return f"its record {MISMATCH}"
        if a.get("config_sha256", config_sha[index]) != config_sha[index]:
            return f"its config {MISMATCH}"
    tail = ((f', "config_index": {index}' if index is not None else "")
            + f', "digest": "{digest}"}}').encode()
    if text.endswith(tail):
        got = _digest_of(run_id, text[:len(text) - len(tail)] + b"}")
    else:  # written by another writer: its decoded values, canonically
        plain = {k: v for k, v in a.items() if k != "config_index"}
        if index is not None:
            plain["config_sha256"] = config_sha[index]
        got = run_digest(run_id, plain)
    return "" if got == digest else f"its record {MISMATCH}"


def _write_texts(f, name: str, texts: list[bytes]) -> None:
    """A fixed-width byte-string dataset, gzip-compressed (JSON compresses ~10 x), its chunks
    checksummed (Fletcher-32)."""
    width = max((len(t) for t in texts), default=1) or 1
    data = np.array(texts, dtype=f"S{width}")
    kw = {"compression": "gzip", "compression_opts": 4, "fletcher32": True,
          "chunks": (max(1, min(len(data), 2 ** 20 // width)),)} if len(data) else {}
    f.create_dataset(name, data=data, **kw)


def _summary_array(rows: Sequence[tuple[str, dict]], fields) -> np.ndarray:
    """The rows as a compound table of ``fields``; a text field is widened to its longest
    value (a level name of any length is stored intact, a short one as before)."""
    fields = [(name, _text_width(name, kind, rows)) for name, kind in fields]
    table = np.zeros(len(rows), dtype=np.dtype(fields))
    for i, (rid, a) in enumerate(rows):
        for name, kind in fields:
            value = rid if name == "run_id" else a.get(name, _missing(kind))
            if value is None:
                value = _missing(kind)
            table[i][name] = str(value).encode() if kind.startswith("S") else value
    return table


def _text_width(name: str, kind: str, rows: Sequence[tuple[str, dict]]) -> str:
    """``kind``, or for a text field ("S<width>") the width of its longest value if wider."""
    if not kind.startswith("S"):
        return kind
    longest = max((len(str(rid if name == "run_id" else a.get(name) or "").encode())
                   for rid, a in rows), default=0)
    return f"S{max(int(kind[1:] or 1), longest)}"


def _write_tables(f, rows: Sequence[tuple[str, dict]], shards: Sequence[str] | None = None
                  ) -> None:
    """/summary (rows in ``ROW_ORDER``; with ``shards``, the field ``shard``; each row's
    ``digest``, empty for a run stored before digests), and aligned with it /records and
    /configs; each chunked and checksummed (Fletcher-32)."""
    fields = SUMMARY_FIELDS + ((("shard", "i4"),) if shards is not None else ()) \
        + (("digest", "S64"),)
    if shards is not None:  # the row's shard: an index into /shard_paths
        paths = sorted(set(shards), key=lambda key: (_seq_of(key), key))
        number = {key: i for i, key in enumerate(paths)}
        _write_texts(f, "shard_paths", [key.encode() for key in paths])
        rows = [(rid, a | {"shard": number[s]}) for (rid, a), s in zip(rows, shards,
                                                                           strict=True)]
    texts, configs = _encode_records([(rid, _without(a, "shard")) for rid, a in rows])
    table = _summary_array(rows, fields)
    # a row's digest only where its attributes matched theirs (_encode_records checked)
    verified = np.array(["digest" in a for _, a in rows], dtype=bool)
    table["digest"] = b""
    table["digest"][verified] = [d.encode() for d in row_digests(table[verified])]
    order = np.argsort(table, order=list(ROW_ORDER), kind="stable")
    table = table[order]
    d = f.create_dataset("summary", data=table, maxshape=(None,), chunks=True,
                         fletcher32=True)
    d.attrs["units"] = json.dumps({name: FIELD_UNITS.get(name, "") for name, _ in fields})
    _write_texts(f, "records", [texts[i] for i in order])
    _write_texts(f, "configs", configs)


def _without(attrs: dict, key: str) -> dict:
    return {k: v for k, v in attrs.items() if k != key} if key in attrs else attrs


def _read_records(f, statuses_only: bool = False
                  ) -> tuple[list[tuple[str, dict]], dict[str, str], np.ndarray]:
    """(run_id, attributes) of every run a file's /records hold whose row and record match
    their digests (KeyError without records); run_id -> why of those that do not; the
    /summary table. ``statuses_only``: (run_id, {"status": ...}) from /summary alone (what a
    writer needs)."""
    table = f["summary"][()]
    ids = [x.decode() for x in table["run_id"]]
    bad: dict[str, str] = {}
    if "digest" in (table.dtype.names or ()):  # rows written before digests have none
        rows_with = np.flatnonzero(table["digest"] != b"")
        got = row_digests(table[rows_with])
        for i, digest in zip(rows_with, got, strict=True):
            if digest.encode() != table["digest"][i]:
                bad[ids[i]] = f"its /summary row {MISMATCH}"
    if statuses_only:
        f["records"]  # noqa: B018 - a file without records is read from its runs' attributes
        return ([(rid, {"status": st.decode()}) for rid, st in
                 zip(ids, table["status"], strict=True) if rid not in bad], bad, table)
    records, configs = f["records"], f["configs"][()]
    shared = [c.decode() if isinstance(c, bytes) else str(c) for c in configs]
    config_sha = [_text_sha256(c) for c in shared]
    if len(ids) != len(records):
        raise ValueError(f"/summary has {len(ids)} rows, /records {len(records)}")
    rows = []
    for start in range(0, len(records), 4096):  # a slice at a time: fixed-width rows are big
        for rid, text in zip(ids[start:start + 4096], records[start:start + 4096],
                             strict=True):
            try:
                a = json.loads(text)
            except ValueError as exc:
                bad.setdefault(rid, f"its record is not JSON ({_why(exc)})")
                continue
            why = bad.get(rid) or _record_problem(rid, text, a, config_sha)
            if why:
                bad[rid] = why
                continue
            a.pop("config_sha256", None)
            index = a.pop("config_index", None)
            if index is not None:
                a["config"] = shared[index]
            rows.append((rid, a))
    return rows, bad, table


# --- the catalog: which runs a store holds, and where ---------------------------------------


class LayoutError(StoreError):
    """A file that is not a granchain store, or of a layout this granchain does not read."""


@dataclass
class Entry:
    file: Path  # the file holding the run's group: a shard, or a layout-1 STORE
    attrs: dict
    shard: str  # the shard's name ("" for a layout-1 STORE)


@dataclass
class Catalog:
    """What the index, the shards and a layout-1 file say a store holds (not the journal)."""

    version: int = 0  # of the index: 2, 1 (a layout-1 file), 0 (none, or unreadable)
    index_readable: bool = False
    index_error: str = ""
    root: dict = field(default_factory=dict)
    entries: dict[str, Entry] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)  # shard key -> path, every shard
    damaged: dict[str, str] = field(default_factory=dict)  # run_id -> why it cannot be read
    problems: list[str] = field(default_factory=list)  # one line each
    indexed: dict[str, list[int] | None] = field(default_factory=dict)  # name -> stamp
    unverified: list[str] = field(default_factory=list)  # shards no index stamp vouches for
    outside: list[str] = field(default_factory=list)  # shards the index does not list
    relocated: bool = False  # shards found where a copied index was written (shards_at)
    explained: set[str] = field(default_factory=set)  # damaged runs a problem line names
    copies: dict[str, str] = field(default_factory=dict)  # run_id -> its copy that failed
    index_copies_bad: set[str] = field(default_factory=set)  # index rows failing digests

    def unexplained(self) -> dict[str, str]:
        return {rid: why for rid, why in self.damaged.items() if rid not in self.explained}

    def unreadable(self) -> dict[str, str]:
        """run_id -> why, of the listed runs that cannot be read: the damaged ones, and
        those of a shard no index stamp vouches for (written by a killed sweep, or changed
        since indexed) that do not read in full (each checked, its data read)."""
        out = dict(self.damaged)
        for shard in self.unverified:
            out |= _check_shard(self.files[shard], [rid for rid, e in self.entries.items()
                                                    if e.shard == shard])
        return out


def _attrs_rows(f, p: Path, names: Sequence[str], where: str = ""
                ) -> tuple[list[tuple[str, dict]], dict[str, str]]:
    """(run_id, attributes) of the runs ``names`` of an open shard (or pack: ``where``
    names the file in the reasons), from their own attributes (each checked:
    ``attrs_problem``); run_id -> why of those that cannot be used."""
    where = where or f"shard {p.name}"
    rows, damaged = [], {}
    for rid in names:
        try:
            attrs = _group_attrs(f["runs"][rid])
        except Exception as exc:  # noqa: BLE001
            damaged[rid] = f"{where}: {_why(exc)}"
            continue
        why = attrs_problem(rid, attrs)
        if why:
            damaged[rid] = f"{where}: {why}"
        else:
            rows.append((rid, attrs))
    return rows, damaged


def _read_shard_rows(p: Path, from_attrs: bool, statuses_only: bool = False
                     ) -> tuple[list[tuple[str, dict]], dict[str, str], str, dict[str, str]]:
    """(run_id, attributes) of a shard's runs, from its /records, or from the runs' own
    attributes (``from_attrs``, or when the records cannot be read; for a run whose row or
    record does not match its digest); the runs whose attributes cannot be used; a one-line
    problem when the file does not open; run_id -> why of the shard's table copies that do
    not match their digests (their runs read from their attributes)."""
    import h5py

    try:
        f = h5py.File(p, "r")
    except Exception as exc:  # noqa: BLE001 - a damaged shard leaves out its runs only
        return [], {}, f"shard {p.name} cannot be read ({_why(exc)})", {}
    with f:
        tables = ""  # why the shard's own tables cannot be used
        if not from_attrs and "records" in f:  # a layout-1 shard 0 has none: attributes
            try:
                rows, bad, _ = _read_records(f, statuses_only)
            except Exception as exc:  # noqa: BLE001 - its runs' attributes are read instead
                tables = f"its /summary or /records cannot be read ({_why(exc)})"
            else:
                copies = {rid: f"shard {p.name}: {why}" for rid, why in bad.items()}
                more, damaged = _attrs_rows(f, p, sorted(bad)) if bad else ([], {})
                return rows + more, damaged, "", copies
        try:
            names = sorted(k for k in f["runs"] if not k.startswith(PARTIAL))
        except Exception as exc:  # noqa: BLE001
            return [], {}, f"shard {p.name}: its runs cannot be listed ({_why(exc)})", {}
        rows, damaged = _attrs_rows(f, p, names)
        copies = {rid: f"shard {p.name}: {tables}" for rid in names} if tables else {}
        return rows, damaged, "", copies


def _read_legacy(f, target: Path, cat: Catalog) -> None:
    """A layout-1 store: every run's attributes from its group (the only copy), or, in a pack
    (``pack``: a layout-1 file with a shard's tables), from its /records, each row and
    record checked against its digest (a run whose copy fails is read from its group)."""
    if "records" in f:
        try:
            rows, bad, _ = _read_records(f)
        except Exception:  # noqa: BLE001 - the runs' own attributes are read instead
            pass
        else:
            cat.entries |= {rid: Entry(target, attrs, "") for rid, attrs in rows}
            more, damaged = _attrs_rows(f, target, sorted(bad), target.name)
            cat.entries |= {rid: Entry(target, attrs, "") for rid, attrs in more}
            cat.damaged |= damaged
            cat.copies |= {rid: f"{target.name}: {why}" for rid, why in bad.items()}
            return
    try:
        names = sorted(k for k in f["runs"] if not k.startswith(PARTIAL)) if "runs" in f else []
    except Exception as exc:  # noqa: BLE001
        cat.problems.append(f"its runs cannot be listed ({_why(exc)})")
        return
    for rid in names:
        try:
            attrs = _group_attrs(f["runs"][rid])
        except Exception as exc:  # noqa: BLE001
            cat.damaged[rid] = _why(exc)
            continue
        why = attrs_problem(rid, attrs)
        if why:
            cat.damaged[rid] = why
        else:
            cat.entries[rid] = Entry(target, attrs, "")


def _read_index(target: Path, name: Path, cat: Catalog, can_fall_back: bool,
                statuses_only: bool = False) -> dict[str, list[tuple[str, dict]]]:
    """Open the index (or a layout-1 file) into ``cat``; its rows by shard. Rows or records
    that do not match their digests are not used: every shard is then read from its own
    (``cat.copies``)."""
    try:
        f = _open_h5(target, "r", name=name)
    except StoreError as exc:
        if not can_fall_back:
            raise
        cat.index_error = str(exc).split("; see what")[0].split(": ", 1)[-1]
        cat.problems.append(f"the index cannot be read ({cat.index_error}); its shards "
                            "are read directly")
        return {}
    by_shard: dict[str, list[tuple[str, dict]]] = {}
    with f:
        try:
            version = _layout_version(name, f)
        except StoreError as exc:
            raise LayoutError(str(exc)) from None
        cat.root = _group_attrs(f)
        cat.index_readable, cat.version = True, version
        if version == 1:
            _read_legacy(f, target, cat)
        elif version == 2:
            try:
                cat.indexed = json.loads(cat.root.get("shards", "{}"))
                rows, bad, table = _read_records(f, statuses_only)
                paths = [x.decode() for x in f["shard_paths"][()]]
                shard_of = {x.decode(): paths[i]
                            for x, i in zip(table["run_id"], table["shard"], strict=True)}
            except Exception as exc:  # noqa: BLE001
                cat.problems.append(f"the index's records cannot be read ({_why(exc)}); its "
                                    "shards are read directly")
                cat.indexed, rows, bad, shard_of = {}, [], {}, {}
            for rid, attrs in rows:
                by_shard.setdefault(shard_of[rid], []).append((rid, attrs))
            if bad:  # which row is whose cannot be trusted: each shard from its own records
                cat.copies |= {rid: f"the index: {why}" for rid, why in bad.items()}
                cat.index_copies_bad = set(bad)
                cat.problems.append(f"the index's copy of {len(bad)} run(s) {MISMATCH} "
                                    f"({_listing(sorted(bad), 4)}); its shards are read "
                                    "directly")
    return by_shard


def _read_catalog(target: Path, name: Path | None = None, use_index: bool = True,
                  statuses_only: bool = False) -> Catalog:
    """The runs of the store at ``target`` (resolved), newest shard first; ``name``: the
    path the user gave (messages). Raises a StoreError only for a foreign or newer file,
    or when neither an index nor a shard nor a journal can be read."""
    name = name or target
    cat = Catalog()
    shards = _shard_files(target)
    by_shard: dict[str, list[tuple[str, dict]]] = {}
    if use_index and target.exists():
        by_shard = _read_index(target, name, cat, bool(shards or _journal_files(target)),
                               statuses_only)
        if cat.version == 1:
            return cat  # shards beside a layout-1 file: an unfinished migration, redone
    # the shards the index names (a copy of STORE alone: its original's) and its own
    _locate_indexed(target, cat, by_shard)
    cat.files = {key: shards_dir(target) / key for key in cat.indexed} | shards
    for shard in cat.indexed:
        if not cat.files[shard].is_file():
            del cat.files[shard]
            lost = [rid for rid, _ in by_shard.get(shard, [])]
            cat.problems.append(f"shard {shard} is missing: its {len(lost)} run(s) are left out")
            cat.damaged |= {rid: f"shard {shard} missing" for rid in lost}
            cat.explained |= set(lost)
    shard_copies: dict[str, str] = {}
    for shard, p in sorted(cat.files.items(), key=lambda kv: (_seq_of(kv[0]), kv[0])):
        # oldest first: a newer copy of a run replaces an older
        known = shard in cat.indexed
        if known and stamp_matches(cat.indexed[shard], p):
            if cat.index_copies_bad:  # the shard as indexed: its own records, checked
                rows, damaged, problem, copies = _read_shard_rows(p, False, statuses_only)
            else:
                rows, damaged, problem, copies = by_shard.get(shard, []), {}, "", {}
        else:
            cat.unverified.append(shard)
            if not known:
                cat.outside.append(shard)
            rows, damaged, problem, copies = _read_shard_rows(p, known, statuses_only)
        if problem:
            lost = [rid for rid, _ in by_shard.get(shard, [])]
            cat.problems.append(problem + (f": its {len(lost)} run(s) are left out"
                                           if lost else ": its runs are left out"))
            damaged = {rid: problem for rid in lost}
            cat.explained |= set(lost)
        shard_copies |= copies
        for rid, why in damaged.items():
            cat.entries.pop(rid, None)
            cat.damaged[rid] = why
        for rid, attrs in rows:
            cat.entries[rid] = Entry(p, attrs, shard)
            cat.damaged.pop(rid, None)
    for rid in cat.index_copies_bad - set(cat.entries) - set(cat.damaged):
        cat.damaged[rid] = f"the index's copy {MISMATCH}, and no shard holds the run"
    if shard_copies:  # one line: the runs were read from their own attributes instead
        cat.copies |= shard_copies
        first = sorted(shard_copies)[0]
        cat.problems.append(f"the shard copy (/summary or /records) of {len(shard_copies)} "
                            f"run(s) cannot be used ({_listing(sorted(shard_copies), 4)}; "
                            f"{first}: {shard_copies[first].split(': ', 1)[-1]}): read from "
                            "the runs' own attributes")
    return cat


def _locate_indexed(target: Path, cat: Catalog,
                    by_shard: dict[str, list[tuple[str, dict]]]) -> None:
    """An indexed shard not found beside STORE (STORE copied alone elsewhere) is read where
    the index was written (``shards_at``) and named by its absolute path from then on."""
    at = cat.root.get("shards_at")
    own = shards_dir(target)
    if not at or Path(at) == own or own.is_dir():
        return  # a store with its own shards folder reads that one only
    for key in list(cat.indexed):
        if Path(key).is_absolute() or not (Path(at) / key).is_file():
            continue
        found = str(Path(at) / key)
        cat.relocated = True
        cat.indexed[found] = cat.indexed.pop(key)
        if key in by_shard:
            by_shard[found] = by_shard.pop(key)


def stamp_matches(stamp: list[int] | None, p: Path) -> bool:
    """Whether a shard is as the index saw it (same size and mtime): then its records there
    are its runs' attributes; else (edited, replaced, copied) its runs are read anew."""
    return stamp is not None and list(stamp) == _stamp_of(p)


def _mismatched(why: str) -> bool:
    """Whether a damage reason is a digest failure (not an unreadable part)."""
    return MISMATCH in why or MISMATCH_ATTRS in why


def _damage_lines(name: Path, damaged: dict[str, str]) -> list[str]:
    """One line per kind of damage (a count and the first ids): runs whose attributes or
    rows do not match their digests, runs that cannot be read."""
    mismatch = sorted(rid for rid, why in damaged.items() if _mismatched(why))
    other = sorted(rid for rid in damaged if not _mismatched(damaged[rid]))
    hint = f"left out; see what can be saved with: granchain store check {name}"
    return ([f"{len(mismatch)} run(s) do not match their digest ({_listing(mismatch, 4)}): "
             f"{hint}"] if mismatch else []) + \
        ([f"{len(other)} run(s) cannot be read ({_listing(other, 4)}): {hint}"]
         if other else [])


def _warn(name: Path, message: str) -> None:
    print(f"granchain: warning: {name}: {message}", file=sys.stderr)


class Store:
    """Read access to a store. Opens its files only for the duration of each call, or, used
    as a context manager (``with Store(path) as s:``), once for the whole block.

    Runs still in the journal (finished, not yet committed) are read like committed ones.
    What cannot be read (an index, a shard, a run) is left out and said once on stderr
    (``problems``); a store with nothing readable raises a StoreError.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.target = self.path.resolve()  # a symlinked store: its target, and its folders
        self._holding = False
        self._files: dict[Path, tuple[object, list[int] | None]] = {}
        self._cat: Catalog | None = None
        self._cat_key: tuple | None = None
        self._told: set[str] = set()
        if not (self.target.is_file() or _journal_files(self.target)
                or _shard_files(self.target)):
            raise StoreError(f"{self.path}: store not found")
        self._catalog()

    def __enter__(self) -> Store:
        self._holding = True
        return self

    def __exit__(self, *exc) -> None:
        self._holding = False
        self.close()

    def close(self) -> None:
        for handle, _ in self._files.values():
            handle.close()
        self._files.clear()

    def _catalog(self) -> Catalog:
        """The catalog, read again when a commit has changed the index or the shards."""
        d = shards_dir(self.target)
        key = (tuple(_stamp_of(self.target) or ()), tuple(_stamp_of(d) or ()))
        if self._cat is None or key != self._cat_key:
            self._cat, self._cat_key = _read_catalog(self.target, self.path), key
            lines = self._cat.problems + _damage_lines(self.path, self._cat.unexplained())
            for line in lines:
                if line not in self._told:
                    self._told.add(line)
                    _warn(self.path, line)
        if self._holding and self._cat.index_readable:
            with self._h5(self.target):
                pass  # the index stays open for the block (reopened when replaced)
        return self._cat

    @property
    def _held(self):
        """The index file held open inside a ``with`` block (None outside one)."""
        held = self._files.get(self.target)
        return held[0] if held is not None else None

    @property
    def problems(self) -> list[str]:
        """One line for each part of the store that cannot be read (empty: all of it can)."""
        cat = self._catalog()
        return cat.problems + _damage_lines(self.path, cat.unexplained())

    def damaged(self) -> dict[str, str]:
        """run_id -> why, of the runs known to be in the store that cannot be read."""
        return dict(self._catalog().damaged)

    def unreadable_runs(self) -> dict[str, str]:
        """run_id -> why, of the runs the store lists that a sweep into it would run again,
        as its StoreWriter finds them: the damaged ones and those of a shard no index stamp
        vouches for that do not read in full, but a run whose journalled copy reads.
        Read-only (``sweep --dry-run``)."""
        journalled = self._journal_attrs()
        return {rid: why for rid, why in self._catalog().unreadable().items()
                if rid not in journalled}

    @contextlib.contextmanager
    def _h5(self, path: Path) -> Iterator:
        """A file of the store, read-only; inside a ``with`` block kept open (and reopened
        when a commit has replaced it)."""
        if self._holding:
            stamp = _stamp_of(path)
            held = self._files.get(path)
            if held is not None and held[1] != stamp:
                held[0].close()
                held = None
            if held is None:
                held = (_open_h5(path, "r", name=self.path), stamp)
                self._files[path] = held
            yield held[0]
            return
        f = _open_h5(path, "r", name=self.path)
        try:
            yield f
        finally:
            f.close()

    def _journal_attrs(self) -> dict[str, dict]:
        """run_id -> attributes of the journal's runs whose attributes can be used (a
        damaged one is left out, and said once)."""
        out, bad = {}, {}
        for rid, p in _journal_files(self.target).items():
            with contextlib.suppress(Exception):  # committed meanwhile, or unreadable
                with _open_h5(p, "r") as j:
                    attrs = _group_attrs(j["run"])
                why = attrs_problem(rid, attrs)
                if why:
                    bad[rid] = why
                else:
                    out[rid] = attrs
        if bad:
            first = sorted(bad)[0]
            line = (f"{len(bad)} run(s) in the journal cannot be used "
                    f"({_listing(sorted(bad), 4)}): left out ({first}: {bad[first]})")
            if line not in self._told:
                self._told.add(line)
                _warn(self.path, line)
        return out

    def run_ids(self) -> list[str]:
        return sorted(set(self._catalog().entries) | set(self._journal_attrs()))

    def run_attrs(self) -> dict[str, dict]:
        """Attributes of every complete run (committed or journalled), without the arrays:
        from the index's and the shards' records, not from each run."""
        by_id = {rid: e.attrs for rid, e in self._catalog().entries.items()}
        by_id.update(self._journal_attrs())
        return by_id

    @property
    def summary(self):
        """One row per complete run, from the run attributes (the authoritative copy): the
        columns ``TABLE_FIELDS`` (summary.csv's per-run columns in its order, in SI, with
        the energy ratio over the stored runs), then a study's (``axis_columns``), rows
        sorted by offset, striker mass, then a study's numeric columns;
        ``.attrs["units"]`` gives each column's unit. Values as stored: no run is left out
        or recomputed (``granchain.report.summary_table`` does that)."""
        import warnings

        from granchain.analysis import energy_ratios

        attrs = self.run_attrs()
        table = summary_frame(attrs, TABLE_FIELDS)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a missing straight twin is NaN, as documented
            table["energy_ratio"] = energy_ratios(table, ["match_key"])
        study = [col for col in axis_columns(attrs).columns[1:]
                 if table[col].dtype.kind in "fiu"]  # a study's runs by their axes too
        order = [*ROW_ORDER[:2], *study, *ROW_ORDER[2:]]
        table = table.sort_values(order, kind="stable").reset_index(drop=True)
        table.attrs["units"] = {name: FIELD_UNITS.get(name, "") for name, _ in TABLE_FIELDS}
        table.attrs["units"] |= axis_columns(attrs).attrs["units"]
        return table

    def resolve(self, prefix: str) -> str:
        """The run id that starts with ``prefix`` (case-insensitive); a StoreError listing
        the candidates when none or several do."""
        ids = self.run_ids()
        wanted = prefix.strip().lower()
        hits = [rid for rid in ids if rid.startswith(wanted)] if wanted else []
        if len(hits) == 1:
            return hits[0]
        if hits:
            raise StoreError(f"{self.path}: run id prefix {prefix!r} matches {len(hits)} runs: "
                             f"{_listing(hits)}; give more digits")
        damaged = self.damaged()
        lost = [rid for rid in sorted(damaged) if wanted and rid.startswith(wanted)]
        if len(lost) == 1:  # a run the store holds, damaged: say so, not "no such run"
            raise StoreError(self._unreadable(lost[0], damaged[lost[0]]))
        near = _nearest(ids, wanted)
        held = f"it holds {len(ids)} run(s)" + (f", nearest: {_listing(near)}" if near
                                                 else f": {_listing(ids)}" if ids else "")
        raise StoreError(f"{self.path}: no run id starts with {prefix!r}; {held}")

    def run(self, run_id: str) -> StoredRun:
        journal = _journal_files(self.target).get(run_id)
        journal_why = ""
        if journal is not None:
            try:
                with _open_h5(journal, "r") as j:
                    return _read_group(run_id, j["run"])
            except DamagedRun as exc:
                journal_why = f"journal: {exc}"
            except Exception:  # noqa: BLE001, S110 - committed meanwhile: read the shard
                pass
        cat = self._catalog()
        entry = cat.entries.get(run_id)
        if entry is None:
            if journal_why or run_id in cat.damaged:
                raise StoreError(self._unreadable(run_id, journal_why or cat.damaged[run_id]))
            raise StoreError(f"{self.path}: no run {run_id!r} in this store")
        try:
            with self._h5(entry.file) as f:
                return _read_group(run_id, f["runs"][run_id])
        except Exception as exc:  # noqa: BLE001 - a damaged run is one line, not a traceback
            why = str(exc) if isinstance(exc, DamagedRun) else _why(exc)
            raise StoreError(self._unreadable(run_id, why)) from None

    def _unreadable(self, run_id: str, why: str) -> str:
        return (f"{self.path}: run {run_id} cannot be read ({why}); see what can be saved "
                f"with: granchain store check {self.path}")

    def attrs(self) -> dict:
        """The root attributes of the index (of a layout-1 file: of the file)."""
        return dict(self._catalog().root)


def listing(ids: list[str], limit: int = 8) -> str:
    """The first ``limit`` ids, then how many more."""
    shown = ", ".join(ids[:limit])
    return shown + (f", ... ({len(ids) - limit} more)" if len(ids) > limit else "")


_listing = listing


def _nearest(ids: list[str], wanted: str) -> list[str]:
    """The run ids sharing the longest (non-empty) common prefix with ``wanted``."""
    for n in range(len(wanted), 0, -1):
        near = [rid for rid in ids if rid.startswith(wanted[:n])]
        if near:
            return near
    return []


def summary_frame(attrs: dict[str, dict], fields=SUMMARY_FIELDS):
    """One row per run of ``attrs`` (run_id -> attributes), sorted by run id, with the
    columns ``fields`` (name, HDF5 kind); a missing value is NaN, 0 or empty. A store
    holding a study's runs adds its columns after them (``axis_columns``)."""
    import pandas as pd

    rows = [{name: a.get(name, _missing(kind)) for name, kind in fields if name != "run_id"}
            | {"run_id": rid} for rid, a in sorted(attrs.items())]
    table = pd.DataFrame(rows, columns=[name for name, _ in fields])
    study = axis_columns(attrs)
    for col in study.columns[1:]:
        if col not in table.columns:
            table[col] = study[col].to_numpy()
    return table


# The run attributes of a study (granchain.sweep.scene_meta): JSON objects {dotted key: SI
# value} of its axes and of its draws, and the uncertainty sample index.
STUDY_ATTRS = ("axes", "draws")
NO_SAMPLE = -1


def _study_values(a: dict, name: str) -> dict:
    text = a.get(name)
    if not text:
        return {}
    try:
        values = json.loads(text)
    except (TypeError, ValueError):
        return {}
    return values if isinstance(values, dict) else {}


def axis_columns(attrs: dict[str, dict]):
    """A study's columns of the summary: one row per run of ``attrs`` (run_id ->
    attributes), sorted by run id as ``summary_frame``: ``run_id``, one column per axis key
    and per drawn key, named by the dotted config key (its SI value; NaN where a run has no
    such key; a drawn value wins over an axis value of one key), in the order the runs give
    them (a config's own), then ``sample`` (-1 outside an ensemble). ``.attrs["units"]``:
    each column's SI unit. A store without study runs (no axes, no draws, no sample) gives
    the ``run_id`` column alone."""
    import pandas as pd

    ids = sorted(attrs)
    per_run = [{**_study_values(attrs[rid], "axes"), **_study_values(attrs[rid], "draws")}
               for rid in ids]
    samples = [attrs[rid].get("sample", NO_SAMPLE) for rid in ids]
    keys = list(dict.fromkeys(key for values in per_run for key in values))
    table = pd.DataFrame({"run_id": ids})
    if keys or any(k != NO_SAMPLE for k in samples):
        for key in keys:
            column = [values.get(key, math.nan) for values in per_run]
            table[key] = pd.Series(column, dtype=None if any(
                isinstance(v, (str, list, dict, bool)) for v in column) else "float64")
        table["sample"] = pd.Series(samples, dtype="int64")
    table.attrs["units"] = {key: unit_of(key) for key in keys} | (
        {"sample": ""} if "sample" in table.columns else {})
    return table


def with_axis_columns(table, attrs: dict[str, dict]):
    """``table`` (rows with a ``run_id`` column) with the study's columns of ``attrs``
    (``axis_columns``) it lacks appended, matched by run id; their units join
    ``table.attrs["units"]`` when it has them."""
    columns = axis_columns(attrs)
    units = columns.attrs["units"]
    study = columns.set_index("run_id")
    out = table.copy()
    added = [col for col in study.columns if col not in out.columns]
    for col in added:
        out[col] = out["run_id"].map(study[col]).to_numpy()
    if "units" in out.attrs:
        out.attrs["units"] = dict(out.attrs["units"]) | {col: units[col] for col in added}
    return out


def _missing(kind: str):
    return "" if kind.startswith("S") else (0 if kind.startswith("i") else math.nan)


def open_store(path: str | Path) -> Store:
    return Store(path)


def _init_root(f, layout: str = LAYOUT, created: str | None = None) -> None:
    f.attrs["layout"] = layout
    f.attrs["layout_version"] = LAYOUT_VERSION
    f.attrs["created"] = created or time.strftime("%Y-%m-%dT%H:%M:%S%z")
    for k, v in versions().items():
        f.attrs[k] = v


def run_attributes(result, scene_json: str, config_json: str, scene_meta: dict,
                   warnings: list[str]) -> dict:
    """The attributes a run is stored with (granchain.simulate gives its Dataset the same)."""
    attrs = {
        "scene": scene_json, "config": config_json, "model": result.model,
        "status": result.status, "error": result.error, "dt_s": result.dt,
        "n_steps": int(result.n_steps), "wall_time_s": float(result.wall_time),
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "warnings": json.dumps(warnings, ensure_ascii=False), "n_warnings": len(warnings),
        **scene_meta, **versions(),
    }
    attrs.update(dict(result.derived))
    attrs["analysis_version"] = quantities.ANALYSIS_VERSION  # of the derived values
    attrs.update({f"meta_{k}": v for k, v in result.meta.items()})
    table = getattr(result, "probe_table", None)
    if table is not None:
        attrs[probes.PROBE_TABLE_DIGEST] = probes.table_digest(table)
    return attrs


# The deflate level of a run's histories (stores written before issue 25 item 4: 4; a reader
# never needs to know). Float64 samples are mostly mantissa noise: level 4 saves 1.3 % of a
# dem-fe run's bytes for a third more deflate time (benchmarks/bench_journal.py).
HISTORY_DEFLATE = 1
_history_deflate = deflate  # ISA-L's at level 1 (zlib's streams); a test puts zlib's here


def _array_options(arr: np.ndarray) -> dict:
    """How a history is stored: chunked with a Fletcher-32 checksum of each chunk (every
    array, the small ones too: HDF5 checks it on every read), gzip (HISTORY_DEFLATE) with
    shuffle over 1024 values. A 0-d or empty array cannot be chunked: stored as it is,
    unchecked."""
    if arr.ndim == 0 or arr.size == 0:
        return {}
    kw: dict = {"chunks": True, "fletcher32": True}
    if arr.size > 1024:
        kw |= {"compression": "gzip", "compression_opts": HISTORY_DEFLATE, "shuffle": True}
    return kw


# --- attributes written without h5py's per-call overhead, and known without reading back ---
#
# HDF5 spends ~35 us an attribute and h5py's ``attrs[k] = v`` as much again (it guesses the
# type, builds two HDF5 types and a dataspace, checks for an old one); a run has ~110. The
# plain scalars a run's attributes are (str, float, int, bool) are written with the types
# h5py's high-level call gives them, built once; HDF5 hands each back as the same Python
# value, so the digest is computed from the values written, not from a read-back.
# Anything else (bytes, arrays, a str holding NUL, an int outside int64) goes through h5py
# and is read back. tests/test_store.py::test_attributes_written_fast_are_what_h5py_writes


def _scalar_space():
    from h5py import h5s

    return h5s.create(h5s.SCALAR)


_ATTR_TYPES: dict = {}  # numpy dtype -> (file type, memory type), as h5py builds them


def _attr_types(dtype: np.dtype) -> tuple:
    if dtype not in _ATTR_TYPES:
        from h5py import h5t

        _ATTR_TYPES[dtype] = (h5t.py_create(dtype, logical=True), h5t.py_create(dtype))
    return _ATTR_TYPES[dtype]


_INT64 = (-2**63, 2**63)


def _plain_attr(value) -> tuple[np.ndarray, object] | None:
    """``value`` as the 0-d array h5py would write and the value HDF5 hands back (what
    ``_attr`` of a read gives); None for a value outside the fast path."""
    kind = type(value)
    if kind is str:
        if "\x00" in value:  # HDF5 strings end at a NUL
            return None
        import h5py

        return np.array(value, dtype=h5py.string_dtype()), value
    if kind is float or kind is bool:
        return np.array(value), value
    if kind is int:
        return (np.array(value), value) if _INT64[0] <= value < _INT64[1] else None
    if isinstance(value, np.generic) and value.dtype.kind in "fiub":
        return np.asarray(value), value.item()
    return None


def write_attrs(obj, attrs: dict) -> dict:
    """Set ``attrs`` on a new HDF5 object (none of them there yet): the attributes h5py's
    ``obj.attrs[k] = v`` writes, byte for byte. Returns them as a read gives them back
    (``_group_attrs``)."""
    from h5py import h5a

    oid, space, stored = obj.id, None, {}
    for k, v in attrs.items():
        plain = _plain_attr(v)
        if plain is None:
            obj.attrs[k] = v
            stored[k] = _attr(obj.attrs[k])
            continue
        data, stored[k] = plain
        file_type, memory_type = _attr_types(data.dtype)
        space = space or _scalar_space()
        a = h5a.create(oid, k.encode(), file_type, space)
        try:
            a.write(data, mtype=memory_type)
        finally:
            a.close()
    return stored


# A history's dataset made by h5d.create with the creation property list, type and space of
# the first one h5py's create_dataset made of the same shape, dtype and options (h5py's
# builds them anew each time: a third of a run's dataset cost); a deflated one's chunks
# filtered here (filtered_chunks: ISA-L's deflate). With zlib's deflate, the file holds
# what h5py's high-level calls write, every chunk byte for byte:
# tests/test_journal.py::test_the_journal_file_holds_what_h5py_writes_chunk_for_chunk
_DATASETS: dict = {}
_DATASETS_KEPT = 64  # distinct (shape, dtype, options): a sweep's runs share a few


def _create_history(g, name: str, arr: np.ndarray, options: dict):
    key = (arr.shape, arr.dtype.str, tuple(sorted(options.items())))
    made = _DATASETS.get(key)
    numeric = arr.dtype.kind in "fiub"
    # the pipeline filtered_chunks writes (_array_options' for a long history): filtered here
    deflated = numeric and options.get("compression") == "gzip" and bool(
        options.get("shuffle") and options.get("fletcher32"))
    level = options.get("compression_opts")
    if made is None or not name.isascii() or "/" in name or not numeric:
        if deflated:
            d = g.create_dataset(name, shape=arr.shape, dtype=arr.dtype, **options)
            write_chunks(d.id, arr, d.chunks, level, _history_deflate)
        else:
            d = g.create_dataset(name, data=arr, **options)
        if len(_DATASETS) >= _DATASETS_KEPT:
            _DATASETS.clear()
        _DATASETS[key] = (d.id.get_create_plist(), d.id.get_type(), d.id.get_space(),
                          d.chunks)
        return d
    import h5py
    from h5py import h5d, h5s

    dcpl, file_type, space, chunks = made
    dsid = h5d.create(g.id, name.encode(), file_type, space, dcpl=dcpl)
    if deflated:
        write_chunks(dsid, arr, chunks, level, _history_deflate)
    else:
        dsid.write(h5s.ALL, h5s.ALL, np.ascontiguousarray(arr))
    return h5py.Dataset(dsid)


def _write_group(g, result, attrs: dict, run_id: str | None = None) -> dict:
    """A run's histories and attributes; with ``run_id``, then its ``digest`` (of the
    attributes as HDF5 hands them back, so every later read compares like with like).
    Returns the attributes as a read of the group gives them."""
    for name, arr in result.histories.items():
        arr = np.asarray(arr)
        d = _create_history(g, name, arr, _array_options(arr))
        history = {"units": result.units.get(name, "")}
        if name in result.time_bases:
            history["time_base"] = result.time_bases[name]
        write_attrs(d, history)
    table = getattr(result, "probe_table", None)
    if table is not None:  # a compound dataset, checksummed like the histories
        d = g.create_dataset(probes.PROBE_TABLE, data=table, chunks=True, fletcher32=True)
        write_attrs(d, {"units": json.dumps(quantities.PROBE_TABLE_UNITS)})
    stored = write_attrs(g, attrs)
    if run_id is not None:
        stored |= write_attrs(g, {"digest": run_digest(run_id, stored)})
    return stored


def _atomic(dest: Path, tmp: Path):
    """Write ``tmp``, then fsync it and rename it to ``dest`` (whole, or not at all)."""
    return output_files.replaced(dest, tmp)


def _h5_atomic(dest: Path, tmp: Path):
    """A new HDF5 file ``dest``, built in memory and written whole under the name ``tmp``:
    libhdf5 never writes to the disk, so a full disk is a plain OSError naming ``dest``
    (output_files.hdf5_file: a write failing inside libhdf5 can crash the process)."""
    return output_files.hdf5_file(dest, tmp)


# (run_id, the file holding its group, the group's path there, its attributes)
ShardItem = tuple[str, Path, str, dict]


def _write_shard(dest: Path, items: Sequence[ShardItem], root: dict | None = None) -> None:
    """A new immutable shard: the runs' groups copied as they are, and their tables;
    ``root``: root attributes set over a shard's (a pack's layout)."""
    import h5py

    with _h5_atomic(dest, dest.with_name(f".tmp-{dest.name}-{os.getpid()}")) as out:
        _init_root(out, SHARD_LAYOUT)
        out.attrs.update(root or {})
        runs = out.create_group("runs")
        source: tuple[Path, object] | None = None
        try:
            for rid, path, inner, _ in items:
                if source is None or source[0] != path:
                    if source is not None:
                        source[1].close()
                    source = (path, h5py.File(path, "r"))
                out.copy(source[1][inner], runs, name=rid)
        finally:
            if source is not None:
                source[1].close()
        _write_tables(out, [(rid, attrs) for rid, _, _, attrs in items])


def _write_index(target: Path, entries: dict[str, Entry],
                 stamps: dict[str, list[int] | None], created: str | None,
                 extra: dict | None = None) -> None:
    """STORE, the index: links to every shard and run, and every run's summary and record."""
    import h5py

    rows = sorted(entries.items())
    with _h5_atomic(target, target.with_name(f".{target.name}.index-{os.getpid()}")) as f:
        _init_root(f, LAYOUT, created)
        f.attrs["shards"] = json.dumps(stamps)
        f.attrs["shards_at"] = str(shards_dir(target))  # where a copy of STORE alone looks
        for k, v in (extra or {}).items():
            f.attrs[k] = v
        runs = f.create_group("runs")
        folder = shards_dir(target).name
        for rid, e in rows:  # relative: the store and its folder can be moved together
            link = e.shard if Path(e.shard).is_absolute() else f"{folder}/{e.shard}"
            runs[rid] = h5py.ExternalLink(link, f"/runs/{rid}")
        _write_tables(f, [(rid, e.attrs) for rid, e in rows], [e.shard for _, e in rows])


# A shard is built in memory before it is written (_h5_atomic, twice its size while its
# image is taken): a commit of more journal bytes than this writes several shards, so that
# a commit holds about twice this much at a time.
SHARD_BYTES = 64 * 2**20


def _journal_size(item: ShardItem) -> int:
    return item[1].stat().st_size


def _shard_batches(items: Sequence[ShardItem], size_of=_journal_size
                   ) -> Iterator[list[ShardItem]]:
    """``items`` in order, in batches of at most SHARD_BYTES bytes (``size_of(item)``: a
    journal run's file size), one run alone when it is larger."""
    limit = SHARD_BYTES
    batch: list[ShardItem] = []
    size = 0
    for item in items:
        n = size_of(item)
        if batch and size + n > limit:
            yield batch
            batch, size = [], 0
        batch.append(item)
        size += n
    if batch:
        yield batch


def _shard_name(seq: int) -> str:
    return f"{seq:08d}.h5"



@dataclass(frozen=True)
class JournalImage:
    """A run's journal file as bytes (``journal_image``), with what ``StoreWriter.write_image``
    keeps for its commit: the attributes the file holds (as a read gives them back) and the
    run's status."""

    run_id: str
    status: str
    image: bytes
    stored: dict


def journal_image(result, scene_json: str, config_json: str, scene_meta: dict,
                  warnings: Sequence[str] | None = None) -> JournalImage:
    """A run's journal file built in memory (its histories deflated, its digest taken): the
    bytes ``StoreWriter.write`` writes. ``warnings`` as ``StoreWriter.write`` takes them."""
    stored_warnings = list(result.warnings if warnings is None else warnings)
    with output_files.hdf5_image(result.run_id) as (f, image):
        write_attrs(f, {"layout": JOURNAL_LAYOUT, "layout_version": LAYOUT_VERSION})
        stored = _write_group(f.create_group("run"), result,
                              run_attributes(result, scene_json, config_json, scene_meta,
                                             stored_warnings), result.run_id)
    return JournalImage(result.run_id, result.status, image[0], stored)


class StoreWriter:
    """The single writer of a store (the sweep driver). Use as a context manager.

    ``wait``: when another writer holds the lock, wait for it (True: forever; a number: at
    most that many seconds) instead of refusing. ``commit_interval``: the least time between
    two commits of the journal into a new shard (0: commit after every run).
    """

    def __init__(self, path: str | Path, wait: bool | float = False,
                 commit_interval: float = 30.0, on_wait=None):
        self.path = Path(path)
        self.target = self.path.resolve()  # a symlink: write and lock its target
        self.wait = wait
        self.commit_interval = commit_interval
        self.on_wait = on_wait
        self._lock_fd: int | None = None
        self._last_commit = time.monotonic()
        self._commit_cost = 0.0
        self._statuses: dict[str, str] = {}
        self._damaged: dict[str, str] = {}  # runs found unreadable: not done
        self._legacy = False  # a layout-1 file, migrated on the first commit
        self._indexed_rows = 0  # runs the index holds
        self._outside_rows = 0  # runs committed to shards since the index was written
        self._index_stale = False
        self._created: str | None = None
        self._next_seq = 0
        self._relocated = False  # a copy of STORE alone, reading its original's shards
        # run_id -> (its journal file's identity, its attributes as written): what the commit
        # takes instead of reading the file, while the file is the one written
        self._journaled: dict[str, tuple[tuple[int, ...] | None, dict]] = {}

    # --- lock ---------------------------------------------------------------------------

    def _lock(self) -> None:
        self.target.parent.mkdir(parents=True, exist_ok=True)
        lp = lock_path(self.target)
        fd = os.open(lp, os.O_CREAT | os.O_RDWR, 0o644)
        deadline = None if self.wait is True or not self.wait else \
            time.monotonic() + float(self.wait)
        told = False
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
                if not self.wait or (deadline is not None and time.monotonic() > deadline):
                    os.close(fd)
                    hint = "" if self.wait else " (add --wait to wait for it)"
                    raise StoreError(f"{self.path}: another sweep (pid {holder}) is writing "
                                     f"this store{hint}") from None
                if not told and self.on_wait is not None:
                    self.on_wait(f"{self.path}: waiting for the sweep with pid {holder} to "
                                 "finish writing this store")
                told = True
                time.sleep(0.2)
        try:
            with output_files.named(lp):  # a full disk: the lock file is what failed
                os.ftruncate(fd, 0)
                os.pwrite(fd, str(os.getpid()).encode(), 0)
        except BaseException:
            os.close(fd)  # and with it the lock
            raise
        self._lock_fd = fd

    def _unlock(self) -> None:
        if self._lock_fd is not None:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self) -> StoreWriter:
        if self.target.is_file():  # refused before its lock file is made beside it
            _refuse_a_text_file(self.target, self.path)
        self._lock()
        try:
            self._open()  # read-only: a refused store is untouched
            self._clean_journal()
            self.commit(force=True, create=False)  # a journal left by a killed sweep
        except BaseException:
            self._unlock()
            raise
        return self

    def __exit__(self, exc_type, *exc) -> None:
        try:
            # A sweep that failed before its first run leaves no new, empty store behind.
            self.commit(force=True, create=exc_type is None, final=True)
        finally:
            self._unlock()

    def _open(self) -> None:
        """What the store holds: each run's status from the records (no run is opened),
        the runs of shards no index stamp vouches for checked in full."""
        shards = _shard_files(self.target)
        if not self.target.exists() and not shards:
            return
        cat = _read_catalog(self.target, self.path, statuses_only=True)
        self._legacy = cat.version == 1
        self._created = _attr(cat.root.get("created")) if cat.root else None
        for line in cat.problems:
            _warn(self.path, line)
        self._damaged = cat.unreadable()  # a journalled copy that reads: _clean_journal
        if self._damaged:
            _warn(self.path, f"{len(self._damaged)} run(s) cannot be read "
                             f"({_listing(sorted(self._damaged), 4)}): they run again")
        self._statuses = {rid: str(e.attrs.get("status", "")) for rid, e in cat.entries.items()
                          if rid not in self._damaged}
        outside = set(cat.outside)
        self._outside_rows = sum(1 for e in cat.entries.values() if e.shard in outside)
        self._indexed_rows = len(cat.entries) - self._outside_rows
        self._index_stale = bool(outside or cat.unverified or cat.problems or self._damaged
                                 or (cat.version == 2 and not cat.index_readable))
        self._next_seq = 1 + max((_seq_of(key) for key in [*shards, *cat.indexed]),
                                 default=-1)
        self._relocated = cat.relocated

    # --- journal ------------------------------------------------------------------------

    def _clean_journal(self) -> None:
        for pattern in (f".{self.target.name}.commit-*", f".{self.target.name}.index-*"):
            for p in self.target.parent.glob(pattern):
                p.unlink(missing_ok=True)  # an index or commit interrupted before its rename
        for p in shards_dir(self.target).glob(".tmp-*"):
            p.unlink(missing_ok=True)  # a shard interrupted before its rename
        d = journal_dir(self.target)
        if not d.is_dir():
            return
        for p in d.iterdir():
            if p.name.startswith(".tmp-"):
                p.unlink(missing_ok=True)  # an unfinished write of a killed sweep
        for rid, p in _journal_files(self.target).items():
            try:
                with _open_h5(p, "r") as j:
                    why = attrs_problem(rid, _group_attrs(j["run"]))
                    if why:
                        raise DamagedRun(why)
                    self._statuses[rid] = _attr(j["run"].attrs["status"])
                self._damaged.pop(rid, None)
            except (StoreError, KeyError, OSError) as exc:
                p.rename(p.with_name(p.name + ".damaged"))  # kept for a post-mortem
                what = f" ({exc})" if isinstance(exc, DamagedRun) else ""
                _warn(p, f"unreadable journal run set aside{what}")

    def statuses(self) -> dict[str, str]:
        """run_id -> status of every readable run in the store or its journal (a damaged
        run is not listed: a sweep runs it again)."""
        return dict(self._statuses)

    def write(self, result, scene_json: str, config_json: str, scene_meta: dict,
              warnings: Sequence[str] | None = None) -> None:
        """Journal one run durably (replacing a stored failed run of the same id).

        ``warnings``: the run's warnings as stored (the driver: the scene's, then the
        run's); None stores ``result.warnings``.
        """
        journal_dir(self.target).mkdir(exist_ok=True)  # before the build, as it always was
        self.write_image(journal_image(result, scene_json, config_json, scene_meta, warnings))

    def write_image(self, journal: JournalImage) -> None:
        """Journal one run durably from its journal file's bytes (``journal_image``, which a
        pool worker builds for the driver: the driver only writes them)."""
        d = journal_dir(self.target)
        d.mkdir(exist_ok=True)
        dest = d / f"{journal.run_id}.h5"
        output_files.write_bytes(dest, journal.image,
                                 d / f".tmp-{journal.run_id}-{os.getpid()}.h5")
        # what the commit would read back from the file, while the file is the one written
        self._journaled[journal.run_id] = (_identity_of(dest), journal.stored)
        self._statuses[journal.run_id] = journal.status
        self._damaged.pop(journal.run_id, None)
        self.commit()

    # --- commit -------------------------------------------------------------------------

    def commit(self, force: bool = False, create: bool = True, final: bool = False) -> int:
        """Move the journal runs into a new shard; returns how many. The index is rewritten
        when the shards outside it hold as many runs as it does, and when ``final``.

        ``create``: with nothing to commit, create a new store file when there is none.
        """
        now = time.monotonic()
        if not force and now - self._last_commit < max(self.commit_interval,
                                                       10 * self._commit_cost):
            return 0
        files = _journal_files(self.target)
        if not files:
            if (create and not self.target.exists()) or \
                    (final and self._index_stale and not self._legacy):
                self._rewrite_index()
            return 0
        import h5py

        start = time.monotonic()
        if self._legacy:
            self._migrate()
        if self._relocated:  # a copy of STORE alone: name the original's shards absolutely
            self._rewrite_index()  # before a shard of its own makes the names ambiguous
        items: list[ShardItem] = []
        for rid, p in list(files.items()):
            identity, attrs = self._journaled.pop(rid, (None, None))
            if attrs is None or identity is None or identity != _identity_of(p):
                with h5py.File(p, "r") as j:  # not journaled by this writer, or changed since
                    attrs = _group_attrs(j["run"])
            why = attrs_problem(rid, attrs)
            if why:  # changed on disk since journaled: not committed, the run is not done
                del files[rid]
                p.rename(p.with_name(p.name + ".damaged"))
                _warn(p, f"unreadable journal run set aside ({why})")
                self._statuses.pop(rid, None)
                continue
            items.append((rid, p, "run", attrs))
        if not items:
            return 0
        d = shards_dir(self.target)
        d.mkdir(exist_ok=True)
        for batch in _shard_batches(items):  # each shard is built in memory: bounded
            _write_shard(d / _shard_name(self._next_seq), batch)
            self._next_seq += 1
            for _, p, _, _ in batch:
                p.unlink(missing_ok=True)
            self._outside_rows += len(batch)
            self._index_stale = True
        with contextlib.suppress(OSError):
            journal_dir(self.target).rmdir()  # only when empty
        if final or not self.target.exists() or self._outside_rows >= self._indexed_rows:
            self._rewrite_index()
        self._last_commit = time.monotonic()
        self._commit_cost = self._last_commit - start
        return len(files)

    def _rewrite_index(self, use_index: bool = True) -> None:
        """STORE anew from the index and the shards outside it (records only: no run data)."""
        cat = _read_catalog(self.target, self.path, use_index=use_index)
        entries = {rid: e for rid, e in cat.entries.items() if rid not in self._damaged}
        # a shard with a damaged run stays unvouched for: readers read its runs themselves
        hurt = {cat.entries[rid].shard for rid in self._damaged if rid in cat.entries}
        stamps = {shard: None if shard in hurt else _stamp_of(p)
                  for shard, p in cat.files.items()}
        _write_index(self.target, entries, stamps, self._created)
        self._indexed_rows, self._outside_rows = len(entries), 0
        self._index_stale = self._relocated = False

    def _migrate(self) -> None:
        """A layout-1 STORE becomes shard 0 (a hard link: no copy), then a layout-2 index
        replaces STORE. Killed halfway, STORE is still the layout-1 file: redone."""
        d = shards_dir(self.target)
        d.mkdir(exist_ok=True)
        for p in d.iterdir():
            p.unlink()  # an earlier migration's, never indexed
        first = d / _shard_name(0)
        try:
            os.link(self.target, first)
        except OSError:  # a file system without hard links
            with _atomic(first, d / f".tmp-{first.name}-{os.getpid()}") as tmp:
                shutil.copyfile(self.target, tmp)
        _fsync_dir(d)
        self._rewrite_index(use_index=False)
        self._legacy = False
        self._next_seq = 1  # the folder holds shard 0 only


def _check_shard(p: Path, run_ids: Sequence[str]) -> dict[str, str]:
    """run_id -> why, of the runs of shard ``p`` that do not read in full."""
    import h5py

    try:
        f = h5py.File(p, "r")
    except Exception as exc:  # noqa: BLE001
        return {rid: f"shard {p.name}: {_why(exc)}" for rid in run_ids}
    out = {}
    with f:
        for rid in run_ids:
            try:
                _check_group(f["runs"][rid], rid)
            except Exception as exc:  # noqa: BLE001
                out[rid] = f"shard {p.name}: {_failure(exc)}"
    return out



# --- check and salvage ---------------------------------------------------------------------


@dataclass
class CheckReport:
    path: Path
    readable_file: bool  # the index (or a layout-1 file) opens
    file_error: str
    layout_error: str
    ok: list[str]
    failed: dict[str, str]  # run_id -> error
    damaged: dict[str, str]  # run_id -> what could not be read
    journal: list[str]  # runs finished but not yet committed
    problems: list[str] = field(default_factory=list)  # what of the store cannot be read
    outside: list[str] = field(default_factory=list)  # shards committed, not yet indexed
    copies: dict[str, str] = field(default_factory=dict)  # run_id -> its copies that fail
    unverified: list[str] = field(default_factory=list)  # readable runs without digests

    @property
    def interrupted(self) -> bool:
        """A sweep stopped before its last commit: its journal, or shards not yet in the
        index, explain the state (the same sweep again resumes it)."""
        return bool(self.journal or self.outside)

    @property
    def intact(self) -> bool:
        return not (self.layout_error or self.file_error or self.damaged or self.problems
                    or self.copies) and (self.readable_file or self.interrupted)


def _failure(exc: BaseException) -> str:
    return str(exc) if isinstance(exc, DamagedRun) else _why(exc)


def _check_data(g) -> bool:
    """Open a run group (its object header) and read every dataset in full (HDF5 checks
    each chunk's Fletcher-32 checksum); whether every dataset has one."""
    covered = True
    for k in g:
        d = g[k]
        try:
            np.asarray(d[()])
        except OSError as exc:
            raise DamagedRun(f"its history {k!r} cannot be read ({_why(exc)})") from None
        covered = covered and (d.fletcher32 or d.size == 0 or d.ndim == 0)
    return covered


def _check_group(g, run_id: str) -> bool:
    """Read every attribute and dataset of a run group (the attributes checked:
    ``attrs_problem``); raises if anything is unreadable or does not match. Whether the run
    is verified: a digest and a checksum on every array."""
    attrs = _group_attrs(g)
    why = attrs_problem(run_id, attrs)
    if why:
        raise DamagedRun(why)
    covered = _check_data(g)
    why = probe_table_problem(attrs, g[probes.PROBE_TABLE][()] if probes.PROBE_TABLE in g
                              else None)
    if why:
        raise DamagedRun(why)
    return covered and "digest" in attrs


def _check_tables(file: Path, where: str) -> tuple[dict[str, str], str]:
    """run_id -> why of the rows and records of a file's tables that do not match their
    digests; a one-line problem when the tables cannot be read."""
    import h5py

    try:
        with h5py.File(file, "r") as f:
            if "records" not in f:
                return {}, ""  # a layout-1 file as shard 0: its runs' attributes only
            _, bad, _ = _read_records(f)
    except Exception as exc:  # noqa: BLE001
        return {}, f"{where}: its /summary and /records cannot be read ({_why(exc)})"
    return {rid: f"{where}: {why}" for rid, why in bad.items()}, ""


def check_store(path: str | Path) -> CheckReport:
    """Open a store defensively, and say which runs can be read in full: every run's
    attributes and arrays, and every copy of its values (the index's and its shard's
    /summary row and record) against their digests."""
    import h5py

    p = Path(path)
    target = p.resolve()
    rep = CheckReport(p, False, "", "", [], {}, {}, [])
    if not target.exists() and not journal_dir(target).is_dir() and not _shard_files(target):
        raise StoreError(f"{p}: store not found")
    if target.is_file():  # a CSV or a config: nothing to check or salvage (one line, exit 2)
        _refuse_a_text_file(target, p)
    try:
        cat = _read_catalog(target, p)
    except LayoutError as exc:
        rep.readable_file, rep.layout_error = True, str(exc)
        cat = Catalog()
    except StoreError as exc:
        rep.file_error = str(exc).split("; see what")[0].split(": ", 1)[-1]
        cat = Catalog()
    rep.readable_file = rep.readable_file or cat.index_readable
    if cat.index_error:
        rep.file_error = cat.index_error
    rep.problems = [line for line in cat.problems if not line.startswith("the index cannot")]
    rep.outside = list(cat.outside)
    rep.damaged = dict(cat.damaged)
    rep.copies = dict(cat.copies)
    for shard, file in sorted(cat.files.items()):  # the tables the catalog did not read
        bad, problem = _check_tables(file, f"shard {Path(shard).name}")
        if problem and not any(line.startswith(f"shard {Path(shard).name}")
                               for line in rep.problems):
            rep.problems.append(problem)
        for rid, why in bad.items():
            if why not in rep.copies.get(rid, ""):
                rep.copies[rid] = "; ".join(filter(None, (rep.copies.get(rid), why)))
    by_file: dict[Path, list[str]] = {}
    for rid, e in cat.entries.items():
        by_file.setdefault(e.file, []).append(rid)
    for file, ids in by_file.items():
        try:
            f = h5py.File(file, "r")
        except Exception as exc:  # noqa: BLE001 - any damage is reported, not raised
            rep.damaged |= {rid: _why(exc) for rid in ids}
            continue
        with f:
            for rid in sorted(ids):
                attrs = cat.entries[rid].attrs
                try:
                    verified = _check_group(f["runs"][rid], rid)
                except Exception as exc:  # noqa: BLE001
                    rep.damaged[rid] = _failure(exc)
                    continue
                if not verified:
                    rep.unverified.append(rid)
                (rep.ok.append(rid) if attrs["status"] == "ok"
                 else rep.failed.__setitem__(rid, str(attrs.get("error", ""))))
    for rid, jp in _journal_files(target).items():
        try:
            with h5py.File(jp, "r") as j:
                verified = _check_group(j["run"], rid)
                status = _attr(j["run"].attrs["status"])
                error = _attr(j["run"].attrs.get("error", ""))
        except Exception as exc:  # noqa: BLE001
            rep.damaged.setdefault(rid, f"journal: {_failure(exc)}")
            continue
        rep.journal.append(rid)
        rep.damaged.pop(rid, None)
        rep.failed.pop(rid, None)
        if rid in rep.ok:
            rep.ok.remove(rid)
        if rid in rep.unverified:
            rep.unverified.remove(rid)
        if not verified:
            rep.unverified.append(rid)
        (rep.ok.append(rid) if status == "ok" else rep.failed.__setitem__(rid, error))
    rep.ok.sort()
    rep.unverified.sort()
    return rep


SIGNATURE = b"\x89HDF\r\n\x1a\n"


def recorded_end(path: Path) -> int | None:
    """The end-of-file address the HDF5 superblock records (None: no superblock found)."""
    with open(path, "rb") as fh:
        head = fh.read(4096)
    for base in (0, 512, 1024, 2048):  # where HDF5 may place the superblock
        if head[base:base + 8] != SIGNATURE or len(head) < base + 16:
            continue
        version = head[base + 8]
        size = head[base + 13] if version < 2 else head[base + 9]
        at = {0: 24, 1: 28}.get(version, 12)  # the base address's offset in the superblock
        base_addr = int.from_bytes(head[base + at:base + at + size], "little")
        eof = int.from_bytes(head[base + at + 2 * size:base + at + 3 * size], "little")
        return base_addr + eof
    return None


@contextlib.contextmanager
def _readable_copy(path: Path, scratch: Path) -> Iterator[Path | None]:
    """``path`` itself when h5py opens it; else, for a file shorter than its superblock
    records, a copy padded with zeros to that length (in ``scratch``) when that opens;
    else None."""
    import h5py

    def opens(p: Path) -> bool:
        try:
            h5py.File(p, "r").close()
        except Exception:  # noqa: BLE001
            return False
        return True

    if opens(path):
        yield path
        return
    end = recorded_end(path) if path.is_file() else None
    if end is None or end <= path.stat().st_size:
        yield None
        return
    padded = scratch / f".pad-{os.getpid()}-{path.name}"
    try:
        shutil.copyfile(path, padded)
        os.truncate(padded, end)
        yield padded if opens(padded) else None
    finally:
        padded.unlink(missing_ok=True)


def _intact_runs(file: Path, inner: str | None = None) -> dict[str, dict]:
    """run_id -> attributes of every run of ``file`` that reads in full (``inner``: the one
    group of a journal file, named by the file)."""
    import h5py

    out = {}
    try:
        f = h5py.File(file, "r")
    except Exception:  # noqa: BLE001
        return out
    with f:
        if inner is not None:
            with contextlib.suppress(Exception):
                _check_group(f[inner], file.name[:-3])
                out[file.name[:-3]] = _group_attrs(f[inner])
            return out
        try:
            names = [k for k in f["runs"] if not k.startswith(PARTIAL)]
        except Exception:  # noqa: BLE001
            return out
        for rid in names:
            with contextlib.suppress(Exception):
                if isinstance(f["runs"].get(rid, getlink=True), h5py.ExternalLink):
                    continue  # an index's link: the shard itself is read
                g = f["runs"][rid]
                _check_group(g, rid)
                out[rid] = _group_attrs(g)
    return out


def salvage(path: str | Path, new: str | Path) -> int:
    """Copy every run of ``path`` that reads in full into a new store ``new``: from the file
    itself (padded to its recorded length when truncated), its shards (each padded alike)
    and its journal, the newest intact copy of each run. Returns how many."""
    src, dst = Path(path), Path(new)
    target, dst_target = src.resolve(), dst.resolve()
    if dst.exists() or shards_dir(dst_target).exists():
        raise StoreError(f"{dst}: already exists; salvage writes a new store only")
    if dst_target == target:
        raise StoreError(f"{dst}: salvage needs a new file, not the damaged store itself")
    if not target.exists() and not journal_dir(target).is_dir() and not _shard_files(target):
        raise StoreError(f"{src}: store not found")
    dst_target.parent.mkdir(parents=True, exist_ok=True)
    scratch = dst_target.parent
    found: dict[str, ShardItem] = {}  # oldest first, newer copies replace older ones
    with contextlib.ExitStack() as stack:
        sources = [target] if target.is_file() else []
        sources += list(_shard_files(target).values())
        for file in sources:
            readable = stack.enter_context(_readable_copy(file, scratch))
            if readable is not None:
                for rid, attrs in _intact_runs(readable).items():
                    found[rid] = (rid, readable, f"runs/{rid}", attrs)
        for rid, p in _journal_files(target).items():
            for rid_, attrs in _intact_runs(p, "run").items():
                found[rid_] = (rid, p, "run", attrs)
        items = [found[rid] for rid in sorted(found)]
        sizes = _stored_sizes(items)
        d = shards_dir(dst_target)
        d.mkdir()
        entries: dict[str, Entry] = {}
        stamps: dict[str, list[int] | None] = {}
        try:  # a full disk, Ctrl-C: no partial new store is left
            for seq, batch in enumerate(_shard_batches(items, lambda i: sizes[i[0]])):
                key = _shard_name(seq)  # each shard built in memory: bounded (SHARD_BYTES)
                _write_shard(d / key, batch)
                stamps[key] = _stamp_of(d / key)
                entries |= {rid: Entry(d / key, attrs, key) for rid, _, _, attrs in batch}
            _write_index(dst_target, entries, stamps, None, {"salvaged_from": str(src)})
        except BaseException:
            shutil.rmtree(d, ignore_errors=True)
            raise
    return len(items)


def _stored_sizes(items: Sequence[ShardItem]) -> dict[str, int]:
    """run_id -> the bytes its datasets take in the file it is copied from."""
    import h5py

    by_file: dict[Path, list[tuple[str, str]]] = {}
    for rid, path, inner, _ in items:
        by_file.setdefault(path, []).append((rid, inner))
    sizes: dict[str, int] = {}
    for path, runs in by_file.items():
        with h5py.File(path, "r") as f:
            for rid, inner in runs:
                g = f[inner]
                sizes[rid] = sum(d.id.get_storage_size() for d in g.values()
                                 if isinstance(d, h5py.Dataset))
    return sizes


# --- pack: one self-contained file --------------------------------------------------------


@dataclass
class Packed:
    """What ``pack`` wrote: the runs (ok and failed) in the file, and what it left out."""

    path: Path
    runs: dict[str, str]  # run_id -> status, of every run in the file
    left_out: dict[str, str]  # run_id -> why it cannot be read (a damaged run)
    problems: list[str]  # one line per kind of damage (as ``Store.problems``)


class _Changed(Exception):
    """The source changed under a pack (a commit took a journal run, a migration replaced a
    layout-1 file): the snapshot is taken again."""


@dataclass
class _Snapshot:
    items: list[ShardItem]  # the newest copy of each readable run, grouped by file
    damaged: dict[str, str]
    problems: list[str]
    root: dict  # the source's root attributes (its index's, or a layout-1 file's)
    legacy: list[int] | None  # a layout-1 source's stamp: unchanged until the copy ends


def _snapshot(target: Path, name: Path) -> _Snapshot:
    """The runs of the store at ``target`` as of one catalog read, each checked in full as
    ``check_store`` does. The journal is listed just before the catalog is read, so a run
    committed in between is in the catalog too; a run is taken from its journal file while
    that file exists (the newest copy: a failed run retried). The journal's runs come first
    in the items, so that the copy reads them soon after the listing."""
    import h5py

    journal = _journal_files(target)
    cat = _read_catalog(target, name)
    legacy = _stamp_of(target) if cat.version == 1 else None
    found: dict[str, ShardItem] = {}
    damaged: dict[str, str] = {}
    for rid, p in journal.items():
        try:
            with h5py.File(p, "r") as j:
                _check_group(j["run"], rid)
                found[rid] = (rid, p, "run", _group_attrs(j["run"]))
        except FileNotFoundError:
            if rid not in cat.entries and rid not in cat.damaged:
                raise _Changed from None  # committed after the catalog was read
        except Exception as exc:  # noqa: BLE001
            damaged[rid] = f"journal: {_failure(exc)}"
    damaged = {rid: why for rid, why in damaged.items() if rid not in cat.entries}
    damaged |= {rid: why for rid, why in cat.damaged.items() if rid not in found}
    by_file: dict[Path, list[str]] = {}
    for rid, e in cat.entries.items():
        if rid not in found:
            by_file.setdefault(e.file, []).append(rid)
    for file, ids in by_file.items():
        try:
            f = h5py.File(file, "r")
        except Exception as exc:  # noqa: BLE001 - its runs are left out, and named
            damaged |= {rid: _why(exc) for rid in ids}
            continue
        with f:
            if cat.version == 1 and int(f.attrs.get("layout_version", 0)) != 1:
                raise _Changed  # migrated since the catalog was read
            for rid in sorted(ids):
                attrs = cat.entries[rid].attrs  # the records: every attribute
                try:
                    _check_group(f["runs"][rid], rid)  # the copied group's own attributes
                except Exception as exc:  # noqa: BLE001
                    damaged[rid] = _failure(exc)
                    continue
                found[rid] = (rid, file, f"runs/{rid}", attrs)
    hurt = {rid: why for rid, why in damaged.items() if rid not in cat.explained}
    problems = cat.problems + _damage_lines(name, hurt)
    return _Snapshot(list(found.values()), damaged, problems, cat.root, legacy)


def pack(path: str | Path, out: str | Path, attempts: int = 10) -> Packed:
    """Write every readable run of the store at ``path`` into one new, self-contained HDF5
    file ``out``: a layout-1 store (every run's group in the file, no external link) that
    also holds a shard's tables (/summary, /records, /configs). It reads without its source;
    a sweep into it resumes it (its first commit migrates it, docs/store.md).

    A consistent snapshot while a sweep writes the source: the runs of one catalog read
    (and of the journal listed just before it), each checked in full, copied by the shard
    writer; when the source changes under the copy (a commit took a journal file, a
    layout-1 source was migrated), the snapshot is taken again, at most ``attempts`` times.
    Damaged runs are left out, and returned. Built in memory (twice the file's size while
    its image is taken: output_files.hdf5_file), written under a temporary name and
    renamed: ``out`` appears whole or not at all, and a full disk is one OSError."""
    src, dst = Path(path), Path(out)
    target, dst_target = src.resolve(), dst.resolve()
    for taken in (dst, shards_dir(dst), journal_dir(dst)):
        if taken.exists() or taken.is_symlink():
            raise StoreError(f"{dst}: {taken} already exists; pack writes a new file only")
    if not (target.is_file() or _journal_files(target) or _shard_files(target)):
        raise StoreError(f"{src}: store not found")
    dst_target.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst_target.with_name(f".{dst_target.name}.pack-{os.getpid()}")
    for _ in range(attempts):
        try:
            snap = _snapshot(target, src)
            with _atomic(dst_target, tmp):
                root = {"layout": LAYOUT, "layout_version": 1,  # one file holding every run
                        "packed_from": str(src),
                        "packed_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
                if snap.root.get("created"):
                    root["created"] = snap.root["created"]
                try:  # built in memory (a full disk is an OSError), renamed to tmp
                    _write_shard(tmp, snap.items, root)
                except FileNotFoundError:
                    if all(p.exists() for _, p, _, _ in snap.items):
                        raise
                    raise _Changed from None  # a journal file committed during the copy
                if snap.legacy is not None and _stamp_of(target) != snap.legacy:
                    raise _Changed
        except _Changed:
            continue
        runs = {rid: str(attrs.get("status", "")) for rid, _, _, attrs in snap.items}
        return Packed(dst, dict(sorted(runs.items())), snap.damaged, snap.problems)
    raise StoreError(f"{src}: changed under each of {attempts} attempts to pack it (a sweep "
                     "committing faster than the copy); pack it when the sweep has ended")
