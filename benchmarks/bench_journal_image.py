"""A run's journal image with its chunks filtered by granchain (ISA-L's deflate) against the
same image with HDF5's own filter pipeline (zlib), alternated in one process (issue 25
item 4).

The first run of each level of configs/paper.yaml (chain1d and dem-fe; computed once,
kept in ``--cache``) is journaled ``--images`` times by each way in turn
(``store.journal_image``, the bytes a pool worker builds): "pipeline" is the store as it was
before granchain filtered the chunks (each history's dataset made with its data through
h5py, from the creation list, type and space of the first one of its shape: HDF5 shuffles,
deflates and checksums), "filtered" the store's own ``_create_history``. Prints each way's
median CPU time, their ratio and the image's bytes. docs/performance.md, "The histories'
deflate by ISA-L".

    .venv/bin/python benchmarks/bench_journal_image.py --images 40
"""

from __future__ import annotations

import argparse
import os
import pickle
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from granchain import store, sweep  # noqa: E402
from granchain.config import load_config  # noqa: E402
from granchain.models.base import select_level  # noqa: E402

_MADE: dict = {}


def pipeline_history(g, name: str, arr: np.ndarray, options: dict):
    """A history's dataset as the store made it before it filtered the chunks itself: the
    data written through HDF5's filters, the creation list, type and space kept per shape."""
    import h5py
    from h5py import h5d, h5s

    key = (arr.shape, arr.dtype.str, tuple(sorted(options.items())))
    made = _MADE.get(key)
    if made is None:
        d = g.create_dataset(name, data=arr, **options)
        _MADE[key] = (d.id.get_create_plist(), d.id.get_type(), d.id.get_space())
        return d
    dcpl, file_type, space = made
    dsid = h5d.create(g.id, name.encode(), file_type, space, dcpl=dcpl)
    dsid.write(h5s.ALL, h5s.ALL, np.ascontiguousarray(arr))
    return h5py.Dataset(dsid)


def runs(cache: Path) -> dict:
    """The first run of each level of configs/paper.yaml: (scene, result, config JSON)."""
    if cache.exists():
        return pickle.loads(cache.read_bytes())
    config = load_config(ROOT / "configs" / "paper.yaml")
    out: dict = {}
    for scene in config.scenes:
        out.setdefault(select_level(scene), (scene, sweep.execute(scene),
                                             sweep.config_text(config)))
    cache.write_bytes(pickle.dumps(out))
    return out


def measure(images: int, cache: Path) -> list[str]:
    filtered = store._create_history
    lines = []
    for level, (scene, result, config_json) in runs(cache).items():
        fields = sweep.journal_fields(scene, result, config_json)
        cpu: dict[str, list[float]] = {"pipeline": [], "filtered": []}
        size = {}
        try:
            for i in range(images + 2):  # the first two warm up, untimed
                ways = (("pipeline", pipeline_history), ("filtered", filtered))
                for way, history in ways if i % 2 else ways[::-1]:
                    store._create_history = history
                    start = time.process_time()
                    image = store.journal_image(result, *fields)
                    if i >= 2:
                        cpu[way].append(time.process_time() - start)
                    size[way] = len(image.image)
        finally:
            store._create_history = filtered
        old, new = (statistics.median(cpu[w]) for w in ("pipeline", "filtered"))
        lines.append(f"{level:8s} pipeline {1e3 * old:6.2f} ms  filtered {1e3 * new:6.2f} ms "
                     f" ratio {new / old:.3f}  bytes {size['pipeline']} -> {size['filtered']} "
                     f"({100 * (size['filtered'] / size['pipeline'] - 1):+.1f} %)")
    return lines


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=40)
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir())
                    / "granchain-bench-journal-image.pkl", help="the computed runs, kept here")
    a = ap.parse_args(argv)
    print("\n".join(measure(a.images, a.cache)))
    print(f"load {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
