"""A chunked dataset's chunks filtered in Python and written as they are stored: byte
shuffle, deflate and Fletcher-32, the pipeline a history's dataset declares (store's
``_array_options``), with ISA-L's deflate in place of zlib's.

Any HDF5 reader decodes the chunks with its own filters (a deflate stream is a deflate
stream, whichever library wrote it; HDF5 checks the Fletcher-32 sum on every read). With
zlib as the deflate every chunk is the one HDF5's own pipeline stores, byte for byte
(tests/test_filtered_chunks.py). ISA-L compresses a dem-fe run's histories at level 1 about
five times faster than zlib to about the same size (docs/performance.md, "The histories'
deflate by ISA-L, the settle's glue, the study's ids").
"""

from __future__ import annotations

import itertools
import zlib
from collections.abc import Callable

import numpy as np

try:  # ISA-L (python-isal): the same zlib streams, several times faster at low levels
    from isal.isal_zlib import compress as _isal_compress
except ImportError:  # a platform without its wheel: zlib's (tests/test_filtered_chunks.py)
    _isal_compress = None

Deflate = Callable[[bytes, int], bytes]
ISAL_LEVELS = (1, 2, 3)  # ISA-L's levels (its 0 is not zlib's 0, stored; it has no 4-9)


def deflate(data: bytes, level: int) -> bytes:
    """``data`` as a zlib stream at ``level``: ISA-L's at its levels where it is installed,
    else zlib's."""
    if _isal_compress is not None and level in ISAL_LEVELS:
        return _isal_compress(data, level)
    return zlib.compress(data, level)


_BLOCK = 360  # 16-bit words summed before HDF5's Fletcher-32 folds its sums
_WEIGHTS = np.arange(_BLOCK, 0, -1, dtype=np.int64)
# A block whose words' weighted sum reaches this may wrap the second sum past 2^32 (its
# sums entering the block at most 2 * 65535 each): such data takes the loop
_WRAP = 2**32 - (_BLOCK + 1) * 2 * 0xFFFF


def _fold(x: int) -> int:
    return (x & 0xFFFF) + (x >> 16)


def _words(data: bytes) -> np.ndarray:
    return np.frombuffer(data, dtype=">u2", count=len(data) // 2).astype(np.int64)


def _fletcher32_loop(data: bytes) -> int:
    """H5_checksum_fletcher32 step by step: the blocks' sums in numpy, their folds in
    Python integers, the second sum wrapping at 2^32 as C's does."""
    words = _words(data)
    s1 = s2 = 0
    for start in range(0, words.size, _BLOCK):
        block = words[start:start + _BLOCK]
        s2 = (s2 + block.size * s1 + int(block @ _WEIGHTS[_BLOCK - block.size:])) & 0xFFFFFFFF
        s1 += int(block.sum())
        s1, s2 = _fold(s1), _fold(s2)
    if len(data) % 2:
        s1 += data[-1] << 8
        s2 = (s2 + s1) & 0xFFFFFFFF
        s1, s2 = _fold(s1), _fold(s2)
    return (_fold(s2) << 16) | _fold(s1)


def _ones_complement(total: int) -> int:
    """What the folds leave of a sum that never wrapped: 0 for 0, else its residue modulo
    65535 in 1..65535 (a fold keeps the residue and never makes a positive sum 0)."""
    return 0 if total == 0 else (total - 1) % 0xFFFF + 1


def fletcher32(data: bytes) -> int:
    """HDF5's Fletcher-32 checksum of ``data`` (H5_checksum_fletcher32): big-endian 16-bit
    words, their running sum and the running sum's sum, each folded to 16 bits; what its
    filter appends, little-endian, to a chunk. In closed form (the two sums' residues)
    unless a block could wrap the second sum (``_WRAP``: words near 0xFFFF throughout),
    then ``_fletcher32_loop``."""
    words = _words(data)
    full = words.size // _BLOCK * _BLOCK
    if full and int((words[:full].reshape(-1, _BLOCK) @ _WEIGHTS).max()) >= _WRAP:
        return _fletcher32_loop(data)
    s1 = int(words.sum())
    s2 = int(words @ np.arange(words.size, 0, -1, dtype=np.int64))
    if len(data) % 2:
        s1 += data[-1] << 8
        s2 += s1
    return (_ones_complement(s2) << 16) | _ones_complement(s1)


def filtered_chunk(block: np.ndarray, level: int, compress: Deflate = deflate) -> bytes:
    """One chunk's stored bytes: its elements' bytes shuffled (byte k of every element
    together), deflated at ``level``, then its Fletcher-32 sum."""
    size = block.dtype.itemsize
    raw = np.ascontiguousarray(block).view(np.uint8).reshape(-1, size).T.tobytes()
    packed = compress(raw, level)
    return packed + fletcher32(packed).to_bytes(4, "little")


def write_chunks(dsid, arr: np.ndarray, chunks: tuple[int, ...], level: int,
                 compress: Deflate = deflate) -> None:
    """Write ``arr`` whole into the new dataset ``dsid`` (an h5py DatasetID of ``arr``'s
    shape and type, chunked as ``chunks``, with the shuffle, deflate and Fletcher-32
    filters) chunk by chunk, each ``filtered_chunk``: an edge chunk padded with zeros, as
    HDF5 fills one."""
    grid = [range(0, n, c) for n, c in zip(arr.shape, chunks, strict=True)]
    for offset in itertools.product(*grid):
        block = arr[tuple(slice(o, o + c) for o, c in zip(offset, chunks, strict=True))]
        if block.shape != chunks:
            padded = np.zeros(chunks, dtype=arr.dtype)
            padded[tuple(slice(0, s) for s in block.shape)] = block
            block = padded
        dsid.write_direct_chunk(offset, filtered_chunk(block, level, compress))
