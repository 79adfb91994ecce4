"""A history's chunks filtered in Python (granchain.filtered_chunks) are the chunks HDF5's
own shuffle, deflate and Fletcher-32 pipeline stores: with zlib's deflate byte for byte,
with ISA-L's read back bit for bit by any HDF5 reader, which checks their checksums."""

from __future__ import annotations

import io
import zlib

import h5py
import numpy as np
import pytest

from granchain import filtered_chunks
from granchain.filtered_chunks import _fletcher32_loop, fletcher32, write_chunks

PIPELINE = {"chunks": True, "fletcher32": True, "compression": "gzip",
            "compression_opts": 1, "shuffle": True}


def _hdf5_checksum(data: np.ndarray) -> int:
    """The Fletcher-32 sum HDF5's own filter appends to a one-chunk uint8 dataset."""
    f = h5py.File(io.BytesIO(), "w")
    d = f.create_dataset("x", data=data, chunks=data.shape, fletcher32=True)
    _, stored = d.id.read_direct_chunk((0,))
    assert stored[:-4] == data.tobytes()
    return int.from_bytes(stored[-4:], "little")


def _payloads(rng) -> list[np.ndarray]:
    """Bytes of every length class the sum treats apart (odd, around its 360-word blocks),
    random, all 0xFF (the one whose second sum can wrap past 2^32: the loop's case), near
    0xFF, all zero, and a deflate stream's."""
    out = []
    for n in (1, 2, 3, 719, 720, 721, 1441, 9000, 20001):
        out += [rng.integers(0, 256, n, dtype=np.uint8), np.full(n, 0xFF, np.uint8),
                rng.integers(0xF0, 0x100, n, dtype=np.uint8), np.zeros(n, np.uint8)]
    stream = zlib.compress(rng.standard_normal(2000).tobytes(), 1)
    out.append(np.frombuffer(stream, np.uint8))
    return out


def test_the_checksum_is_hdf5s_fletcher32():
    """fletcher32 (closed form, or the step-by-step loop where a block could wrap) is the
    sum HDF5's filter stores, for every payload; the closed form and the loop agree."""
    payloads = _payloads(np.random.default_rng(7))
    assert [fletcher32(p.tobytes()) for p in payloads] == [_hdf5_checksum(p) for p in payloads]
    assert [fletcher32(p.tobytes()) for p in payloads] == [
        _fletcher32_loop(p.tobytes()) for p in payloads]


@pytest.mark.parametrize("shape, chunks", [((2008,), 2), ((1466,), 1), ((2008, 22), 32),
                                           ((3000, 7), 16)])
def test_chunks_filtered_with_zlib_are_hdf5s_own_byte_for_byte(shape, chunks):
    """Written chunk by chunk with zlib's deflate, a history's stored chunks (edge chunks
    padded: 22 columns in chunks of 6) are those HDF5's pipeline writes of the same
    dataset, byte for byte."""
    a = np.random.default_rng(3).standard_normal(shape).cumsum(axis=0)
    f = h5py.File(io.BytesIO(), "w")
    ref = f.create_dataset("ref", data=a, **PIPELINE)
    mine = f.create_dataset("mine", shape=a.shape, dtype=a.dtype, **PIPELINE)
    write_chunks(mine.id, a, mine.chunks, 1, zlib.compress)
    assert ref.id.get_num_chunks() == mine.id.get_num_chunks() == chunks
    for i in range(chunks):
        offset = ref.id.get_chunk_info(i).chunk_offset
        assert mine.id.read_direct_chunk(offset) == ref.id.read_direct_chunk(offset)


@pytest.mark.parametrize("dtype", [">f8", "<i4", "u1", "?"])
def test_chunks_of_other_types_filtered_with_zlib_are_hdf5s_own_byte_for_byte(dtype):
    """The same for big-endian floats, 4-byte ints, bytes and booleans (a 1-byte element's
    shuffle leaves its bytes as they are), an edge chunk padded."""
    rng = np.random.default_rng(11)
    a = (rng.standard_normal((20001, 3)) * 50).astype(dtype)
    f = h5py.File(io.BytesIO(), "w")
    ref = f.create_dataset("ref", data=a, **PIPELINE)
    mine = f.create_dataset("mine", shape=a.shape, dtype=a.dtype, **PIPELINE)
    write_chunks(mine.id, a, mine.chunks, 1, zlib.compress)
    assert ref.dtype == mine.dtype == a.dtype and ref.id.get_num_chunks() > 1
    for i in range(ref.id.get_num_chunks()):
        offset = ref.id.get_chunk_info(i).chunk_offset
        assert mine.id.read_direct_chunk(offset) == ref.id.read_direct_chunk(offset)
    assert np.array_equal(mine[()], a)


def test_without_isal_the_deflate_is_zlibs(monkeypatch):
    """A platform without python-isal's wheel: every level is zlib's own stream."""
    monkeypatch.setattr(filtered_chunks, "_isal_compress", None)
    data = np.random.default_rng(4).standard_normal(3000).cumsum().tobytes()
    assert all(filtered_chunks.deflate(data, level) == zlib.compress(data, level)
               for level in range(10))


def test_chunks_deflated_by_isal_read_back_bit_for_bit_and_are_checked():
    """The default deflate (ISA-L's where installed) gives chunks h5py inflates to the
    history bit for bit (int and float, 1-D and 2-D); HDF5 checks their sums: one stored
    byte changed, the read fails."""
    rng = np.random.default_rng(5)
    f = h5py.File(io.BytesIO(), "w")
    for name, a in {"f": rng.standard_normal((2008, 22)), "i": rng.integers(-9, 9, 5000)}.items():
        d = f.create_dataset(name, shape=a.shape, dtype=a.dtype, **PIPELINE)
        write_chunks(d.id, a, d.chunks, 1)
        assert np.array_equal(d[()], a) and d.dtype == a.dtype
    d = f["f"]
    offset = d.id.get_chunk_info(0).chunk_offset
    _, stored = d.id.read_direct_chunk(offset)
    garbled = bytearray(stored)
    garbled[len(garbled) // 2] ^= 0x01
    d.id.write_direct_chunk(offset, bytes(garbled))
    with pytest.raises(OSError):
        d[()]


def test_the_deflate_is_isal_at_its_levels_and_zlib_at_the_others():
    """The lock installs python-isal: HISTORY_DEFLATE's level 1 is ISA-L's stream (it
    inflates to the data with zlib); levels ISA-L lacks (0: stored; 4-9) are zlib's own."""
    from isal import isal_zlib

    from granchain.store import HISTORY_DEFLATE

    data = np.random.default_rng(2).standard_normal(4000).cumsum().tobytes()
    assert HISTORY_DEFLATE in filtered_chunks.ISAL_LEVELS
    for level in range(10):
        stream = filtered_chunks.deflate(data, level)
        assert zlib.decompress(stream) == data
        expected = (isal_zlib.compress(data, level) if level in filtered_chunks.ISAL_LEVELS
                    else zlib.compress(data, level))
        assert stream == expected, level
