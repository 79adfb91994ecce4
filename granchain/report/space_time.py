"""The space-time diagram (issue 24 item 3): every contact's normal force against the
contact's index along the chain and time, as an image, one panel per run.

The solitary wave is a bright line whose slope is its inverse speed; the wave analysis's
fitted arrival line (quantities.WaveProfile.arrival_line, its slope 1 / wave_speed_m_s) is
drawn over it, dashed, on the contacts the fit uses. The forces are the finest per-contact
history the run stores (quantities.contact_force_history). ``granchain plot --space-time``
draws chosen runs; the report's ``space_time`` figure the heaviest striker at each offset
(granchain.report.figures).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from granchain.quantities import (
    AnalysisInputs,
    ContactForces,
    WaveProfile,
    contact_force_history,
    run_wave_profile,
    stored_scene,
)
from granchain.store import StoredRun

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.collections import QuadMesh
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

TIME_SCALE = 1e3  # s -> ms
COLORMAP = "viridis"  # perceptually uniform; bright = large force
FORCE_LABEL = "contact normal force $F_c$ (N)"
CONTACT_KEY = "0: striker–bead 1, N: bead N–sensor"
CONTACT_LABEL = f"contact c ({CONTACT_KEY})"
TIME_LABEL = "time since impact t (ms)"
# what a run needs for a space-time diagram (the refusal of ``granchain plot --space-time``)
NEEDS = ("run it again with this granchain (every level stores contact_forces) or with "
         "solver.state_sample_rate")


@dataclass(frozen=True)
class SpaceTime:
    """One panel: the run's per-contact forces, its leading pulse (None: no fit) and its
    title."""

    forces: ContactForces
    wave: WaveProfile | None
    title: str


def run_space_time(run: StoredRun, title: str) -> SpaceTime | None:
    """A stored run's panel; None when it stores no per-contact force history."""
    if "scene" not in run.attrs:
        return None
    inputs = AnalysisInputs.of_scene(stored_scene(run.attrs["scene"]))
    forces = contact_force_history(run.arrays, inputs, run.time_bases)
    if forces is None:
        return None
    return SpaceTime(forces, run_wave_profile(run), title)


def cell_edges(centres: np.ndarray) -> np.ndarray:
    """The edges of cells centred on increasing ``centres``: midway between neighbours, the
    outer edges as far out as the nearest inner one (a single centre: ±0.5)."""
    c = np.asarray(centres, dtype=float)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2.0 * c[0] - mid[0]], mid, [2.0 * c[-1] - mid[-1]]])


def shared_norm(panels: list[SpaceTime]) -> Normalize:
    """One colour scale for every panel: 0 (or the least force, if negative) to the
    largest force of any."""
    from matplotlib.colors import Normalize

    low = min(0.0, *(float(np.nanmin(p.forces.force)) for p in panels))
    high = max(float(np.nanmax(p.forces.force)) for p in panels)
    return Normalize(low, high if high > low else low + 1.0)


def wrap_title(title: str, chars: int) -> str:
    """``title``'s lines broken at their ", " to at most ``chars`` characters where they can
    be (a part longer than that stays whole)."""
    out = []
    for line in title.split("\n"):
        parts = line.split(", ")
        row = parts[0]
        for part in parts[1:]:
            if len(row) + 2 + len(part) <= chars:
                row += ", " + part
            else:
                out.append(row + ",")
                row = part
        out.append(row)
    return "\n".join(out)


def draw(ax: Axes, panel: SpaceTime, norm: Normalize, chars: int = 1000) -> QuadMesh:
    """The image (contact along x, time up; each cell centred on its contact and sample),
    the fitted arrival line and the labels, on ``ax``; the title wrapped to ``chars``."""
    f = panel.forces
    mesh = ax.pcolormesh(cell_edges(f.contact), cell_edges(f.t * TIME_SCALE), f.force,
                         cmap=COLORMAP, norm=norm, shading="flat", rasterized=True)
    title = panel.title
    wave = panel.wave
    if wave is not None and np.isfinite(wave.speed):
        slope, intercept = wave.arrival_line
        fitted = wave.fitted
        ax.plot(wave.contact[fitted], (intercept + slope * wave.position[fitted]) * TIME_SCALE,
                color="white", lw=0.7, ls="--", label="fitted arrival")
        title += f"\nV = {wave.speed:.4g} m/s (dashed)"
    ax.grid(False)
    ax.set_xlabel(CONTACT_LABEL)
    ax.set_ylabel(TIME_LABEL)
    ax.set_title(wrap_title(title, chars))
    return mesh


def space_time_figure(panels: list[SpaceTime], width: float, row_height: float,
                      figure=None, title: str = "") -> tuple[Figure, list[Axes]]:
    """The panels side by side (at most 4 a row) on one colour scale with one colorbar;
    ``figure``: a callable (nrows, ncols) -> (fig, axes) making the figure (the report's
    with its caption band), else a plain constrained-layout figure. ``title``: the
    figure's, what its panels share; side by side it also keys the contacts, each panel's
    axes labelled short (a panel is too narrow for the full labels)."""
    from granchain.report.style import pyplot

    ncols = min(4, len(panels))
    nrows = -(-len(panels) // ncols)
    if figure is None:
        fig, grid = pyplot().subplots(nrows, ncols, figsize=(width, 0.6 + row_height * nrows),
                                      layout="constrained", squeeze=False)
        axes = list(grid.ravel())
    else:
        fig, axes = figure(nrows, ncols)
    norm = shared_norm(panels)
    mesh = None
    # a title line's room: the panel's width less the colorbar's share, ~0.6 em a character
    size = axes[0].title.get_fontsize()
    chars = int((width - 0.9) / ncols * 72 / (0.6 * size))
    for ax, panel in zip(axes, panels, strict=False):
        mesh = draw(ax, panel, norm, chars)
    # one contact range on every panel (chains of other lengths side by side)
    low = min(cell_edges(p.forces.contact)[0] for p in panels)
    high = max(cell_edges(p.forces.contact)[-1] for p in panels)
    for ax in axes[:len(panels)]:
        ax.set_xlim(low, high)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    if ncols > 1:
        for i, ax in enumerate(axes[:len(panels)]):
            ax.set_xlabel("contact c")
            if i % ncols:
                ax.set_ylabel("")
        title = f"{title}; contact {CONTACT_KEY}" if title else f"contact {CONTACT_KEY}"
    if title:
        fig.suptitle(title, fontsize=axes[0].title.get_fontsize())
    fig.colorbar(mesh, ax=axes[:len(panels)], label=FORCE_LABEL, shrink=0.9)
    return fig, axes[:len(panels)]
