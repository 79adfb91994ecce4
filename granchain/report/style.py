"""The figures' common style: sizes for a two-column journal page, matplotlib's rc settings,
and pyplot on the non-interactive Agg backend. Below every figure module (figures, runs,
space_time, compare, sensitivity), so they share it without importing each other."""

from __future__ import annotations

DPI = 200
WIDTH = 7.0  # in: a two-column journal figure
STYLE = {"font.size": 8, "axes.labelsize": 8, "axes.titlesize": 8, "legend.fontsize": 7,
         "xtick.labelsize": 7, "ytick.labelsize": 7, "axes.grid": True, "grid.alpha": 0.3,
         "grid.linewidth": 0.5, "legend.frameon": False, "lines.linewidth": 1.1,
         "lines.markersize": 3.5, "axes.spines.top": False, "axes.spines.right": False}
CAPTION_SIZE = 5.5  # pt


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
