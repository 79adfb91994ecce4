"""One store against another (``granchain compare STORE OTHER``): scenes matched by their
parameters, the relative difference of every derived quantity, a table and a figure.

Each run's stored scene is flattened into its config keys (report.variants.signature: every
key that enters the run id but the offset, striker mass and replica number), plus the run's
``offset_m``, ``striker_mass_kg``, ``replica`` and ``sample``. A key is *compared* when the
values the two stores hold of it have nothing in common (e.g. contact.alpha_n 0.01 in one,
0.05 in the other); every other key must be equal for two runs to match: the offset, the
striker mass, the replica and sample numbers always, a matrix axis, the drop height ...
Runs of one store left without a partner (or sharing their keys with another run of the
same store) are listed, not dropped.

The relative difference of a quantity is (OTHER − STORE) / |STORE|, NaN where either value
is NaN or STORE's is zero or below the quantity's noise floor (quantities.Quantity). Each
store's energy ratio comes from its own straight/curved pairs (report.summary_table).
docs/compare.md describes the outputs.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from granchain.errors import GranchainError
from granchain.keys import unit_of
from granchain.output_files import named, replaced_folder
from granchain.quantities import QUANTITIES, Quantity
from granchain.report.data import newest_numerics, summary_table
from granchain.report.variants import format_value, grouping_key, signature
from granchain.store import SIGNATURE, Store
from granchain.text_files import special_file

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# Keys every matched pair shares, whatever the stores differ in (run attributes, SI).
ALWAYS_MATCHED = ("offset_m", "striker_mass_kg", "replica", "sample")
# Their columns in the tables (report units, as summary.csv has them).
POINT_COLUMNS = {"offset_m": ("offset_mm", 1e3), "striker_mass_kg": ("striker_mass_g", 1e3),
                 "replica": ("replica", 1), "sample": ("sample", 1)}
ROW_ORDER = ("replica", "sample", "offset_m", "striker_mass_kg")  # of the table's rows
ABSENT = "<absent>"  # the value of a key a run's scene does not have
# The quantities of the printed table (every quantity is in the CSV and the figure).
PRINTED = ("peak_force_N", "impulse_Ns", "energy_J", "energy_ratio", "max_deflection_m",
           "arrival_s")
LIMIT = 6  # values shown per key in a message


class CompareError(GranchainError):
    """Two stores that cannot be compared (nothing matches, a store without runs)."""


def _hashable(value: Any) -> Hashable:
    if isinstance(value, (list, tuple)):
        return tuple(_hashable(v) for v in value)
    if isinstance(value, dict):
        return tuple(sorted((k, _hashable(v)) for k, v in value.items()))
    return value


def run_keys(attrs: dict[str, dict]) -> dict[str, dict[str, Hashable]]:
    """run_id -> {config key: value} of each run: its scene's signature (one parse per
    grouping key: a sweep's runs share one) and the ALWAYS_MATCHED attributes."""
    parsed: dict[str, dict[str, Hashable]] = {}
    out = {}
    for rid, a in attrs.items():
        text = a.get("scene") or ""
        key = grouping_key(text)  # the scene with its offset, mass and replica blanked
        if key not in parsed:
            sig = signature(json.loads(text)) if text else ()
            parsed[key] = {k: _hashable(v) for k, v in sig}
        keys = dict(parsed[key])
        keys["offset_m"] = float(a.get("offset_m", math.nan))
        keys["striker_mass_kg"] = float(a.get("striker_mass_kg", math.nan))
        keys["replica"] = int(a.get("replica", 0) or 0)
        sample = a.get("sample")  # absent before ensembles existed: -1, as outside one
        keys["sample"] = -1 if sample is None else int(sample)
        out[rid] = keys
    return out


def _values(keys: dict[str, dict[str, Hashable]], key: str) -> set:
    return {k.get(key, ABSENT) for k in keys.values()}


def _order(value: Any) -> tuple:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (0, float(value), "")
    return (1, 0.0, str(value))


def _shown(key: str, values: set) -> str:
    """A key's values for a message, in SI with the key's unit ("0.0405, 0.0114 m")."""
    ordered = sorted(values, key=_order)
    unit = "m" if key == "offset_m" else "kg" if key == "striker_mass_kg" else unit_of(key)
    text = ", ".join(format_value(v) for v in ordered[:LIMIT])
    more = f", ... ({len(ordered) - LIMIT} more)" if len(ordered) > LIMIT else ""
    return text + more + (f" {unit}" if unit and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in ordered) else "")


def is_hdf5(path: Path) -> bool:
    """Whether ``path`` starts like an HDF5 file (True when it cannot be read: the store
    says why); a store without its index file (shards only) counts as one. A device or a
    FIFO is not one (and is not opened: reading a FIFO would block)."""
    if special_file(path) is not None:
        return False
    try:
        with open(path, "rb") as fh:
            head = fh.read(2056)
    except OSError:
        return True
    return any(head[at:at + 8] == SIGNATURE for at in (0, 512, 1024, 2048))


@dataclass
class Side:
    """One store of a comparison: its runs' keys and its summary table (report units)."""

    path: Path
    keys: dict[str, dict[str, Hashable]]
    table: pd.DataFrame  # report.summary_table, indexed by run_id
    axes: list[str] = field(default_factory=list)  # matrix axis keys (the runs' ``axes``)

    @classmethod
    def load(cls, path: str | Path) -> Side:
        if not is_hdf5(Path(path)):
            raise CompareError(f"{path}: not a granchain store (not an HDF5 file); compare "
                               "takes a second store, or measured data as a .csv file")
        with Store(path) as store:
            attrs = newest_numerics(store.run_attrs())[0]
            if not attrs:
                raise CompareError(f"{path}: the store holds no runs to compare")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # a ratio without its straight run is NaN
                table = summary_table(store, attrs)
        axes: list[str] = []
        for a in attrs.values():
            value = a.get("axes") or "{}"  # {key: SI value}, as JSON text in the store
            axes += [k for k in (value if isinstance(value, dict) else json.loads(value))
                     if k not in axes]
        return cls(Path(path), run_keys(attrs), table.set_index("run_id", drop=False), axes)


@dataclass
class Comparison:
    """STORE against OTHER: the compared keys, the matched scenes, what is left over."""

    store: Path
    other: Path
    compared: dict[str, tuple[str, str]]  # key -> (its values in STORE, in OTHER), shown
    varying: tuple[str, ...]  # matched keys (not ALWAYS_MATCHED) varying among the pairs
    table: pd.DataFrame  # one row per matched scene (columns: docs/compare.md)
    unmatched: pd.DataFrame  # store, run_id, offset_mm, striker_mass_g, ..., reason
    quantities: tuple[Quantity, ...] = field(default=QUANTITIES)

    def title(self) -> str:
        if not self.compared:
            return f"{self.other.name} against {self.store.name}: the same parameters"
        what = "; ".join(f"{k} = {b} against {a}" for k, (a, b) in self.compared.items())
        return f"{self.other.name} against {self.store.name}: {what}"


def compare_stores(store: str | Path, other: str | Path) -> Comparison:
    """Match the runs of ``other`` to those of ``store`` by their parameters, and give the
    relative difference of every derived quantity of each matched scene."""
    a, b = Side.load(store), Side.load(other)
    every = sorted({k for side in (a, b) for keys in side.keys.values() for k in keys})
    compared = [k for k in every if k not in ALWAYS_MATCHED
                and not (_values(a.keys, k) & _values(b.keys, k))]
    matched_on = [k for k in every if k not in compared]
    groups_a = _groups(a.keys, matched_on)
    groups_b = _groups(b.keys, matched_on)
    pairs, unmatched = [], []
    for point in sorted(set(groups_a) | set(groups_b), key=lambda p: tuple(map(_order, p))):
        ids_a, ids_b = groups_a.get(point, []), groups_b.get(point, [])
        if len(ids_a) == 1 and len(ids_b) == 1:
            pairs.append((ids_a[0], ids_b[0]))
            continue
        for side, ids, there in ((a, ids_a, ids_b), (b, ids_b, ids_a)):
            reason = (f"{len(ids)} runs of this store share these parameters" if len(ids) > 1
                      else f"{len(there)} runs of the other store share its parameters"
                      if there else "no run of the other store has its parameters")
            unmatched += [_unmatched_row(side, rid, reason) for rid in ids]
    if not pairs:
        raise CompareError(_nothing_matches(a, b, compared, matched_on))
    # configured scenes first, then replicas, each by sample, offset and striker mass
    pairs.sort(key=lambda p: tuple(a.keys[p[0]][k] for k in ROW_ORDER))
    unmatched.sort(key=lambda r: (r["store"] != str(a.path), r["replica"], r["sample"],
                                  r["offset_mm"], r["striker_mass_g"]))
    varying = _independent([a.keys[rid] for rid, _ in pairs],
                           [k for k in matched_on if k not in ALWAYS_MATCHED], a.axes)
    return Comparison(
        a.path, b.path,
        {k: (_shown(k, _values(a.keys, k)), _shown(k, _values(b.keys, k))) for k in compared},
        varying, _pair_table(a, b, pairs, compared, varying),
        pd.DataFrame(unmatched, columns=["store", "run_id", "offset_mm", "striker_mass_g",
                                         "replica", "sample", "status", "reason"]))


def _independent(rows: list[dict[str, Hashable]], keys: list[str], axes: list[str]
                 ) -> tuple[str, ...]:
    """The keys that vary among ``rows`` and are not fixed by the offset, the striker mass,
    the replica and sample numbers and the keys kept before them (the matrix axes first): a
    gravity axis is kept, the impact speed it sets is not, nor an ensemble's draws."""
    kept: list[str] = []
    for key in sorted(keys, key=lambda k: (k not in axes, axes.index(k) if k in axes else 0)):
        seen: dict[tuple, set] = {}
        for row in rows:
            point = tuple(row.get(k, ABSENT) for k in (*ALWAYS_MATCHED, *kept))
            seen.setdefault(point, set()).add(row.get(key, ABSENT))
        if any(len(values) > 1 for values in seen.values()):
            kept.append(key)
    return tuple(kept)


def _groups(keys: dict[str, dict[str, Hashable]], on: Sequence[str]) -> dict[tuple, list[str]]:
    out: dict[tuple, list[str]] = {}
    for rid in sorted(keys):
        out.setdefault(tuple(keys[rid].get(k, ABSENT) for k in on), []).append(rid)
    return out


def _unmatched_row(side: Side, rid: str, reason: str) -> dict:
    keys = side.keys[rid]
    return {"store": str(side.path), "run_id": rid, "offset_mm": keys["offset_m"] * 1e3,
            "striker_mass_g": keys["striker_mass_kg"] * 1e3, "replica": keys["replica"],
            "sample": keys["sample"], "status": str(side.table.at[rid, "status"]),
            "reason": reason}


def _nothing_matches(a: Side, b: Side, compared: list[str], matched_on: list[str]) -> str:
    apart = [k for k in matched_on if _values(a.keys, k) != _values(b.keys, k)]
    differ = "; ".join(f"{k}: {_shown(k, _values(a.keys, k))} in {a.path.name}, "
                       f"{_shown(k, _values(b.keys, k))} in {b.path.name}"
                       for k in apart[:4]) or "no key (several runs share each scene)"
    also = f" (compared: {', '.join(compared)})" if compared else ""
    return (f"{a.path} and {b.path}: no scene of one matches a scene of the other{also}; "
            f"the keys that must match differ: {differ}")


def relative_difference(value: np.ndarray, other: np.ndarray, floor: float = 0.0
                        ) -> np.ndarray:
    """(other − value) / |value|; NaN where either is NaN or |value| is 0 or ≤ ``floor``."""
    value, other = np.asarray(value, dtype=float), np.asarray(other, dtype=float)
    base = np.abs(value)
    ok = np.isfinite(value) & np.isfinite(other) & (base > floor) & (base > 0)
    out = np.full(value.shape, math.nan)
    out[ok] = (other[ok] - value[ok]) / base[ok]
    return out


def _pair_table(a: Side, b: Side, pairs: list[tuple[str, str]], compared: list[str],
                varying: tuple[str, ...]) -> pd.DataFrame:
    ids_a, ids_b = [p[0] for p in pairs], [p[1] for p in pairs]
    ta, tb = a.table.loc[ids_a].reset_index(drop=True), b.table.loc[ids_b].reset_index(drop=True)
    columns: dict[str, Any] = {"run_id": ids_a, "run_id_other": ids_b}
    for key, (column, scale) in POINT_COLUMNS.items():
        columns[column] = [a.keys[rid][key] * scale for rid in ids_a]
    for key in varying:
        columns[key] = [a.keys[rid].get(key, ABSENT) for rid in ids_a]
    for key in compared:
        columns[key] = [a.keys[rid].get(key, ABSENT) for rid in ids_a]
        columns[f"{key}_other"] = [b.keys[rid].get(key, ABSENT) for rid in ids_b]
    columns["status"], columns["status_other"] = list(ta["status"]), list(tb["status"])
    for q in QUANTITIES:
        mine, theirs = ta[q.column].to_numpy(float), tb[q.column].to_numpy(float)
        columns[q.column], columns[f"{q.column}_other"] = mine, theirs
        columns[f"{q.column}_rel"] = relative_difference(mine, theirs,
                                                         q.noise_floor * q.column_scale)
    return pd.DataFrame(columns)


# --- outputs --------------------------------------------------------------------------------


def format_comparison(c: Comparison) -> str:
    """The terminal account: what is compared, each matched scene's relative differences
    (in %) of the main quantities, and the unmatched runs."""
    lines = [c.title(), f"{len(c.table)} matched scene(s); relative difference "
             "(OTHER − STORE) / |STORE| in %:"]
    shown = [q for q in QUANTITIES if q.name in PRINTED]
    header = ["run_id", "Δ mm", "M g", *(_short(k) for k in c.varying),
              *(q.column for q in shown)]
    rows = []
    for r in c.table.to_dict(orient="records"):
        point = [r["run_id"][:10], f"{r['offset_mm']:g}", f"{r['striker_mass_g']:g}",
                 *(format_value(r[k]) for k in c.varying)]
        if r["replica"] or r["sample"] >= 0:
            point[0] += f" r{r['replica']}" if r["replica"] else f" s{r['sample']}"
        rows.append(point + [_percent(r[f"{q.column}_rel"]) for q in shown])
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(header)]
    for cells in [header, *rows]:
        lines.append("  ".join(x.ljust(w) if i == 0 else x.rjust(w)
                               for i, (x, w) in enumerate(zip(cells, widths, strict=True))))
    from granchain.store import listing

    for name, col, status in ((c.store, "run_id", "status"),
                              (c.other, "run_id_other", "status_other")):
        failed = list(c.table.loc[c.table[status] != "ok", col])
        if failed:  # its '-' above is no difference of 0: the run has no values
            lines.append(f"not compared ('-'): {len(failed)} matched run(s) of {name} "
                         f"failed ({listing(failed, 4)}); their errors: granchain store "
                         f"check {name}")
    for store, rows_ in c.unmatched.groupby("store", sort=False):
        lines.append(f"unmatched in {store}: {len(rows_)} run(s)")
        for r in rows_.itertuples():
            lines.append(f"  {r.run_id} (Δ = {r.offset_mm:g} mm, M = {r.striker_mass_g:g} g"
                         + (f", replica {r.replica}" if r.replica else "")
                         + (f", sample {r.sample}" if r.sample >= 0 else "")
                         + f", {r.status}): {r.reason}")
    if c.unmatched.empty:
        lines.append("unmatched: none")
    return "\n".join(lines)


def _short(key: str) -> str:
    return key.rsplit(".", 1)[-1] if "." in key else key


def _percent(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{100 * value:+.3g}"


def x_choices(c: Comparison) -> tuple[str, ...]:
    """What the figure can draw the differences against: striker mass, offset, each
    varying matched key."""
    return ("striker_mass_kg", "offset_m", *c.varying)


def chosen_x(c: Comparison, x: str | None) -> str:
    """--x as given (None: default_x), CompareError in one line when it is not one of
    x_choices (an empty one quoted, so that it shows)."""
    x = default_x(c) if x is None else x
    if x not in x_choices(c):
        raise CompareError(f"--x {x if x.strip() else repr(x)}: expected one of "
                           f"{', '.join(x_choices(c))}")
    return x


def default_x(c: Comparison) -> str:
    """The key with the most distinct values among the matched scenes (mass on a tie)."""
    counts = {x: c.table[_column(x)].nunique() for x in x_choices(c)}
    return max(x_choices(c), key=lambda x: counts[x])


def _column(key: str) -> str:
    return POINT_COLUMNS[key][0] if key in POINT_COLUMNS else key


def comparison_figure(c: Comparison, x: str | None = None) -> Figure:
    """One panel per derived quantity with a finite difference: its relative difference in
    % against ``x`` (default_x), one series per value of the other varying keys; replicas
    and ensemble samples of one scene as their mean with their standard deviation as
    error bars."""
    from granchain.report.figures import MARKERS, STYLE, WIDTH, pyplot
    from granchain.report.figures import _mass_axis as mass_axis

    x = chosen_x(c, x)
    xcol = _column(x)
    series_keys = [_column(k) for k in x_choices(c) if k != x]
    drawn = [q for q in QUANTITIES if np.isfinite(c.table[f"{q.column}_rel"]).any()]
    plt = pyplot()
    ncols = 3
    nrows = max(1, math.ceil(len(drawn) / ncols))
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(nrows, ncols, figsize=(WIDTH, 0.4 + 1.9 * nrows),
                                 layout="constrained", squeeze=False)
        axes = list(axes.ravel())
        groups = list(c.table.groupby(series_keys, sort=True)) if series_keys else [((), c.table)]
        cmap = plt.get_cmap("plasma" if series_keys[:1] == ["offset_mm"] else "viridis")
        offsets = sorted(o for o in set(c.table["offset_mm"]) if o > 0)
        for ax, q in zip(axes, drawn, strict=False):
            for i, (values, rows) in enumerate(groups):
                values = values if isinstance(values, tuple) else (values,)
                stats = rows.groupby(xcol, sort=True)[f"{q.column}_rel"].agg(
                    ["mean", "std", "count"])
                stats = stats[np.isfinite(stats["mean"])]
                if stats.empty:
                    continue
                colour = _colour(cmap, series_keys, values, offsets, i, len(groups))
                xs = stats.index.to_numpy()
                if not all(isinstance(v, (int, float, np.number)) for v in xs):
                    xs = [format_value(v) for v in xs]  # text values: categories
                ax.errorbar(xs, 100 * stats["mean"], yerr=100 * stats["std"].where(
                    stats["count"] > 1), color=colour, marker=MARKERS[i % len(MARKERS)],
                    capsize=2, label=_series_label(series_keys, values))
            ax.axhline(0.0, color="0.5", lw=0.6, label="_zero")
            ax.set_title("\n".join(_wrap(_headline(q.meaning), 30)))
            ax.set_xlabel(_axis_label(x))
            if x == "striker_mass_kg" and c.table[xcol].min() > 0:
                mass_axis(ax)
        for ax in axes[::ncols]:
            ax.set_ylabel("relative difference (%)")
        for ax in axes[len(drawn):]:
            ax.set_visible(False)
        handles, labels = axes[0].get_legend_handles_labels() if drawn else ([], [])
        if len(groups) > 1 and handles:
            fig.legend(handles, labels, loc="outside lower center",
                       ncols=min(4, len(labels)))
        fig.suptitle("\n".join(_wrap(c.title(), 110)), fontsize=8)
    return fig


def _wrap(text: str, width: int) -> list[str]:
    import textwrap

    return textwrap.wrap(text, width=width) or [""]


def _colour(cmap, keys: Sequence[str], values: tuple, offsets: list[float], i: int, n: int):
    """Series by offset as in the report (straight black, curved along plasma in order of
    Δ); any other series along the colour map in order; one series black."""
    if keys[:1] == ["offset_mm"]:
        if values[0] == 0:
            return "black"
        pos = 0.5 if len(offsets) < 2 else offsets.index(values[0]) / (len(offsets) - 1)
        return cmap(0.1 + 0.72 * pos)
    return cmap(0.85 * i / max(1, n - 1)) if n > 1 else "black"


def _headline(meaning: str) -> str:
    """A quantity's meaning up to its first comma outside parentheses."""
    depth = 0
    for i, ch in enumerate(meaning):
        depth += (ch == "(") - (ch == ")")
        if ch == "," and depth == 0:
            return meaning[:i]
    return meaning


def _axis_label(key: str) -> str:
    if key == "striker_mass_kg":
        return "striker mass M (g)"
    if key == "offset_m":
        return "offset Δ (mm)"
    unit = unit_of(key).replace("**2", "²").replace("**3", "³")
    return f"{key} ({unit})" if unit else key


def _series_label(keys: Sequence[str], values: tuple) -> str:
    parts = []
    for k, v in zip(keys, values, strict=True):
        if k == "offset_mm":
            parts.append("straight (Δ = 0)" if v == 0 else f"Δ = {v:g} mm")
        elif k == "striker_mass_g":
            parts.append(f"M = {v:g} g")
        else:
            parts.append(f"{k} = {format_value(v, unit_of(k))}")
    return ", ".join(parts)


def write_comparison(c: Comparison, out_dir: str | Path, x: str | None = None
                     ) -> dict[str, Path]:
    """compare.csv (every matched scene), unmatched.csv and compare.png into ``out_dir``."""
    from granchain.report.figures import DPI, pyplot

    x = chosen_x(c, x)  # before anything is written
    out = Path(out_dir)
    names = {"table": "compare.csv", "unmatched": "unmatched.csv", "figure": "compare.png"}
    fig = comparison_figure(c, x)
    try:
        with replaced_folder(out) as stage:  # whole or not at all (output_files)
            for name, frame in (("table", c.table), ("unmatched", c.unmatched)):
                with named(stage / names[name]):
                    frame.to_csv(stage / names[name], index=False)
            with named(stage / names["figure"]):
                fig.savefig(stage / names["figure"], dpi=DPI)
    finally:
        pyplot().close(fig)
    return {name: out / file for name, file in names.items()}
