"""Compare the histories of two stores run for run, pairing runs by their scene.

    python benchmarks/compare_stores.py OLD.h5 NEW.h5 [--keys offset_m,striker_mass_kg,replica]

Run ids may differ between the two (a change of the id's canonical form), so runs are paired
by the scene attributes named in ``--keys`` (default: offset, striker mass and replica, which
identify a run of the paper's matrix). Every dataset of a pair is compared bit for bit; the
script prints one line per pair that differs, then a count, and exits 1 if any pair differs,
a run is unpaired, or a status differs. Reads the files with plain h5py.
"""

from __future__ import annotations

import argparse
import sys

import h5py
import numpy as np

DEFAULT_KEYS = ("offset_m", "striker_mass_kg", "replica")


def _named(keys: tuple[str, ...], values: tuple) -> dict:
    return dict(zip(keys, values, strict=True))


def _runs(path: str, keys: tuple[str, ...]) -> dict[tuple, h5py.Group]:
    f = h5py.File(path, "r")
    out = {}
    for g in f["runs"].values():
        key = tuple(float(g.attrs.get(k, 0)) for k in keys)
        if key in out:
            raise SystemExit(f"{path}: two runs share the scene {_named(keys, key)}; "
                             "pass --keys that tell them apart")
        out[key] = g
    return out


def compare(old: str, new: str, keys: tuple[str, ...] = DEFAULT_KEYS) -> list[str]:
    """Lines describing every difference (empty: bit-identical histories and statuses)."""
    a, b = _runs(old, keys), _runs(new, keys)
    problems = [f"only in {old}: {_named(keys, k)}" for k in sorted(a.keys() - b.keys())]
    problems += [f"only in {new}: {_named(keys, k)}" for k in sorted(b.keys() - a.keys())]
    for k in sorted(a.keys() & b.keys()):
        ga, gb = a[k], b[k]
        where = ", ".join(f"{n}={v:g}" for n, v in zip(keys, k, strict=True))
        if ga.attrs["status"] != gb.attrs["status"]:
            problems.append(f"{where}: status {ga.attrs['status']} -> {gb.attrs['status']}")
            continue
        names = set(ga) | set(gb)
        for name in sorted(names):
            if name not in ga or name not in gb:
                problems.append(f"{where}: dataset {name} only on one side")
                continue
            x, y = ga[name][()], gb[name][()]
            if x.shape != y.shape:
                problems.append(f"{where}: {name} shape {x.shape} -> {y.shape}")
            elif not np.array_equal(x, y, equal_nan=True):
                scale = float(np.nanmax(np.abs(x))) or 1.0
                diff = float(np.nanmax(np.abs(x - y))) / scale
                problems.append(f"{where}: {name} differs by {diff:.3g} of its largest value")
    return problems


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("old")
    p.add_argument("new")
    p.add_argument("--keys", default=",".join(DEFAULT_KEYS))
    args = p.parse_args(argv)
    keys = tuple(args.keys.split(","))
    problems = compare(args.old, args.new, keys)
    for line in problems:
        print(line)
    n = len(_runs(args.old, keys))
    print(f"{n} runs in {args.old}: "
          + ("bit-identical histories" if not problems else f"{len(problems)} differences"))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
