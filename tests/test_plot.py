"""granchain plot STORE RUN_ID...: the figure's lines are the stored histories (issue 16
item 5)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from granchain.report.figures import pyplot
from granchain.report.runs import run_figure
from granchain.store import Store
from granchain_cli.main import cli
from tests.helpers_compare import chain1d_store


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("plot") / "runs.h5"
    chain1d_store(path, "[14.1 g, 678 g]")
    return chain1d_store(path, "[14.1 g]", "contact.alpha_n=0.05")


def _ids(path: Path) -> dict[str, str]:
    """'light', 'heavy', 'light 0.05' -> run id."""
    table = Store(path).summary
    out = {}
    for rid, mass in zip(table["run_id"], table["striker_mass_kg"], strict=True):
        alpha = Store(path).run(rid).scene["contact"]["alpha_n"]
        out[("light" if mass < 0.1 else "heavy") + (" 0.05" if alpha == 0.05 else "")] = rid
    return out


def _lines(ax) -> list:
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def test_overlay_lines_are_the_stored_histories(store):
    """issue 16 item 5: an overlay of runs: each line is its run's t (ms) and sensor force
    (N), sample for sample, labelled by offset, mass and the key the runs differ in."""
    ids = _ids(store)
    chosen = [ids["light"], ids["heavy"], ids["light 0.05"]]
    with Store(store) as s:
        fig = run_figure(s, chosen, "sensor_force")
        runs = [s.run(rid) for rid in chosen]
    (ax,) = fig.axes
    lines = _lines(ax)
    assert [ln.get_label() for ln in lines] == [
        "straight (Δ = 0), M = 14.1 g, contact.alpha_n = 0.01",
        "straight (Δ = 0), M = 678 g, contact.alpha_n = 0.01",
        "straight (Δ = 0), M = 14.1 g, contact.alpha_n = 0.05"]
    for line, run in zip(lines, runs, strict=True):
        np.testing.assert_array_equal(line.get_xdata(), run.arrays["t"] * 1e3)
        np.testing.assert_array_equal(line.get_ydata(), run.arrays["sensor_force"])
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("time since impact t (ms)",
                                                  "sensor force F (N)")
    pyplot().close(fig)


def test_energy_of_one_run_and_of_several(store):
    """issue 16 item 5: --quantity energy: one run, every energy_* history in mJ in one
    panel; several runs, one panel per history with a line per run."""
    ids = _ids(store)
    with Store(store) as s:
        run = s.run(ids["heavy"])
        fig = run_figure(s, [ids["heavy"]], "energy")
        names = sorted(n for n in run.arrays if n.startswith("energy_"))
        lines = _lines(fig.axes[0])
        assert [ln.get_label() for ln in lines] == [n.removeprefix("energy_") for n in names]
        for line, name in zip(lines, names, strict=True):
            np.testing.assert_array_equal(line.get_ydata(), run.arrays[name] * 1e3)
        assert fig.axes[0].get_ylabel() == "energy (mJ)"
        pyplot().close(fig)
        fig = run_figure(s, [ids["light"], ids["heavy"]], "energy")
        panels = [ax for ax in fig.axes if ax.get_visible()]
        assert [ax.get_title() for ax in panels] == [n.removeprefix("energy_") for n in names]
        light = s.run(ids["light"])
        for ax, name in zip(panels, names, strict=True):
            a, b = _lines(ax)
            np.testing.assert_array_equal(a.get_ydata(), light.arrays[name] * 1e3)
            np.testing.assert_array_equal(b.get_ydata(), run.arrays[name] * 1e3)
        pyplot().close(fig)


def test_cli_prefixes_default_path_and_errors(store, tmp_path, monkeypatch):
    """issue 16 item 5: run id prefixes as in show/export, the figure under reports/ by
    default; a history a run does not store, and an unknown prefix: one line, exit 2."""
    ids = _ids(store)
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    r = runner.invoke(cli, ["plot", str(store), ids["light"][:6], ids["heavy"][:6],
                            "--quantity", "striker_force"], prog_name="granchain")
    assert r.exit_code == 0, r.output
    expected = Path("reports") / "runs" / f"plot-striker_force-{ids['light'][:8]}+1.png"
    assert r.output == f"{expected}\n"
    assert (tmp_path / expected).stat().st_size > 10_000
    r = runner.invoke(cli, ["plot", str(store), ids["light"], "--quantity",
                            "guide_deflection", "-o", "x.pdf"], prog_name="granchain")
    assert (r.exit_code, r.output) == (2, f"granchain: error: {store}: run(s) {ids['light']} "
                                          "(model chain1d) store no guide_deflection "
                                          "history\n")
    r = runner.invoke(cli, ["plot", str(store), "zzz"], prog_name="granchain")
    assert r.exit_code == 2
    assert r.output.startswith(f"granchain: error: {store}: no run id starts with 'zzz'")
    r = runner.invoke(cli, ["plot", str(store), ids["light"], "-o", "fig.pdf"],
                      prog_name="granchain")
    assert r.exit_code == 0 and (tmp_path / "fig.pdf").read_bytes()[:5] == b"%PDF-"


def test_an_unknown_figure_suffix_is_refused_with_the_formats_matplotlib_writes(
        store, tmp_path, monkeypatch):
    """issue 22 item 7: `plot -o x.jpgx` (it raised ValueError) is refused in one line
    naming the file, the formats matplotlib writes and the suffix given, exit 2, before the
    store is read (a run id that does not exist is not reached) and with nothing written."""
    from matplotlib.backend_bases import FigureCanvasBase

    monkeypatch.chdir(tmp_path)
    formats = ", ".join(f".{f}" for f in sorted(FigureCanvasBase.get_supported_filetypes()))
    assert ".png" in formats and ".pdf" in formats and ".svg" in formats
    for run in (_ids(store)["light"], "zzz"):
        r = CliRunner().invoke(cli, ["plot", str(store), run, "-o", "x.jpgx"],
                               prog_name="granchain")
        assert (r.exit_code, r.stdout) == (2, "")
        assert r.stderr == (f"granchain: error: -o x.jpgx: expected a figure file ending in "
                            f"one of {formats} (the formats matplotlib writes), got .jpgx\n")
    assert list(tmp_path.iterdir()) == []


def test_the_path_printed_is_the_path_written(store, tmp_path, monkeypatch):
    """issue 22 item 7: `-o fig` (no suffix) was saved by matplotlib as fig.png while
    `fig` was printed: now fig.png is written and printed; an upper-case suffix keeps its
    name and its format; nothing else (no temporary) is left beside it."""
    monkeypatch.chdir(tmp_path)
    light = _ids(store)["light"]
    for given, written, magic in (("fig", "fig.png", b"\x89PNG"), ("F.SVG", "F.SVG", b"<?xml"),
                                  ("sub/f.jpeg", "sub/f.jpeg", b"\xff\xd8\xff")):
        r = CliRunner().invoke(cli, ["plot", str(store), light, "-o", given],
                               prog_name="granchain")
        assert (r.exit_code, r.stdout) == (0, f"{written}\n"), r.output
        assert (tmp_path / written).read_bytes()[:len(magic)] == magic
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == \
        ["F.SVG", "fig.png", "sub", "sub/f.jpeg"]


STUDY = """\
name: study
offsets: [0 mm]
striker: {masses: [14.1 g]}
solver: {model: chain1d, t_end: 3 ms}
matrix:
  contact.alpha_n: [0.01, 0.05]
matrix_zip:
  - {beads.count: [5, 7], striker.drop_height: [1 cm, 2 cm]}
"""


def test_legends_carry_the_axis_and_zip_values(tmp_path):
    """issue 22 item 7: the runs of a study differ in their axis keys, not only in offset
    and mass; each legend entry names the axis and zip values that differ among the runs
    drawn (it gave four identical labels, told apart by run ids only), one run's all."""
    from granchain.config import load_config
    from granchain.executors import SerialExecutor
    from granchain.sweep import run_sweep

    config = tmp_path / "study.yaml"
    config.write_text(STUDY)
    path = tmp_path / "study.h5"
    run_sweep(load_config(config), path, SerialExecutor())
    with Store(path) as s:
        axes = {rid: json.loads(s.run(rid).attrs["axes"]) for rid in s.run_ids()}
        chosen = sorted(axes, key=lambda rid: (axes[rid]["contact.alpha_n"],
                                               axes[rid]["beads.count"]))
        fig = run_figure(s, chosen, "sensor_force")
        labels = [ln.get_label() for ln in _lines(fig.axes[0])]
        pyplot().close(fig)
        assert labels == [
            f"straight (Δ = 0), M = 14.1 g, contact.alpha_n = {a}, beads.count = {n}, "
            f"striker.drop_height = {h} m"
            for a, n, h in ((0.01, 5, 0.01), (0.01, 7, 0.02), (0.05, 5, 0.01),
                            (0.05, 7, 0.02))]
        same_alpha = chosen[:2]  # contact.alpha_n 0.01 both: only the zip group differs
        fig = run_figure(s, same_alpha, "sensor_force")
        assert [ln.get_label() for ln in _lines(fig.axes[0])] == [
            "straight (Δ = 0), M = 14.1 g, beads.count = 5, striker.drop_height = 0.01 m",
            "straight (Δ = 0), M = 14.1 g, beads.count = 7, striker.drop_height = 0.02 m"]
        pyplot().close(fig)
        fig = run_figure(s, chosen[:1], "sensor_force")
        assert [ln.get_label() for ln in _lines(fig.axes[0])] == [labels[0]]
        pyplot().close(fig)
