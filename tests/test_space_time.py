"""The space-time diagram: ``granchain plot --space-time`` and the report's space_time figure
draw the stored per-contact forces, cell for cell, with the wave analysis's fitted arrival
line (issue 24 item 3)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from granchain import report
from granchain.assembly import contact_positions
from granchain.config import build_config
from granchain.quantities import AnalysisInputs, contact_force_history, stored_scene
from granchain.report.figures import pyplot
from granchain.report.runs import space_time_run_figure
from granchain.report.space_time import COLORMAP, FORCE_LABEL, NEEDS
from granchain.store import Store, StoreWriter
from granchain.sweep import scene_meta
from granchain_cli.main import cli
from tests.helpers_compare import chain1d_store
from tests.helpers_store import make_store, raw_config, synthetic_result

BEADS = 20


@pytest.fixture(scope="module")
def chain(tmp_path_factory) -> Path:
    """A 20-bead straight chain at chain1d, 14.1 g, 2 ms: every contact's force stored."""
    path = tmp_path_factory.mktemp("space_time") / "chain.h5"
    return chain1d_store(path, "[14.1 g]", f"beads.count={BEADS}", t_end="solver.t_end=2 ms")


def _only_run(path: Path) -> str:
    (rid,) = Store(path).summary["run_id"]
    return str(rid)


def _edges_centres(edges: np.ndarray) -> np.ndarray:
    return 0.5 * (edges[1:] + edges[:-1])


def test_the_image_is_the_stored_contact_forces_cell_for_cell(chain):
    """issue 24 item 3: the panel's image is the run's contact_forces (N, samples x
    contacts) exactly; each cell is centred on its contact c = 0..N and its sample time
    (ms), so the image spans c = -0.5..N + 0.5 and t_0 - dt/2..t_end + dt/2; viridis, one
    colorbar in N, axes and title labelled."""
    rid = _only_run(chain)
    with Store(chain) as s:
        fig = space_time_run_figure(s, [rid])
        run = s.run(rid)
    ax, bar = fig.axes
    (mesh,) = ax.collections
    forces, t = run.arrays["contact_forces"], run.arrays["t"]
    assert forces.shape == (t.size, BEADS + 1)
    np.testing.assert_array_equal(np.asarray(mesh.get_array()).reshape(forces.shape), forces)
    xy = mesh.get_coordinates()  # (rows + 1, columns + 1, 2): time rows, contact columns
    x_edges, y_edges = xy[0, :, 0], xy[:, 0, 1]
    np.testing.assert_allclose(_edges_centres(x_edges), np.arange(BEADS + 1), rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(_edges_centres(y_edges), t * 1e3, rtol=0, atol=1e-12)
    dt_ms = (t[1] - t[0]) * 1e3
    assert (x_edges[0], x_edges[-1]) == (-0.5, BEADS + 0.5)
    np.testing.assert_allclose([y_edges[0], y_edges[-1]],
                               [t[0] * 1e3 - dt_ms / 2, t[-1] * 1e3 + dt_ms / 2], atol=1e-12)
    assert mesh.get_cmap().name == COLORMAP
    assert mesh.norm.vmin <= 0 and mesh.norm.vmax == forces.max()
    assert bar.get_ylabel() == FORCE_LABEL
    assert ax.get_ylabel() == "time since impact t (ms)"
    assert ax.get_xlabel().startswith("contact c (0: striker")
    speed = run.attrs["wave_speed_m_s"]
    assert ax.get_title() == ("straight (Δ = 0), M = 14.1 g (chain1d)\n"
                              f"V = {speed:.4g} m/s (dashed)")
    pyplot().close(fig)


def test_side_by_side_panels_label_once_and_no_text_overlaps(chain):
    """Four panels on a 7 in page in the figures' style, the report's titles (offset and
    level) and ``plot --space-time``'s longer ones (offset, striker, level, wrapped at
    their commas): each panel's title (and the wave speed) inside its own column, no two
    titles overlapping, every text inside the figure; the time axis labelled on the first
    panel only, each panel's contact axis short ("contact c") and the contacts keyed once
    in the figure's title, with what the panels share (the striker)."""
    from granchain.report.space_time import CONTACT_KEY, run_space_time, space_time_figure
    from granchain.report.style import STYLE, WIDTH

    with Store(chain) as s:
        run = s.run(_only_run(chain))
        short = [run_space_time(run, f"Δ = {d} mm, dem-fe") for d in ("11.4", "24.1", "40.5")]
        short.insert(0, run_space_time(run, "straight (Δ = 0), chain1d"))
        long = [run_space_time(run, f"Δ = {d} mm, M = 678 g, replica 3 (dem3d-fe)")
                for d in ("11.4", "24.1", "40.5", "100.5")]
    for panels in (short, long):
        with pyplot().rc_context(STYLE):
            fig, axes = space_time_figure(panels, WIDTH, 3.0,
                                          title="M = 678 g (the heaviest striker)")
            _assert_laid_out(fig, axes)
        assert [ax.get_ylabel() for ax in axes] == ["time since impact t (ms)", "", "", ""]
        assert {ax.get_xlabel() for ax in axes} == {"contact c"}
        assert fig._suptitle.get_text() == (
            f"M = 678 g (the heaviest striker); contact {CONTACT_KEY}")
        pyplot().close(fig)


def _assert_laid_out(fig, axes) -> None:
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    titles = [ax.title.get_window_extent(renderer) for ax in axes]
    for left, right in zip(titles, titles[1:], strict=False):
        assert left.x1 < right.x0  # side by side, apart
    texts = [*titles, fig._suptitle.get_window_extent(renderer),
             *(ax.xaxis.label.get_window_extent(renderer) for ax in axes)]
    for t in texts:
        assert box.x0 <= t.x0 and t.x1 <= box.x1 and box.y0 <= t.y0 and t.y1 <= box.y1


def test_the_fitted_arrival_line_has_slope_one_over_the_stored_wave_speed(chain):
    """issue 24 item 3: the dashed line runs over the interior contacts (5..N - 5), its
    time against the contacts' positions a straight line of slope 1 / wave_speed_m_s (the
    run's stored derived value), through the leading pulse's arrivals."""
    rid = _only_run(chain)
    with Store(chain) as s:
        fig = space_time_run_figure(s, [rid])
        run = s.run(rid)
    (line,) = fig.axes[0].get_lines()
    np.testing.assert_array_equal(line.get_xdata(), np.arange(5, BEADS - 5 + 1))
    position = np.asarray(contact_positions(stored_scene(run.attrs["scene"])))
    seconds = np.asarray(line.get_ydata()) / 1e3
    slope = np.polyfit(position[line.get_xdata()], seconds, 1)[0]
    speed = run.attrs["wave_speed_m_s"]
    assert 300 < speed < 800  # a solitary wave in steel beads at ~0.44 m/s
    assert slope == pytest.approx(1.0 / speed, rel=1e-9)
    # the line passes through the bright line: the leading pulse's peak sample at each
    # interior contact is within one sample of it
    forces, t = run.arrays["contact_forces"], run.arrays["t"]
    for c, t_line in zip(line.get_xdata(), seconds, strict=True):
        g = forces[:, c]
        k = int(np.argmax(g[: int(np.searchsorted(t, t_line + 1e-4))]))
        assert abs(t[k] - t_line) < 0.05e-3
    pyplot().close(fig)


def test_a_run_without_per_contact_forces_is_refused_in_one_line(tmp_path, chain,
                                                                 monkeypatch):
    """issue 24 item 3: --space-time of a run that stores no per-contact force history
    (neither contact_forces nor state histories: a 2-D run stored before the 2-D levels
    stored contact_forces, issue 24 item 2): one line naming the run and what it needs, exit 2;
    --space-time with --quantity: one line; a chain1d run: the figure under reports/."""
    store = make_store(tmp_path / "curved.h5", offsets_mm=(40.5,), masses_g=(14.1,))
    rid = _only_run(store)
    runner = CliRunner()
    r = runner.invoke(cli, ["plot", str(store), rid[:6], "--space-time"], prog_name="granchain")
    assert (r.exit_code, r.output) == (
        2, f"granchain: error: {store}: run {rid} has no per-contact force history: "
           "run it again with this granchain (every level stores contact_forces) or with "
           "solver.state_sample_rate\n")
    assert NEEDS in r.output
    r = runner.invoke(cli, ["plot", str(chain), "x", "--space-time", "--quantity",
                            "sensor_force"], prog_name="granchain")
    assert (r.exit_code, r.output) == (2, "granchain: error: --space-time draws the contact "
                                          "forces: drop --quantity sensor_force\n")
    chain_id = _only_run(chain)
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(cli, ["plot", str(chain), chain_id[:6], "--space-time"],
                      prog_name="granchain")
    expected = Path("reports") / "chain" / f"plot-space-time-{chain_id[:8]}.png"
    assert (r.exit_code, r.output) == (0, f"{expected}\n")
    assert (tmp_path / expected).stat().st_size > 10_000


def test_the_report_draws_it_for_a_chain1d_store_and_not_for_a_2d_store(tmp_path, chain):
    """issue 24 item 3: the report of a chain1d store has space_time.png under its title;
    that of a 2-D store stored without contact_forces (a synthetic one, as stored before
    issue 24 item 2) has neither the figure nor a "not drawn" line for it (an optional
    figure)."""
    written = report.write_report(chain, tmp_path / "chain")
    assert written["space_time"].stat().st_size > 10_000
    md = (tmp_path / "chain" / "report.md").read_text()
    assert "### Space-time diagram, heaviest striker" in md
    assert "![Space-time diagram, heaviest striker](space_time.png)" in md
    curved = make_store(tmp_path / "curved.h5", offsets_mm=(40.5,), masses_g=(14.1, 678.0))
    with pytest.warns(UserWarning, match="no straight run"):  # a store of curved runs only
        written = report.write_report(curved, tmp_path / "curved")
    assert "space_time" not in written
    assert not (tmp_path / "curved" / "space_time.png").exists()
    assert "pace-time" not in (tmp_path / "curved" / "report.md").read_text()


def test_state_histories_are_read_on_their_own_time_base_and_probes_are_not(tmp_path):
    """issue 24 item 3 (item 2: probes no longer): without contact_forces,
    contact_normal_force (solver.state_sample_rate, issue 24 item 1) is read on its time
    base t_state, its columns the contacts 0..N; the contact probes' probe_force columns
    with sensor_force are not a per-contact history (every level stores contact_forces).
    A hand-made store: the panel's image is the stored contact_normal_force on t_state
    exactly."""
    raw = raw_config([40.5], [14.1])
    (scene,) = build_config(raw).scenes
    result = synthetic_result(scene)
    n = scene.beads.count + 1
    t_state = np.arange(41) * 1e-5
    state = np.outer(np.sin(np.pi * t_state / t_state[-1]), np.arange(1.0, n + 1))
    result.histories |= {"t_state": t_state, "contact_normal_force": state}
    result.units |= {"t_state": "s", "contact_normal_force": "N"}
    result.time_bases |= {"contact_normal_force": "t_state"}
    path = tmp_path / "state.h5"
    with StoreWriter(path) as writer:
        writer.write(result, scene.to_json(), json.dumps(raw), scene_meta(scene))
    with Store(path) as s:
        fig = space_time_run_figure(s, [scene.run_id])
        run = s.run(scene.run_id)
    (mesh,) = fig.axes[0].collections
    np.testing.assert_array_equal(np.asarray(mesh.get_array()).reshape(state.shape), state)
    y_edges = mesh.get_coordinates()[:, 0, 1]
    np.testing.assert_allclose(_edges_centres(y_edges), t_state * 1e3, atol=1e-12)
    assert fig.axes[0].get_lines() == []  # no wave fit from state samples (item 2: on t)
    pyplot().close(fig)
    inputs = AnalysisInputs.of_scene(scene)
    found = contact_force_history(run.arrays, inputs, run.time_bases)
    assert found.source == "contact_normal_force" and found.t is run.arrays["t_state"]
    # contact probes on contacts 3 and 7 with the sensor's contact N: not read
    t = result.histories["t"]
    histories = {"t": t, "probe_force": np.column_stack([np.sin(t), np.cos(t)]),
                 "sensor_force": result.histories["sensor_force"]}
    assert contact_force_history(histories, inputs) is None


def test_the_shipped_config_is_the_papers_heaviest_striker():
    """issue 24 item 3 (item 2: no probes needed): configs/space_time.yaml's two scenes are
    configs/paper.yaml's heaviest striker at Δ = 0 and Δ = 40.5 mm in every key but the
    name (every level stores every contact's force, contact_forces)."""
    from granchain.config import load_config

    paper = load_config("configs/paper.yaml").scenes
    heaviest = max(s.striker.mass for s in paper)
    scenes = load_config("configs/space_time.yaml").scenes
    assert [(s.offset, s.striker.mass) for s in scenes] == [(0.0, heaviest), (0.0405, heaviest)]
    for scene in scenes:
        (twin,) = [p for p in paper if (p.offset, p.striker.mass) == (scene.offset, heaviest)]
        ours, theirs = json.loads(scene.to_json()), json.loads(twin.to_json())
        assert {k for k in ours | theirs if ours.get(k) != theirs.get(k)} == {"name"}
