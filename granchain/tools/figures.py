"""Publication figures from a store (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from granchain.store import Store


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"figure.dpi": 150, "font.size": 9, "axes.grid": True,
                         "grid.alpha": 0.3, "legend.frameon": False})
    return plt


def caption(fig, store: Store) -> None:
    attrs = store.attrs()
    fig.text(0.01, 0.005, f"store: {store.path.name}, granchain {attrs.get('granchain_version')}",
             fontsize=6, color="0.4")


def force_profiles(store: Store, table: pd.DataFrame, out: Path):
    """Sensor force against time for the lightest and heaviest striker, one line per offset."""
    plt = _pyplot()
    ok = table[table["status"] == "ok"]
    fig, axes = plt.subplots(1, 2, figsize=(7.0, 2.8), sharey=False)
    if ok.empty:
        plt.close(fig)
        return fig, None
    masses = [ok["striker_mass_g"].min(), ok["striker_mass_g"].max()]
    for ax, mass in zip(axes, masses, strict=True):
        for offset, rows in ok[ok["striker_mass_g"] == mass].groupby("offset_mm"):
            run = store.run(rows["run_id"].iloc[0])
            t, f = run.arrays["t"], run.arrays["sensor_force"]
            ax.plot(t * 1e3, f, lw=1.0, label=f"Δ = {offset:.1f} mm")
        ax.set_title(f"M = {mass:.1f} g")
        ax.set_xlabel("time (ms)")
        ax.set_ylabel("sensor force (N)")
        ax.legend()
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    caption(fig, store)
    path = out / "force_profiles.png"
    fig.savefig(path)
    plt.close(fig)
    return fig, path


def write_all(store: Store, table: pd.DataFrame, out: Path) -> dict[str, Path]:
    written = {}
    _, path = force_profiles(store, table, out)
    if path is not None:
        written["force_profiles"] = path
    return written
