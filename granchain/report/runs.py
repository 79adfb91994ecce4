"""The histories of chosen runs as one figure (``granchain plot``): one run, or an overlay.

Time in ms, forces in N, the guide deflection in mm, energies in mJ; each run labelled by
its offset, striker mass, replica or sample, and by the values of the keys the chosen runs
differ in (matrix axes, parameter variants: report.variants). ``energy`` draws every
``energy_*`` history: of one run in one panel, of several one panel per history.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from granchain import output_files
from granchain.errors import GranchainError
from granchain.histories import plot_choices
from granchain.report.data import one_line
from granchain.report.variants import find_variants
from granchain.store import Store, StoredRun
from granchain.version import __version__

if TYPE_CHECKING:
    from matplotlib.figure import Figure


@dataclass(frozen=True)
class Drawn:
    """A quantity ``granchain plot`` draws: its histories, scale to the shown unit, label."""

    label: str  # y axis, with the unit shown
    scale: float  # stored SI value x scale = the value drawn
    histories: tuple[str, ...]  # the declared histories it draws (those a run stores)

    @property
    def several(self) -> bool:
        """A group (energy): one panel per history when several runs are drawn."""
        return len(self.histories) > 1

    @property
    def prefix(self) -> str:
        """A group's common name prefix ("energy_"; "" for one history)."""
        return os.path.commonprefix(self.histories) if self.several else ""

    @property
    def what(self) -> str:
        """The histories in a message: "sensor_force", "energy_*"."""
        return self.prefix + "*" if self.several else self.histories[0]

    def short(self, name: str) -> str:
        """A group member's name in a legend or title: "dissipated normal"."""
        return name.removeprefix(self.prefix).replace("_", " ")


def plotted() -> dict[str, Drawn]:
    """The ``--quantity`` choices, from the histories' declarations (granchain.histories)."""
    return {choice: Drawn(plot.label, plot.scale, names)
            for choice, (plot, names) in plot_choices().items()}
TIME_SCALE = 1e3  # s -> ms


class PlotError(GranchainError):
    """A run or quantity that cannot be drawn."""


def histories_of(run: StoredRun, quantity: str) -> list[str]:
    """The stored histories of ``run`` that ``quantity`` draws (on a time base)."""
    drawn = plotted()[quantity]
    names = sorted(n for n in drawn.histories if n in run.arrays)
    return [n for n in names if run.time_base(n) in run.arrays
            and run.arrays[n].shape[:1] == run.arrays[run.time_base(n)].shape]


def run_label(point: dict, variant: str, mass: bool = True) -> str:
    """"Δ = 40.5 mm, M = 14.1 g" (+ replica / sample, + the variant's values); ``mass``
    False: without the striker's mass (a figure whose panels share one)."""
    offset = point.get("offset_m", 0.0) * 1e3
    parts = ["straight (Δ = 0)" if offset == 0 else f"Δ = {offset:g} mm"]
    if mass:
        parts.append(f"M = {point.get('striker_mass_kg', 0.0) * 1e3:g} g")
    if int(point.get("replica", 0) or 0):
        parts.append(f"replica {int(point['replica'])}")
    if int(point.get("sample", -1) if point.get("sample") is not None else -1) >= 0:
        parts.append(f"sample {int(point['sample'])}")
    if variant:
        parts.append(variant)
    return ", ".join(parts)


def axis_labels(attrs: dict[str, dict]) -> dict[str, str]:
    """run_id -> "KEY = value, ..." of a study's axis and zip keys (the run attribute
    ``axes``, granchain.sweep.scene_meta) whose values differ among the runs ``attrs``
    (every key of one run): a study's runs differ in them, not only in offset and mass."""
    from granchain.keys import unit_of
    from granchain.report.variants import format_value
    from granchain.store import _study_values

    values = {rid: _study_values(a, "axes") for rid, a in attrs.items()}
    keys = list(dict.fromkeys(k for v in values.values() for k in v))
    if len(values) > 1:
        keys = [k for k in keys
                if len({json.dumps(v.get(k), sort_keys=True) for v in values.values()}) > 1]
    return {rid: ", ".join(f"{k} = {format_value(v[k], unit_of(k))}" for k in keys if k in v)
            for rid, v in values.items()}


def run_labels(runs: list[StoredRun]) -> dict[str, str]:
    """run_id -> its label in a figure (``run_label``, + the axis values and parameter
    variant it differs from the others in; + its id's first 8 digits when two are alike)."""
    variants = find_variants({run.run_id: run.attrs for run in runs})
    axes = axis_labels({run.run_id: run.attrs for run in runs})
    labels = {run.run_id: run_label(run.attrs, ", ".join(
        part for part in (axes[run.run_id], variants.labels.get(run.run_id, "")) if part))
        for run in runs}
    if len(set(labels.values())) < len(labels):  # the same point twice: tell them apart
        labels = {rid: f"{label} ({rid[:8]})" for rid, label in labels.items()}
    return labels


def stored_runs(store: Store, run_ids: list[str]) -> list[StoredRun]:
    """The runs ``run_ids`` (full ids) of ``store``; PlotError for one without histories."""
    runs = [store.run(rid) for rid in run_ids]
    for run in runs:
        if "t" not in run.arrays:
            why = f" (status {run.status}: {one_line(run.attrs.get('error', ''))})" \
                if run.status != "ok" else ""
            raise PlotError(f"{store.path}: run {run.run_id} stores no time histories{why}")
    return runs


def space_time_run_figure(store: Store, run_ids: list[str]) -> Figure:
    """``granchain plot --space-time``: the space-time diagram of each run (full ids), a
    panel each (report.space_time); PlotError naming a run without per-contact forces."""
    from granchain.report.space_time import NEEDS, run_space_time, space_time_figure
    from granchain.report.style import CAPTION_SIZE, STYLE, WIDTH, pyplot

    runs = stored_runs(store, run_ids)
    labels = run_labels(runs)
    panels = []
    for run in runs:
        panel = run_space_time(run, f"{labels[run.run_id]} ({run.attrs.get('model', '?')})")
        if panel is None:
            raise PlotError(f"{store.path}: run {run.run_id} has no per-contact force "
                            f"history: {NEEDS}")
        panels.append(panel)
    with pyplot().rc_context(STYLE):
        fig, _ = space_time_figure(panels, WIDTH if len(panels) > 1 else 3.8, 3.0)
        fig.text(0.005, 0.998, f"store {store.path.name} · run(s) "
                 f"{', '.join(r[:8] for r in run_ids)} · granchain {__version__}",
                 fontsize=CAPTION_SIZE, color="0.35", ha="left", va="top")
        fig.get_layout_engine().set(rect=(0, 0, 1, 1 - 0.1 / fig.get_figheight()))
    return fig


def run_figure(store: Store, run_ids: list[str], quantity: str) -> Figure:
    """The histories ``quantity`` of the runs ``run_ids`` (full ids) of ``store``."""
    from granchain.report.style import CAPTION_SIZE, STYLE, WIDTH, pyplot

    choices = plotted()
    if quantity not in choices:
        raise PlotError(f"--quantity {quantity}: expected one of {', '.join(choices)}")
    runs = stored_runs(store, run_ids)
    drawn = choices[quantity]
    names = {run.run_id: histories_of(run, quantity) for run in runs}
    lacking = [rid for rid, n in names.items() if not n]
    if lacking:
        models = ", ".join(f"{rid} (model {store.run(rid).attrs.get('model', '?')})"
                           for rid in lacking)
        raise PlotError(f"{store.path}: run(s) {models} store no {drawn.what} history")
    labels = run_labels(runs)
    panels = (sorted({n for ns in names.values() for n in ns})
              if drawn.several and len(runs) > 1 else [None])
    plt = pyplot()
    ncols = min(3, len(panels))
    nrows = -(-len(panels) // ncols)
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(nrows, ncols, figsize=(WIDTH if ncols > 1 else 3.6,
                                                        0.5 + 2.4 * nrows),
                                 layout="constrained", squeeze=False)
        axes = list(axes.ravel())
        colours = plt.get_cmap("viridis")
        for ax, panel in zip(axes, panels, strict=False):
            for i, run in enumerate(runs):
                colour = colours(0.85 * i / max(1, len(runs) - 1)) if len(runs) > 1 else "k"
                for j, name in enumerate(names[run.run_id]):
                    if panel is not None and name != panel:
                        continue
                    t = run.arrays[run.time_base(name)]
                    values = np.asarray(run.arrays[name])
                    label = labels[run.run_id] if panel is not None or not drawn.several \
                        else drawn.short(name)
                    style = {"color": colour} if panel is not None or not drawn.several \
                        else {"color": plt.get_cmap("tab10")(j % 10)}
                    ax.plot(t * TIME_SCALE, values * drawn.scale, label=label, **style)
            ax.set_xlabel("time since impact t (ms)")
            ax.set_ylabel(drawn.label)
            if panel is not None:
                ax.set_title(drawn.short(panel))
        for ax in axes[len(panels):]:
            ax.set_visible(False)
        if len(panels) == 1:
            axes[0].legend()
            if drawn.several:
                axes[0].set_title(labels[runs[0].run_id])
        else:
            handles, texts = axes[0].get_legend_handles_labels()
            fig.legend(handles, texts, loc="outside lower center", ncols=min(3, len(texts)))
        fig.text(0.005, 0.998, f"store {store.path.name} · run(s) "
                 f"{', '.join(r[:8] for r in run_ids)} · granchain {__version__}",
                 fontsize=CAPTION_SIZE, color="0.35", ha="left", va="top")
        fig.get_layout_engine().set(rect=(0, 0, 1, 1 - 0.1 / fig.get_figheight()))
    return fig


def default_path(store_path: str | Path, run_ids: list[str], quantity: str) -> Path:
    """reports/<store stem>/plot-<quantity>-<first run id, 8 digits>[+n].png"""
    more = f"+{len(run_ids) - 1}" if len(run_ids) > 1 else ""
    return Path("reports") / Path(store_path).stem / f"plot-{quantity}-{run_ids[0][:8]}{more}.png"


def figure_formats() -> list[str]:
    """The file formats matplotlib can write (its suffixes, without the dot), sorted."""
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(FigureCanvasBase.get_supported_filetypes())


def figure_path(out: str | Path) -> tuple[Path, str]:
    """The file a figure asked for as ``out`` is written to, and its format: the format
    from the suffix, which must be one matplotlib writes (else PlotError, before anything
    is drawn); no suffix: PNG, and ``.png`` appended (as matplotlib itself would: the path
    printed is the path written)."""
    path = Path(out)
    suffix = path.suffix.lower().removeprefix(".")
    if not suffix:
        return path.with_name(path.name + ".png"), "png"
    formats = figure_formats()
    if suffix not in formats:
        raise PlotError(f"-o {out}: expected a figure file ending in one of "
                        f"{', '.join('.' + f for f in formats)} (the formats matplotlib "
                        f"writes), got .{path.suffix.removeprefix('.')}")
    return path, suffix


SPACE_TIME = "space-time"  # write_run_figure's quantity for the space-time diagram


def write_run_figure(store_path: str | Path, prefixes: list[str], quantity: str,
                     out: str | Path | None = None) -> Path:
    """Draw the runs that ``prefixes`` (unique run id prefixes) name: their ``quantity``, or
    (SPACE_TIME) their space-time diagrams; save it (the format from the file's suffix:
    ``figure_path``; written whole, output_files); return the file written."""
    from granchain.report.style import DPI, pyplot

    asked = figure_path(out) if out is not None else None  # refused before anything is read
    with Store(store_path) as store:
        run_ids = list(dict.fromkeys(store.resolve(p) for p in prefixes))
        fig = (space_time_run_figure(store, run_ids) if quantity == SPACE_TIME
               else run_figure(store, run_ids, quantity))
    try:
        path, kind = asked or (default_path(store_path, run_ids, quantity), "png")
        path.parent.mkdir(parents=True, exist_ok=True)
        with output_files.replaced(path) as tmp:
            fig.savefig(tmp, dpi=DPI, format=kind)
    finally:
        pyplot().close(fig)
    return path
