"""Publication figures from a store (matplotlib, Agg backend), with their captions.

Each figure function takes the report's data (granchain.report.data.ReportData) and returns
a matplotlib Figure, or raises Skip with the reason it cannot be drawn (no curved runs, no
deflection histories ...). ``FIGURES`` gives each its title and the caption report.md prints
under it; ``write_all`` saves what can be drawn and reports the rest.
Colours are fixed per offset Δ over the whole report: straight black, curved chains along
a sequential colour map in order of Δ, so a Δ has one colour in every figure. A store of
several parameter variants (report.variants) draws each as its own series: the same colour
per Δ, a line style and marker per variant, labelled by its values.
"""

from __future__ import annotations

import contextlib
import math
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from granchain.output_files import named
from granchain.report.axes import Key, View, ordered, split
from granchain.report.data import ReportData
from granchain.report.style import CAPTION_SIZE, DPI, STYLE, WIDTH, pyplot  # noqa: F401

if TYPE_CHECKING:
    from matplotlib.figure import Figure

MAP_SAMPLES = 480  # time samples per row of the normalised force maps
MAP_ROWS = 64  # at most this many striker masses (rows) per force map: more are not legible
MAP_TICKS = 16  # at most this many labelled rows
# per parameter variant, in the variants' order (cycled)
LINESTYLES = ("-", "--", ":", "-.")
MARKERS = ("o", "s", "^", "D", "v", "P")


class Skip(Exception):
    """This figure cannot be drawn from this store; the message says why."""


@contextlib.contextmanager
def _style():
    plt = pyplot()
    with plt.rc_context(STYLE):
        yield plt


def _caption_lines(data: ReportData, width: float) -> list[str]:
    # ~3 pt per character at CAPTION_SIZE: wrap so narrow figures keep the whole caption
    return textwrap.wrap(data.provenance(), width=int(width * 72 / (0.55 * CAPTION_SIZE)))


def _figure(plt, data: ReportData, width: float, height: float, ncols: int = 1,
            nrows: int = 1, **kw):
    """Figure and axes (row by row) in constrained layout, with the caption line(s) at the
    bottom."""
    fig, axes = plt.subplots(nrows, ncols, figsize=(width, height), layout="constrained",
                             squeeze=False, **kw)
    lines = _caption_lines(data, width)
    band = (len(lines) * 1.3 * CAPTION_SIZE + 3) / (72 * height)
    fig.get_layout_engine().set(rect=(0, band, 1, 1 - band))  # (left, bottom, w, h)
    fig.text(0.005, 0.004, "\n".join(lines), fontsize=CAPTION_SIZE, color="0.35", ha="left",
             va="bottom", linespacing=1.2)
    return fig, list(axes.ravel())


def _mass_axis(ax) -> None:
    """Log striker-mass axis labelled at round masses (the default labels collide)."""
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    ax.set_xscale("log")
    ax.xaxis.set_major_locator(FixedLocator([5, 10, 20, 50, 100, 200, 500, 1000, 2000]))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())


def colour(data: ReportData, offset_mm: float):
    """The colour of offset Δ (mm) in every figure of this report."""
    import matplotlib

    if offset_mm == 0.0:
        return "black"
    curved = [o for o in data.offsets_mm if o > 0]
    # an offset not in the list (a drawn one): the colour of the nearest
    i = int(np.argmin([abs(o - offset_mm) for o in curved])) if curved else 0
    pos = 0.5 if len(curved) < 2 else i / (len(curved) - 1)
    return matplotlib.colormaps["plasma"](0.1 + 0.72 * pos)


def _delta_label(offset_mm: float) -> str:
    return "straight (Δ = 0)" if offset_mm == 0 else f"Δ = {offset_mm:g} mm"


def _series(data: ReportData, rows):
    """(offset, variant label, rows sorted by striker mass): one series per Δ and parameter
    variant, by Δ then in the variants' order."""
    ranked = rows.assign(_rank=rows["variant"].map(data.variants.rank))
    return [(float(o), str(g["variant"].iloc[0]), g.sort_values("striker_mass_g"))
            for (o, _), g in ranked.groupby(["offset_mm", "_rank"])]


def _series_label(offset_mm: float, variant: str) -> str:
    return _delta_label(offset_mm) + (f", {variant}" if variant else "")


def _style_of(data: ReportData, variant: str) -> dict:
    """Line style and marker of a parameter variant (solid, circles for the first)."""
    i = data.variants.rank(variant)
    return {"ls": LINESTYLES[i % len(LINESTYLES)], "marker": MARKERS[i % len(MARKERS)]}


def data_lines(ax) -> list:
    """The plotted data lines of an axes (reference lines are labelled '_...')."""
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]


# --- the figures ----------------------------------------------------------------------------


def force_profiles(data: ReportData) -> Figure:
    """Sensor force F(t) for the lightest and heaviest striker, one line per Δ."""
    ok = data.history_rows()
    if ok.empty:
        raise Skip("no successful runs in the store")
    masses = sorted({ok["striker_mass_g"].min(), ok["striker_mass_g"].max()})
    with _style() as plt:
        fig, axes = _figure(plt, data, WIDTH, 2.8, ncols=len(masses))
        for ax, mass in zip(axes, masses, strict=True):
            t_max = 0.0
            for offset, variant, rows in _series(data, ok[ok["striker_mass_g"] == mass]):
                row = rows.iloc[0]
                c = data.curves(row["run_id"])
                end = row["window_end_ms"] if math.isfinite(row["window_end_ms"]) \
                    else c.t[-1] * 1e3
                t_max = max(t_max, end)
                ax.plot(c.t * 1e3, c.force, color=colour(data, offset),
                        ls=_style_of(data, variant)["ls"], label=_series_label(offset, variant))
            which = "lightest" if mass == masses[0] else "heaviest"
            ax.set_title(f"M = {mass:g} g ({which} striker)" if len(masses) > 1
                         else f"M = {mass:g} g")
            ax.set_xlim(0, t_max)
            ax.set_xlabel("time since impact t (ms)")
            ax.set_ylabel("sensor force F (N)")
            ax.legend(loc="upper left")
    return fig


def force_maps(data: ReportData) -> Figure:
    """Per Δ, every striker's F / F_peak against aligned time (image), striker mass upward."""
    ok = data.history_rows()
    ok = ok[np.isfinite(ok["arrival_ms"]) & (ok["peak_force_N"] > 0)]
    if ok.empty:
        raise Skip("no successful runs with an arrival")
    offsets = sorted(set(ok["offset_mm"]))
    variants = [v for v in data.variants.order if v in set(ok["variant"])] or [""]
    every = sorted(set(ok["striker_mass_g"]))
    masses = map_masses(every)  # one row per mass in every panel: rows align
    ok = ok[ok["striker_mass_g"].isin(masses)]  # only the runs drawn have their history read
    row_of = {m: i for i, m in enumerate(masses)}
    tau = np.linspace(0.0, data.window_ms, MAP_SAMPLES + 1)
    centres = 0.5 * (tau[1:] + tau[:-1])
    with _style() as plt:
        # one panel per Δ (columns) and parameter variant (rows)
        fig, axes = _figure(plt, data, WIDTH, 3.0 if len(variants) == 1
                            else 0.6 + 2.4 * len(variants), ncols=len(offsets),
                            nrows=len(variants), sharey=True)
        image = None
        panels = [(v, o) for v in variants for o in offsets]
        for ax, (variant, offset) in zip(axes, panels, strict=True):
            z = np.full((len(masses), MAP_SAMPLES), np.nan)  # NaN (blank): no run
            rows = ok[(ok["offset_mm"] == offset) & (ok["variant"] == variant)]
            for row in rows.itertuples():
                c = data.curves(row.run_id)
                aligned = c.t * 1e3 - row.arrival_ms + data.arrival_at_ms
                z[row_of[row.striker_mass_g]] = np.interp(
                    centres, aligned, c.force / row.peak_force_N, left=np.nan, right=np.nan)
            edges = np.arange(len(masses) + 1) - 0.5
            image = ax.pcolormesh(tau, edges, np.ma.masked_invalid(z), vmin=0.0, vmax=1.0,
                                  cmap="viridis", shading="flat", rasterized=True)
            ax.axvline(data.arrival_at_ms, color="white", lw=0.7, ls="--", label="_arrival")
            ticks = np.unique(np.linspace(0, len(masses) - 1, min(len(masses), MAP_TICKS)
                                          ).round().astype(int))
            ax.set_yticks(ticks, [f"{masses[i]:g}" for i in ticks])
            ax.set_facecolor("0.85")  # what a missing or failed run leaves
            ax.grid(False)
            ax.set_title(_delta_label(offset) + (f"\n{variant}" if variant else ""),
                         color=colour(data, offset))
            ax.set_xlabel("aligned time τ (ms)")
        shown = "" if len(masses) == len(every) else f", {len(masses)} of {len(every)}"
        for ax in axes[::len(offsets)]:
            ax.set_ylabel(f"striker mass M (g{shown})")
        cbar = fig.colorbar(image, ax=axes, shrink=0.9, pad=0.01)
        cbar.set_label(r"$F\,/\,F_\mathrm{peak}$")
    return fig


def map_masses(masses: list[float]) -> list[float]:
    """The striker masses a force map draws: all of them up to MAP_ROWS, else MAP_ROWS of
    them evenly spaced in rank (the lightest and the heaviest among them)."""
    if len(masses) <= MAP_ROWS:
        return masses
    picks = np.unique(np.linspace(0, len(masses) - 1, MAP_ROWS).round().astype(int))
    return [masses[i] for i in picks]


def _series_colour(data: ReportData, view: View, value) -> object:
    """The colour of a series value: an offset's own colour (``colour``), else a place on
    a sequential map in order of the key's values over the report (text keys: a cycle)."""
    import matplotlib

    if view.series.key == "offset":
        return colour(data, float(value))
    values = ordered(data.figure_rows()[view.series.column])
    i = values.index(value) if value in values else 0
    if not view.series.numeric:
        return matplotlib.colormaps["tab10"](i % 10)
    pos = 0.5 if len(values) < 2 else i / (len(values) - 1)
    return matplotlib.colormaps["viridis"](0.05 + 0.8 * pos)


def _x_axis(ax, key: Key, x: np.ndarray) -> None:
    """Striker mass: log with round masses labelled (today's figures); offset: linear;
    another key: log when its values span a decade or more, else linear."""
    if key.key == "striker.mass":
        _mass_axis(ax)
    elif key.numeric and key.key != "offset" and len(x) and np.all(x > 0) \
            and x.max() >= (10 - 1e-6) * x.min():  # a logspace over a decade, rounded
        from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

        ax.set_xscale("log")  # labelled at 1, 2 and 5 of each decade, as plain numbers
        ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(key.label)


def _x_values(key: Key, rows, categories: list) -> np.ndarray:
    if key.numeric:
        return key.shown(rows[key.column])
    return np.array([categories.index(v) for v in rows[key.column]], dtype=float)


def _per_axis(data: ReportData, column: str, scale: float, curved_only: bool,
              ylabel: str, logy: bool, skip: str, reference: float | None = None) -> Figure:
    """``column`` (times ``scale``) against the view's x: one line per series value and
    combination of the other keys that vary, one panel per facet value. Replicas' spread
    as error bars; an ensemble's mean with its sd as error bars and its 90 % band
    (q05-q95) shaded."""
    view = data.view
    ensemble = data.ensemble is not None
    table = data.figure_rows()
    y_col = f"{column}_mean" if ensemble else column
    rows = table[np.isfinite(table[y_col])]
    if curved_only and view.x.key != "offset":  # along Δ the straight chain is its start
        rows = rows[rows["offset_mm"] > 0]
    if logy:
        rows = rows[rows[y_col] > 0]
    if rows.empty:
        raise Skip(skip)
    facets, lines = split(view, rows, table)
    categories = [] if view.x.numeric else ordered(table[view.x.column])
    ncols = min(len(facets), 3)
    nrows = math.ceil(len(facets) / ncols)
    width = 3.6 if ncols == 1 else WIDTH
    with _style() as plt:
        fig, axes = _figure(plt, data, width, 0.4 + 2.4 * nrows, ncols=ncols, nrows=nrows,
                            sharey=len(facets) > 1)
        panel = dict(zip(facets, axes, strict=False))
        for line in lines:
            ax = panel[line.facet]
            g = line.rows
            x, y = _x_values(view.x, g, categories), g[y_col].to_numpy(dtype=float) * scale
            c = _series_colour(data, view, line.value)
            label = ", ".join([view.series.value_label(line.value),
                               *(k.value_label(v) for k, v in zip(line.keys, line.rest,
                                                                  strict=True))])
            ax.plot(x, y, color=c, **_rest_style(line.rank), label=label)
            if ensemble:  # sd as error bars, the 90 % band shaded
                ax.errorbar(x, y, yerr=g[f"{column}_sd"].to_numpy(dtype=float) * scale,
                            fmt="none", capsize=2, color=c, label="_sd")
                ax.fill_between(x, g[f"{column}_q05"].to_numpy(dtype=float) * scale,
                                g[f"{column}_q95"].to_numpy(dtype=float) * scale, color=c,
                                alpha=0.18, lw=0, label="_band")
            elif f"{column}_spread" in g and np.isfinite(g[f"{column}_spread"]).any():
                # replicas' standard deviation as error bars (NaN where the store has none)
                ax.errorbar(x, y, yerr=g[f"{column}_spread"] * scale, fmt="none", capsize=2,
                            color=c, label="_spread")
        for f, ax in panel.items():
            if reference is not None:
                ax.axhline(reference, color="0.5", lw=0.7, ls=":", label="_reference")
            _x_axis(ax, view.x, _x_values(view.x, rows, categories))
            if categories:
                ax.set_xticks(range(len(categories)), [str(v) for v in categories])
            if logy:
                ax.set_yscale("log")
            if view.facet is not None:
                ax.set_title(view.facet.value_label(f))
            if ax is axes[0] or view.facet is None:
                ax.set_ylabel(ylabel)
        for ax in axes[len(facets):]:
            ax.set_visible(False)
        axes[0].legend()
        if ensemble:
            axes[0].text(0.99, 0.01, "mean ± sd; band: 5-95 %", transform=axes[0].transAxes,
                         ha="right", va="bottom", fontsize=6, color="0.35")
    return fig


def _rest_style(rank: int) -> dict:
    """Line style and marker of the rank-th combination of the other keys."""
    return {"ls": LINESTYLES[rank % len(LINESTYLES)], "marker": MARKERS[rank % len(MARKERS)]}


def transmitted_energy(data: ReportData) -> Figure:
    """Ψ̄ against the view's x (striker mass: log-log, slope 1 = linear growth), one line
    per series value."""
    return _per_axis(data, "energy_J", 1.0, False, r"transmitted energy $\bar\Psi$ (J)",
                     True, "no successful runs with a transmitted energy")


def energy_ratio(data: ReportData) -> Figure:
    """Ψ̄(Δ, ...) / Ψ̄(0, ...) against the view's x, curved runs (and along Δ the straight
    one), each over the straight run equal in every other key."""
    fig = _per_axis(data, "energy_ratio", 1.0, True,
                    r"energy ratio $\bar\Psi(\Delta)\,/\,\bar\Psi(0)$", False,
                    "no curved runs (Δ > 0) with a matching straight run", reference=1.0)
    for ax in fig.axes:
        ax.set_ylim(bottom=0)
    return fig


def max_deflection(data: ReportData) -> Figure:
    """max |δ| of the guide against the view's x, curved runs."""
    return _per_axis(data, "max_deflection_mm", 1.0, True, "max guide deflection |δ| (mm)",
                     True, "no curved runs (Δ > 0) with a guide deflection")


def deflection_history(data: ReportData) -> Figure:
    """δ(t) of the guide at mid-height, heaviest striker at the largest Δ."""
    rows = data.history_rows()
    rows = rows[(rows["offset_mm"] > 0) & np.isfinite(rows["max_deflection_mm"])]
    if rows.empty:
        raise Skip("no curved runs (Δ > 0) with a guide deflection history")
    rows = rows[rows["offset_mm"] == rows["offset_mm"].max()]
    rows = rows[rows["striker_mass_g"] == rows["striker_mass_g"].max()]
    rows = rows.assign(_rank=rows["variant"].map(data.variants.rank)).sort_values("_rank")
    curves = [(row, data.curves(row["run_id"])) for _, row in rows.iterrows()]
    for row, c in curves:
        if c.deflection is None:
            raise Skip(f"run {row['run_id']} stores no guide_deflection history")
    with _style() as plt:
        fig, (ax,) = _figure(plt, data, 3.6, 2.8)
        for row, c in curves:  # one line per parameter variant
            offset, variant = float(row["offset_mm"]), row["variant"]
            ax.plot(c.t_guide * 1e3, c.deflection * 1e3, color=colour(data, offset),
                    ls=_style_of(data, variant)["ls"], label=_series_label(offset, variant))
            k = int(np.argmax(np.abs(c.deflection)))
            ax.plot(c.t_guide[k] * 1e3, c.deflection[k] * 1e3, _style_of(data, variant)["marker"],
                    color="0.2", ms=4, label=f"max |δ| = {abs(c.deflection[k]) * 1e3:.3g} mm")
        ax.axhline(0.0, color="0.5", lw=0.6, label="_zero")
        row = curves[0][0]
        ax.set_title(f"M = {row['striker_mass_g']:g} g, {_delta_label(float(row['offset_mm']))}")
        ax.set_xlabel("time since impact t (ms)")
        ax.set_ylabel("guide deflection δ at mid-height (mm)")
        ax.legend()
    return fig


NESTERENKO_POINTS = 200  # along each drawn Nesterenko curve


def _plain_log(axis) -> None:
    """A log axis labelled in plain numbers at 1, 2, 5 x 10^k (the default's minor labels
    collide over less than a decade)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    axis.set_minor_formatter(NullFormatter())


def _wave_scenes(data: ReportData, rows) -> list:
    """The stored scene of each row (quantities.stored_scene)."""
    from granchain.quantities import stored_scene

    return [stored_scene(data.attrs[rid]["scene"]) for rid in rows["run_id"]]


def wave_speed(data: ReportData) -> Figure:
    """The leading pulse's speed against its amplitude (the run's wave_speed_m_s against
    wave_amplitude_N, log-log), each run a point coloured by its impact energy, beside
    Nesterenko's long-wave solitary-wave speed of each uniform chain the runs have; right:
    the speed's relative difference from Nesterenko's (uniform chains)."""
    import matplotlib
    from matplotlib.colors import LogNorm

    from granchain.assembly import assemble
    from granchain.scene import impact_energy, nesterenko_speed

    rows = data.ok
    if "wave_speed_m_s" not in rows:
        raise Skip("no runs with the leading pulse's speed")
    rows = rows[np.isfinite(rows["wave_speed_m_s"]) & (rows["wave_amplitude_N"] > 0)]
    if rows.empty:
        raise Skip("no runs with the leading pulse's speed (every contact's force, "
                   "contact_forces, stored by this granchain on every level)")
    scenes = _wave_scenes(data, rows)
    force = rows["wave_amplitude_N"].to_numpy(dtype=float)
    speed = rows["wave_speed_m_s"].to_numpy(dtype=float)
    energy = np.array([impact_energy(sc) for sc in scenes]) * 1e3  # mJ
    # one curve per distinct uniform chain (its beads' radius, mass and material)
    chains: dict[tuple, object] = {}
    for sc in scenes:
        if assemble(sc).uniform:
            chains.setdefault((sc.beads.radius, sc.beads.mass, sc.beads.material), sc)
    theory = np.array([nesterenko_speed(sc, f) if assemble(sc).uniform else np.nan
                       for sc, f in zip(scenes, force, strict=True)])
    cmap = matplotlib.colormaps["viridis"]
    norm = (LogNorm(energy.min(), energy.max()) if energy.max() > energy.min()
            else LogNorm(energy.min() / 2, energy.min() * 2))
    with _style() as plt:
        fig, (ax, dev) = _figure(plt, data, WIDTH, 2.9, ncols=2)
        lo, hi = force.min() / 1.5, force.max() * 1.5
        grid = np.geomspace(lo, hi, NESTERENKO_POINTS)
        for i, sc in enumerate(chains.values()):
            label = "Nesterenko $V_s$ (long wave)" + (
                f", R = {sc.beads.radius * 1e3:g} mm" if len(chains) > 1 else "")
            ax.plot(grid, [nesterenko_speed(sc, f) for f in grid], color="0.35",
                    ls=LINESTYLES[i % len(LINESTYLES)], lw=1.0, label=label)
        points = ax.scatter(force, speed, c=energy, cmap=cmap, norm=norm, s=16, zorder=3,
                            edgecolors="0.2", linewidths=0.4, label="leading pulse (runs)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis in (ax.xaxis, ax.yaxis):
            _plain_log(axis)
        ax.set_xlabel("leading-pulse amplitude $F_m$ (N)")
        ax.set_ylabel("leading-pulse speed $V$ (m/s)")
        ax.legend(loc="upper left")
        known = np.isfinite(theory)
        if known.any():
            dev.scatter(force[known], (speed[known] / theory[known] - 1) * 100,
                        c=energy[known], cmap=cmap, norm=norm, s=16, zorder=3,
                        edgecolors="0.2", linewidths=0.4)
        dev.axhline(0.0, color="0.35", lw=0.8, label="_Nesterenko")
        for bound in (-3.0, 3.0):
            dev.axhline(bound, color="0.6", lw=0.6, ls=":", label="_3 %")
        dev.set_xscale("log")
        _plain_log(dev.xaxis)
        dev.set_xlim(lo, hi)
        spread = np.abs(speed[known] / theory[known] - 1) * 100 if known.any() else [0.0]
        limit = max(5.0, 1.2 * float(np.max(spread)))  # at least the ±3 % band, every point
        dev.set_ylim(-limit, limit)
        dev.set_xlabel("leading-pulse amplitude $F_m$ (N)")
        dev.set_ylabel("$V / V_s - 1$ (%)")
        bar = fig.colorbar(points, ax=[ax, dev], label="impact energy (mJ)", shrink=0.9)
        _plain_log(bar.ax.yaxis)
    return fig


SPACE_TIME_PANELS = 4  # at most this many offsets in the space-time figure (evenly chosen)


def space_time(data: ReportData) -> Figure:
    """The space-time diagram (report.space_time) of the heaviest striker at each offset Δ
    (the first parameter variant; at most SPACE_TIME_PANELS offsets, the smallest and the
    largest among them), of the runs that store every contact's force."""
    from granchain.report.runs import run_label
    from granchain.report.space_time import run_space_time, space_time_figure
    from granchain.store import StoreError

    rows = data.history_rows()
    if rows.empty:
        raise Skip("no successful runs in the store")
    rows = rows[rows["striker_mass_g"] == rows["striker_mass_g"].max()]
    rows = rows.assign(_rank=rows["variant"].map(data.variants.rank))
    rows = rows.sort_values(["offset_mm", "_rank"]).drop_duplicates("offset_mm")
    panels = []
    for _, row in rows.iterrows():
        rid = row["run_id"]
        try:
            run = data.store.run(rid)
        except StoreError:  # a damaged run: curves() says so once; no panel here
            continue
        # one striker in every panel (the figure's title): each panel its offset and level
        title = f"{run_label(data.attrs[rid], row['variant'], mass=False)}, " \
            f"{data.attrs[rid].get('model')}"
        panel = run_space_time(run, title)
        if panel is not None:
            panels.append(panel)
    if not panels:
        raise Skip("no run stores every contact's force (contact_forces, stored by this "
                   "granchain on every level, or solver.state_sample_rate)")
    if len(panels) > SPACE_TIME_PANELS:
        keep = np.unique(np.round(np.linspace(0, len(panels) - 1, SPACE_TIME_PANELS)))
        panels = [panels[int(i)] for i in keep]
    with _style() as plt:
        def figure(nrows: int, ncols: int):
            return _figure(plt, data, WIDTH if ncols > 1 else 3.8, 0.8 + 3.0 * nrows,
                           ncols=ncols, nrows=nrows)

        fig, _ = space_time_figure(panels, WIDTH, 3.0, figure, title=(
            f"M = {rows['striker_mass_g'].max():g} g (the heaviest striker)"))
    return fig


# name (file stem), title, caption in report.md; the order of the report.
FIGURES: tuple[tuple[str, str, str], ...] = (
    ("force_profiles", "Sensor force, lightest and heaviest striker",
     "Force F(t) between the last bead and the sensor, straight chain against each curved "
     "offset Δ, from the impact (t = 0) to the end of the analysis window."),
    ("force_maps", "Normalised force profiles, every striker",
     "F(τ) / F_peak of each run on the analysis window, arrivals aligned at the dashed line "
     "(analysis.arrival_at); one row per striker mass, one panel per Δ. Light strikers give "
     "one compact pulse, heavy strikers a train of pulses."),
    ("transmitted_energy", "Transmitted energy",
     "Ψ̄ = (2/5) A_w^(-2/3) mean(F^(5/3)) over the window, against striker mass (log-log)."),
    ("energy_ratio", "Energy ratio",
     "Ψ̄(Δ, M) / Ψ̄(0, M): curved over the straight run that matches it in every other "
     "parameter; below 1 the guides took energy out of the wave."),
    ("max_deflection", "Maximum guide deflection",
     "Maximum |δ| over the run of the right-hand guide's lateral displacement at "
     "mid-height, against striker mass (log-log)."),
    ("deflection_history", "Guide deflection, heaviest striker at the largest Δ",
     "δ(t) of the right-hand guide at mid-height, from its position at t = 0."),
)

# Drawn only for a store whose runs have their data (no "Not drawn" line otherwise): the
# wave's speed needs every contact's force, contact_forces (docs/model.md), which a 2-D run
# stored before analysis version 5 lacks.
OPTIONAL_FIGURES: tuple[tuple[str, str, str], ...] = (
    ("wave_speed", "Leading-pulse speed against its amplitude",
     "Speed V of the leading pulse, fitted over the interior contacts (the chain's "
     "first and last analysis.WAVE_END_CONTACTS left out), against its mean amplitude "
     "F_m there, each run a point coloured by its impact energy; the line is Nesterenko's "
     "long-wave solitary-wave speed V_s(F_m) of the chain (docs/model.md, \"Wave "
     "analysis\"). Right: V / V_s - 1; the dotted lines are ±3 %."),
    ("space_time", "Space-time diagram, heaviest striker",
     "Each contact's normal force (colour, N, one scale for every panel) against the "
     "contact's index c along the chain (0: striker on bead 1, N: bead N on the sensor) and "
     "the time since impact, one panel per offset Δ, from the finest per-contact history "
     "the run stores (contact_forces, every level, or for an older 2-D run the state "
     "histories' contact_normal_force). The solitary wave is the bright "
     "line; its slope is its inverse speed. Dashed: the wave analysis's fitted arrival "
     "line over the interior contacts, slope 1 / V (docs/model.md, \"Wave analysis\")."),
)

FUNCTIONS = {"force_profiles": force_profiles, "force_maps": force_maps,
             "transmitted_energy": transmitted_energy, "energy_ratio": energy_ratio,
             "max_deflection": max_deflection, "deflection_history": deflection_history,
             "wave_speed": wave_speed, "space_time": space_time}


def write_all(data: ReportData, out: Path) -> tuple[dict[str, Path], dict[str, str]]:
    """Save every figure that can be drawn as out/<name>.png: (written, skipped reasons; an
    optional figure that cannot be drawn is not among them)."""
    plt = pyplot()
    written, skipped = {}, {}
    optional = {name for name, _, _ in OPTIONAL_FIGURES}
    for name, _, _ in (*FIGURES, *OPTIONAL_FIGURES):
        try:
            fig = FUNCTIONS[name](data)
        except Skip as why:
            if name not in optional:
                skipped[name] = str(why)
            continue
        path = out / f"{name}.png"
        try:
            with named(path):
                fig.savefig(path, dpi=DPI)
        finally:
            plt.close(fig)
        written[name] = path
    return written, skipped
