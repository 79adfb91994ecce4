"""granchain animate (issue 24 item 4): the frames show the stored state."""

from __future__ import annotations

import json
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib import colormaps
from PIL import Image, ImageSequence
from scipy import ndimage

from granchain.models.base import simulate
from granchain.report.animation import animated, bead_forces
from granchain.store import Store, StoreWriter
from granchain.sweep import scene_meta
from granchain_cli.main import cli
from tests.scenes import reduced_scene

CASES = {"chain1d": dict(beads__count=8, solver__t_end="1 ms", solver__state_sample_rate="20 kHz"),
         "dem2d": dict(solver__t_end="0.3 ms", solver__state_sample_rate="20 kHz"),
         "dem-fe": dict(solver__t_end="0.2 ms", solver__state_sample_rate="20 kHz"),
         "dem3d-fe": dict(solver__t_end="0.2 ms", solver__state_sample_rate="20 kHz",
                          beads__out_of_plane__amplitude="0.1 mm")}


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> tuple[Path, dict[str, str]]:
    path = tmp_path_factory.mktemp("animate") / "runs.h5"
    ids = {}
    with StoreWriter(path) as writer:
        for level, overrides in CASES.items():
            scene = reduced_scene(level, **overrides)
            writer.write(simulate(scene), scene.to_json(), json.dumps({"level": level}),
                         scene_meta(scene))
            ids[level] = scene.run_id
        plain = reduced_scene("chain1d")
        writer.write(simulate(plain), plain.to_json(), json.dumps({"level": "plain"}),
                     scene_meta(plain))
        ids["plain"] = plain.run_id
    return path, ids


def _disc_centres(frame: Image.Image, height: int, box) -> np.ndarray:
    """The centres (x, y up, px) and sizes of the saturated discs (the beads) inside the
    bead axes' pixel box ``box`` of ``frame``."""
    rgb = np.asarray(frame.convert("RGB")).astype(float)
    chroma = rgb.max(axis=2) - rgb.min(axis=2)
    rows = height - np.arange(rgb.shape[0])[:, None]
    cols = np.arange(rgb.shape[1])[None, :]
    chroma[~((cols > box.x0) & (cols < box.x1) & (rows > box.y0) & (rows < box.y1))] = 0
    luma = rgb @ np.array([0.299, 0.587, 0.114])  # full resolution in H.264's 4:2:0
    disc = (chroma > 40) & (luma < 235)  # coloured, and not the white edge
    # eroded by a pixel: an MP4's blur can bridge the white edge parting two beads
    labels, n = ndimage.label(ndimage.binary_erosion(disc, iterations=2))
    centres = np.array(ndimage.center_of_mass(np.ones_like(labels), labels, range(1, n + 1)))
    sizes = ndimage.sum(np.ones_like(labels), labels, range(1, n + 1))
    return np.column_stack([centres[:, 1], height - centres[:, 0]]), sizes


def _frames(out: Path) -> list[Image.Image]:
    if out.suffix == ".gif":
        return [f.copy() for f in ImageSequence.Iterator(Image.open(out))]
    reader = imageio_ffmpeg.read_frames(str(out))  # the pinned wheel's ffmpeg decodes it
    size = next(reader)["size"]
    return [Image.frombytes("RGB", size, bytes(f)) for f in reader]


# the largest colour difference (0..1) a frame's encoding leaves: a GIF's 256-colour
# palette, an H.264 MP4's lossy 4:2:0 chroma
TOLERANCE = {".gif": 0.06, ".mp4": 0.12}


@pytest.mark.parametrize("level,suffix", [("chain1d", ".gif"), ("dem2d", ".gif"),
                                          ("chain1d", ".mp4"), ("dem3d-fe", ".gif")])
def test_the_frames_show_the_stored_bead_positions(store, tmp_path, level, suffix):
    """issue 24 item 4: the GIF (and the MP4) has one frame per t_state sample, and in each
    frame every bead's disc is centred (within 1.5 px) where bead_position at that t_state
    maps through the axes' transform, filled with viridis at its larger contact force then."""
    path, ids = store
    out = tmp_path / f"{level}{suffix}"
    r = CliRunner().invoke(cli, ["animate", str(path), ids[level][:10], "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert r.output.strip() == str(out)
    with Store(path) as s:
        run = s.run(ids[level])
    anim = animated(run)
    width, height = anim.fig.canvas.get_width_height()
    frames = _frames(out)
    assert len(frames) == anim.frames == run.arrays["t_state"].shape[0] > 2
    n = anim.centres.shape[1]
    for k in (0, anim.frames // 2, anim.frames - 1):
        anim.update(k)
        anim.fig.canvas.draw()  # the equal aspect is applied as the frame is drawn
        expected = anim.ax.transData.transform(anim.centres[k])
        found, sizes = _disc_centres(frames[k], height, anim.ax.bbox)
        big = found[sizes > 0.5 * np.median(sizes)]
        assert len(big) == n
        rgb = np.asarray(frames[k].convert("RGB")).astype(float)
        # the state samples' rows of contact_forces (every level; issue 24 item 2)
        rows = np.searchsorted(run.arrays["t"], run.arrays["t_state"])
        force = bead_forces(run.arrays["contact_forces"][rows])
        cmap, top = colormaps["viridis"], force.max()
        for i, e in enumerate(expected):
            assert np.min(np.hypot(*(big - e).T)) < 1.5
            # its fill: the colour of its larger contact force at this frame's t_state
            colour = rgb[int(round(height - e[1])), int(round(e[0]))] / 255
            want = np.asarray(cmap(force[k, i] / top))[:3]
            assert np.abs(colour - want).max() < TOLERANCE[suffix]
    assert frames[0].size == (width, height)


def test_bead_forces_are_the_larger_of_the_two_contacts():
    """issue 24 item 4: bead i's colour is max(contact i-1, contact i)."""
    normal = np.array([[1.0, 5.0, 2.0, 0.0]])
    assert bead_forces(normal).tolist() == [[5.0, 5.0, 2.0]]


def test_dem_fe_draws_the_guides_deformed(store):
    """issue 24 item 4: dem-fe's guide lines are the reference nodes + 20 x the stored
    guide_displacement at the frame, and the factor is written on the frame."""
    path, ids = store
    with Store(path) as s:
        run = s.run(ids["dem-fe"])
    anim = animated(run)
    k = anim.frames - 1
    anim.update(k)
    lines = [ln for ln in anim.ax.lines if ln.get_color() == "k"]
    assert len(lines) == 2
    disp = run.arrays["guide_displacement"][k]
    grey = [ln for ln in anim.ax.lines if ln.get_color() == "0.75"]
    for g in range(2):
        np.testing.assert_allclose(lines[g].get_xdata(),
                                   grey[g].get_xdata() + 20 * disp[g, :, 0], rtol=0, atol=1e-15)
    assert any(t.get_text() == "guide displacement ×20" for t in anim.ax.texts)


def test_the_refusals_are_one_line(store, tmp_path):
    """issue 24 item 4: no state histories, an unknown run, a suffix other than .gif or
    .mp4, an exaggeration not positive: one line, exit 2, no file."""
    path, ids = store
    runner = CliRunner()
    r = runner.invoke(cli, ["animate", str(path), ids["plain"][:10], "-o", str(tmp_path / "a.gif")])
    assert r.exit_code == 2
    assert r.output.strip().endswith(
        f"run {ids['plain']} has no state histories: sweep it with solver.state_sample_rate "
        "set, e.g. --set solver.state_sample_rate=100kHz")
    r = runner.invoke(cli, ["animate", str(path), "zzzz", "-o", str(tmp_path / "a.gif")])
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1
    assert "zzzz" in r.output
    chain = ids["chain1d"][:10]
    r = runner.invoke(cli, ["animate", str(path), chain, "-o", str(tmp_path / "a.png")])
    assert r.exit_code == 2
    assert r.output.strip().endswith(f"-o {tmp_path / 'a.png'}: expected a file ending in .gif "
                                     "or .mp4, got .png")
    r = runner.invoke(cli, ["animate", str(path), chain, "-o", str(tmp_path / "a.gif"),
                            "--exaggeration", "0"])
    assert r.exit_code == 2
    assert r.output.strip().endswith("--exaggeration: expected a positive number, got 0")
    assert not list(tmp_path.iterdir())


def test_dem3d_fe_is_drawn_from_the_front_and_the_side(store):
    """issue 26 item 4: a dem3d-fe run's frame has a front view (x, y) and a side view
    (z, y): each bead's disc at its stored (x, y) and (z, y), and in both views each of the
    four tubes' centre lines the reference (geometry3d's holder) + 20 x the stored
    tube_displacement at the frame."""
    from granchain.report.animation import tube_lines
    from granchain.scene import from_dict

    path, ids = store
    with Store(path) as s:
        run = s.run(ids["dem3d-fe"])
    anim = animated(run)
    k = anim.frames - 1
    anim.update(k)
    pos = run.arrays["bead_position"][k]
    assert np.array_equal([c.center for c in anim.ax.patches], pos[:, [0, 1]])
    assert np.array_equal([c.center for c in anim.side_ax.patches], pos[:, [2, 1]])
    assert np.ptp(pos[:, 2]) > 1e-5  # the imperfection: the side view is not a line
    ref = tube_lines(from_dict(run.scene))
    disp = run.arrays["tube_displacement"][k]
    assert len(ref) == disp.shape[0] == 4
    for axis, cols in ((anim.ax, [0, 1]), (anim.side_ax, [2, 1])):
        deformed = [ln for ln in axis.lines if ln.get_color() == "k"]
        assert len(deformed) == 4
        for tube, line in enumerate(deformed):
            want = ref[tube][:, cols] + 20 * disp[tube][:, cols]
            np.testing.assert_allclose(np.column_stack(line.get_data()), want, rtol=0,
                                       atol=1e-15)
    assert np.abs(disp).max() > 0.0


def test_a_failed_run_is_named_as_failed_not_as_missing_its_state(tmp_path):
    """A failed run has no histories at all: its refusal says so with its error, as plot's
    and export's do, not "sweep it with solver.state_sample_rate set" (which it may have)."""
    from tests.helpers_store import FAILED_ERROR, make_store

    path = make_store(tmp_path / "f.h5", (0.0,), (14.1,), failed=[(0.0, 14.1)])
    with Store(path) as s:
        (rid,) = s.run_attrs()
    r = CliRunner().invoke(cli, ["animate", str(path), rid[:8], "-o", str(tmp_path / "a.gif")])
    assert r.exit_code == 2
    assert r.output.strip().splitlines() == [
        f"granchain: error: {path}: run {rid} stores no time histories (status failed: "
        f"{FAILED_ERROR})"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.h5", "f.h5.lock", "f.h5.shards"]
