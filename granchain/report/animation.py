"""A run's stored state as an animation (``granchain animate``): the beads drawn to scale,
each coloured by its larger contact normal force (viridis, a colorbar in N); on dem-fe the
guides' deformed shape (reference line + displacement x an exaggeration stated on the
frame); beside it the sensor force with a cursor at the frame's time, the time shown. A
dem3d-fe run is drawn in two views, from the front (x, y: the bending plane) and from the
side (z, y), with each tube's deformed centre line in both.
One frame per stored ``t_state`` sample (docs/store.md, *State histories*). GIF through
PillowWriter; MP4 through FFMpegWriter with the ffmpeg binary of the pinned imageio-ffmpeg
wheel (not whatever ffmpeg the PATH holds)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from granchain import output_files
from granchain.errors import GranchainError
from granchain.report.data import one_line
from granchain.store import Store, StoredRun

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FIGSIZE = (6.0, 4.0)  # in
FIGSIZE_3D = (8.0, 4.0)  # in: front, side and force
DPI = 100
FPS = 10
EXAGGERATION = 20.0  # guide displacement drawn x this


class AnimationError(GranchainError):
    """Bad input to ``granchain animate`` (one line, exit 2)."""


@dataclass
class Animated:
    """The figure, its bead axes and the per-frame update (``frame(k)``) of one run."""

    fig: Figure
    ax: object
    circles: list
    centres: np.ndarray  # (n, N, 2) m, the drawn centres per frame
    frames: int
    update: object
    side_ax: object = None  # dem3d-fe: the side view (z, y)
    side_centres: np.ndarray | None = None  # (n, N, 2) m, (z, y) per frame


def output_path(out: str | Path) -> Path:
    """The animation's file; AnimationError for a suffix other than .gif or .mp4."""
    path = Path(out)
    if path.suffix.lower() not in (".gif", ".mp4"):
        raise AnimationError(f"-o {out}: expected a file ending in .gif or .mp4, "
                             f"got {path.suffix or 'no suffix'}")
    return path


def writer(path: Path):
    """PillowWriter for a .gif, FFMpegWriter (H.264, the pinned wheel's ffmpeg) for .mp4."""
    from matplotlib import rcParams
    from matplotlib.animation import FFMpegWriter, PillowWriter

    if path.suffix.lower() == ".gif":
        return PillowWriter(fps=FPS)
    import imageio_ffmpeg

    rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
    return FFMpegWriter(fps=FPS, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])


def state_run(store: Store, run_id: str) -> StoredRun:
    run = store.run(run_id)
    if run.status != "ok" and "t" not in run.arrays:  # failed: no state to ask a sweep for
        raise AnimationError(f"{store.path}: run {run_id} stores no time histories (status "
                             f"{run.status}: {one_line(run.attrs.get('error', ''))})")
    if "t_state" not in run.arrays or "bead_position" not in run.arrays:
        raise AnimationError(
            f"run {run_id} has no state histories: sweep it with solver.state_sample_rate "
            "set, e.g. --set solver.state_sample_rate=100kHz")
    return run


def bead_forces(normal: np.ndarray) -> np.ndarray:
    """(n, N) each bead's larger contact normal force: bead i's contacts are i-1 and i."""
    return np.maximum(normal[:, :-1], normal[:, 1:])


def animated(run: StoredRun, exaggeration: float = EXAGGERATION) -> Animated:
    """The figure of ``run`` (with state histories) and its frame update; dem-fe's guide
    displacement drawn x ``exaggeration``."""
    from matplotlib.patches import Circle

    from granchain.assembly import assemble
    from granchain.geometry import scene_geometry
    from granchain.quantities import state_contact_forces
    from granchain.report.style import STYLE, pyplot
    from granchain.scene import from_dict

    plt = pyplot()
    scene = from_dict(run.scene)
    radius = assemble(scene).radius[1:]
    a = run.arrays
    t_state = np.asarray(a["t_state"])
    pos = np.asarray(a["bead_position"])
    if pos.ndim == 3 and pos.shape[-1] == 3:
        return _animated_3d(run, scene, radius, exaggeration)
    if pos.ndim == 2:  # chain1d: the height along the chain, drawn at x = 0
        pos = np.stack([np.zeros_like(pos), pos], axis=-1)
    force = bead_forces(np.asarray(state_contact_forces(a)))
    fmax = float(force.max()) if force.size and force.max() > 0 else 1.0
    with plt.rc_context(STYLE):
        fig, (ax, ax_f) = plt.subplots(1, 2, figsize=FIGSIZE, dpi=DPI,
                                       gridspec_kw={"width_ratios": [1, 1.4]})
        ax.set_aspect("equal")
        ax.grid(False)
        disp = a.get("guide_displacement")
        ref = ([nodes for nodes, _ in scene_geometry(scene).guides]
               if scene.solver.model != "chain1d" else [])
        # the limits hold every bead and every guide line drawn, in every frame
        drawn = [pos.reshape(-1, 2)] + ref + (
            [(np.asarray(ref)[None] + exaggeration * np.asarray(disp)).reshape(-1, 2)]
            if disp is not None else [])
        lo, hi = np.vstack(drawn).min(axis=0), np.vstack(drawn).max(axis=0)
        r = float(radius.max())
        ax.set_xlim(lo[0] - 2 * r, hi[0] + 2 * r)
        ax.set_ylim(lo[1] - 2 * r, hi[1] + 2 * r)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)" if a["bead_position"].ndim == 3 else "z (m)")
        cmap = plt.get_cmap("viridis")
        norm = plt.Normalize(0.0, fmax)
        # a white edge parts touching beads (the frame test finds each bead's disc)
        circles = [ax.add_patch(Circle(tuple(pos[0, i]), radius[i], ec="white", lw=1.0))
                   for i in range(pos.shape[1])]
        fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax,
                     label="bead's largest contact force (N)", fraction=0.08)
        guides = []
        for nodes in ref:
            ax.plot(nodes[:, 0], nodes[:, 1], color="0.75", lw=0.6)
        if disp is not None:
            guides = [(ref[g], ax.plot(ref[g][:, 0], ref[g][:, 1], color="k", lw=0.8)[0])
                      for g in range(len(ref))]
            ax.text(0.02, 0.01, f"guide displacement ×{exaggeration:g}",
                    transform=ax.transAxes, fontsize=6)
        clock = ax.set_title(f"t = {t_state[0] * 1e3:.3f} ms")  # laid out with its text
        t = np.asarray(a["t"]) * 1e3
        ax_f.plot(t, np.asarray(a["sensor_force"]), lw=0.8)
        ax_f.set_xlabel("t (ms)")
        ax_f.set_ylabel("sensor force (N)")
        cursor = ax_f.axvline(t_state[0] * 1e3, color="C3", lw=0.8)
        fig.tight_layout()

    def update(k: int) -> list:
        for i, c in enumerate(circles):
            c.center = tuple(pos[k, i])
            c.set_facecolor(cmap(norm(force[k, i])))
        for g, (nodes, line) in enumerate(guides):
            d = np.asarray(disp[k, g])
            line.set_data(nodes[:, 0] + exaggeration * d[:, 0],
                          nodes[:, 1] + exaggeration * d[:, 1])
        cursor.set_xdata([t_state[k] * 1e3] * 2)
        clock.set_text(f"t = {t_state[k] * 1e3:.3f} ms")
        return circles

    update(0)
    return Animated(fig, ax, circles, pos, len(t_state), update)


def tube_lines(scene) -> list[np.ndarray]:
    """Each tube's reference centre line, (nodes, 3) m, in tube_displacement's order
    (geometry3d.build_holder, the holder dem3d-fe builds; models.dem3d_setup)."""
    from granchain.geometry3d import build_holder

    g = scene.guides
    holder = build_holder(g.shape, scene.offset, scene.beads.count, scene.beads.radius,
                          g.radius, g.clearance / g.tube_cos, g.elements, g.tubes_per_side,
                          g.tube_angle)
    return [line.nodes for line in holder.tubes]


def _animated_3d(run: StoredRun, scene, radius: np.ndarray, exaggeration: float) -> Animated:
    """dem3d-fe's two views and the sensor force (module docstring)."""
    from matplotlib.patches import Circle

    from granchain.quantities import state_contact_forces
    from granchain.report.style import STYLE, pyplot

    plt = pyplot()
    a = run.arrays
    t_state = np.asarray(a["t_state"])
    pos = np.asarray(a["bead_position"])
    front, side = pos[:, :, [0, 1]], pos[:, :, [2, 1]]
    force = bead_forces(np.asarray(state_contact_forces(a)))
    fmax = float(force.max()) if force.size and force.max() > 0 else 1.0
    ref = tube_lines(scene)
    disp = a.get("tube_displacement")
    r = float(radius.max())
    with plt.rc_context(STYLE):
        fig, (ax, ax_s, ax_f) = plt.subplots(1, 3, figsize=FIGSIZE_3D, dpi=DPI,
                                             gridspec_kw={"width_ratios": [1, 1, 1.4]})
        cmap = plt.get_cmap("viridis")
        norm = plt.Normalize(0.0, fmax)
        views = []
        for axis, centres, cols, label in ((ax, front, [0, 1], "x (m)"),
                                           (ax_s, side, [2, 1], "z (m)")):
            axis.set_aspect("equal")
            axis.grid(False)
            lines = [nodes[:, cols] for nodes in ref]
            drawn = [centres.reshape(-1, 2)] + lines + (
                [(np.asarray(ref)[None] + exaggeration * np.asarray(disp))[..., cols]
                 .reshape(-1, 2)] if disp is not None else [])
            lo, hi = np.vstack(drawn).min(axis=0), np.vstack(drawn).max(axis=0)
            axis.set_xlim(lo[0] - 2 * r, hi[0] + 2 * r)
            axis.set_ylim(lo[1] - 2 * r, hi[1] + 2 * r)
            axis.set_xlabel(label)
            circles = [axis.add_patch(Circle(tuple(centres[0, i]), radius[i], ec="white",
                                             lw=1.0)) for i in range(pos.shape[1])]
            for line in lines:
                axis.plot(line[:, 0], line[:, 1], color="0.75", lw=0.6)
            deformed = ([axis.plot(line[:, 0], line[:, 1], color="k", lw=0.8)[0]
                         for line in lines] if disp is not None else [])
            views.append((circles, centres, cols, deformed))
        ax.set_ylabel("y (m)")
        ax.set_title("front")
        ax_s.set_title("side")
        fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax_s,
                     label="bead's largest contact force (N)", fraction=0.08)
        if disp is not None:
            ax.text(0.02, 0.01, f"tube displacement ×{exaggeration:g}",
                    transform=ax.transAxes, fontsize=6)
        t = np.asarray(a["t"]) * 1e3
        ax_f.plot(t, np.asarray(a["sensor_force"]), lw=0.8)
        ax_f.set_xlabel("t (ms)")
        ax_f.set_ylabel("sensor force (N)")
        clock = ax_f.set_title(f"t = {t_state[0] * 1e3:.3f} ms")
        cursor = ax_f.axvline(t_state[0] * 1e3, color="C3", lw=0.8)
        fig.tight_layout()

    def update(k: int) -> list:
        for circles, centres, cols, deformed in views:
            for i, c in enumerate(circles):
                c.center = tuple(centres[k, i])
                c.set_facecolor(cmap(norm(force[k, i])))
            for tube, line in enumerate(deformed):
                d = np.asarray(disp[k, tube])[:, cols]
                nodes = ref[tube][:, cols]
                line.set_data(nodes[:, 0] + exaggeration * d[:, 0],
                              nodes[:, 1] + exaggeration * d[:, 1])
        cursor.set_xdata([t_state[k] * 1e3] * 2)
        clock.set_text(f"t = {t_state[k] * 1e3:.3f} ms")
        return views[0][0] + views[1][0]

    update(0)
    return Animated(fig, ax, views[0][0], front, len(t_state), update, ax_s, side)


def write_animation(store_path: str | Path, prefix: str, out: str | Path,
                    progress: bool = False, exaggeration: float = EXAGGERATION) -> Path:
    """Animate the run ``prefix`` (a unique run id prefix) names into ``out`` (.gif),
    written whole (a temporary beside it, renamed); return the file written."""
    if not (np.isfinite(exaggeration) and exaggeration > 0):
        raise AnimationError(f"--exaggeration: expected a positive number, got {exaggeration:g}")
    from matplotlib.animation import FuncAnimation
    from tqdm import tqdm

    from granchain.report.style import pyplot

    path = output_path(out)
    with Store(store_path) as store:
        run = state_run(store, store.resolve(prefix))
    anim = animated(run, exaggeration)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        bar = tqdm(total=anim.frames, unit="frame", disable=not progress, leave=False)
        movie = FuncAnimation(anim.fig, anim.update, frames=anim.frames, blit=False)
        with output_files.replaced(path) as tmp:
            movie.save(tmp, writer=writer(path), dpi=DPI,
                       progress_callback=lambda i, n: bar.update(1))
        bar.close()
    finally:
        pyplot().close(anim.fig)
    return path
