"""The speed/accuracy ladder: errors fall at the integrator's order; the Pareto front is right."""

from __future__ import annotations

import numpy as np
import pytest

from granchain.converge import ladder, pareto_front, run_ladder
from tests.conftest import make_scene


def test_dt_ladder_errors_fall_at_second_order_against_the_dopri5_reference():
    # Undamped: Verlet's second order shows cleanly. (With Tsuji damping the d^(1/4) term
    # is not smooth where a contact opens, and errors of ~1e-7 fall at first order:
    # docs/accuracy.md.)
    table = run_ladder(make_scene({"contact.alpha_n": 0.0}, mass=113e-3), axes=("dt", "rtol"))
    assert (table["status"] == "ok").all()
    ref = table[table["reference"]]
    assert list(ref["setting"]) == ["dopri5 rtol 1e-11"]
    dt = table[table["axis"] == "dt"].iloc[:5]  # dt_safety 4 ... 1/4: well above roundoff
    for q in ("err_peak_force_N", "err_impulse_Ns"):
        err = dt[q].to_numpy()
        orders = np.log2(err[:-1] / err[1:])
        assert np.all((orders > 1.7) & (orders < 2.3)), (q, orders)


def test_default_settings_are_converged_with_damping_on():
    table = run_ladder(make_scene({}, mass=113e-3), axes=("dt", "rtol"))
    default = table[table["default"]].iloc[0]
    assert default["setting"] == "verlet dt x1"
    assert default["err_max"] < 1e-5
    coarse = table[table["setting"] == "verlet dt x4"].iloc[0]
    assert coarse["err_max"] > default["err_max"]


def test_pareto_front_keeps_only_undominated_points():
    cost = np.array([1.0, 2.0, 3.0, 2.5, 4.0])
    error = np.array([1e-2, 1e-3, 1e-4, 1e-2, 1e-4])
    front = pareto_front(cost, error, np.ones(5, dtype=bool))
    assert list(front) == [True, True, True, False, False]


def test_sensitivity_floor_follows_hertz_scaling_and_stays_off_the_front():
    # gravity off: the damped Hertz chain is scale-invariant, so a speed x (1 + e) moves the
    # peak force by (6/5) e and the momentum by e (tests/test_replicas.py has the argument)
    table = run_ladder(make_scene({"gravity": 0.0, "striker.impact_velocity": 0.443},
                                  mass=14.1e-3), axes=("dt", "perturb"))
    floor = table[table["axis"] == "perturb"].set_index("setting")
    assert floor.loc["unperturbed", "reference"]
    big = floor.loc["impact speed x(1+1e-06)"]
    assert big["err_peak_force_N"] == pytest.approx(1.2e-6, rel=0.1)
    assert big["err_impulse_Ns"] == pytest.approx(1e-6, rel=0.05)
    assert floor.loc["impact speed x(1+1e-09)", "err_impulse_Ns"] < 1e-8
    assert not floor["pareto"].any()


def test_chosen_tolerances_set_the_reference_and_errors_fall_with_them():
    table = run_ladder(make_scene({}, mass=113e-3), axes=("rtol",), rtols=(1e-5, 1e-9, 1e-7))
    assert list(table["setting"]) == ["dopri5 rtol 1e-05", "dopri5 rtol 1e-07",
                                      "dopri5 rtol 1e-09"]
    assert list(table["reference"]) == [False, False, True]
    err = table["err_peak_force_N"].to_numpy()
    assert err[0] > err[1] > err[2] == 0.0


def test_takahashi_imada_rungs_beat_verlet_at_equal_steps_on_chain1d_only():
    table = run_ladder(make_scene({"contact.alpha_n": 0.0}, mass=113e-3),
                       axes=("dt", "ti", "rtol"))
    assert (table["status"] == "ok").all()
    rows = table.set_index("setting")
    for f in ("4", "2"):  # the same dt, the same number of steps
        ti, verlet = rows.loc[f"takahashi-imada dt x{f}"], rows.loc[f"verlet dt x{f}"]
        assert ti["n_steps"] == verlet["n_steps"]
        assert ti["err_peak_force_N"] < verlet["err_peak_force_N"] / 5
        assert ti["energy_error_rel"] < verlet["energy_error_rel"] / 5
    assert not rows.loc["takahashi-imada dt x1", "default"]  # the default is Verlet
    curved = make_scene({"offsets": ["40.5 mm"], "guides.rigid": True}, mass=113e-3)
    assert ladder(curved, axes=("ti",)) == []  # a dem level: no stiffness-matrix scheme


@pytest.mark.parametrize("overrides, axes", [
    ({}, ["dt", "ti", "rtol", "model", "perturb"]),
    ({"offsets": ["11.4 mm"], "guides.rigid": True}, ["dt", "rtol", "perturb"]),
    ({"offsets": ["11.4 mm"]}, ["dt", "rtol", "slow", "mesh", "perturb"]),
    # issue 26 item 3: the four-tube holder in the plane is dem-fe's and dem3d-fe's
    ({"offsets": ["11.4 mm"], "guides.tubes_per_side": 2, "guides.tube_angle": "45 deg"},
     ["dt", "rtol", "slow", "mesh", "model", "perturb"]),
])
def test_ladder_axes_follow_the_registered_integrators_and_levels(overrides, axes):
    # straight: chain1d runs takahashi_imada and every level holds the scene; curved: only the
    # 2-D level of the guides' kind holds it, and only dem-fe has a guide mesh
    rungs = ladder(make_scene(overrides, mass=113e-3))
    assert list(dict.fromkeys(r.axis for r in rungs)) == axes
    model = [r for r in rungs if r.axis == "model"]
    assert [(r.label, r.is_default, r.is_reference) for r in model] in (
        [], [("chain1d", True, False), ("dem2d", False, False), ("dem-fe", False, True)],
        [("dem-fe", True, False), ("dem3d-fe", False, True)])
    assert sum(r.is_reference for r in rungs if r.axis in ("dt", "ti", "rtol")) == 2


def _refused(tmp_path, *options: str) -> list[str]:
    """converge configs/smoke.yaml with ``options``: its output lines, after asserting exit 2
    and that no output folder was made (refused before anything runs)."""
    from click.testing import CliRunner

    from granchain_cli.main import cli

    out = tmp_path / "converge"
    r = CliRunner().invoke(cli, ["converge", "configs/smoke.yaml", *options, "-o", str(out)])
    assert r.exit_code == 2, r.output
    assert not out.exists()
    return r.output.strip().splitlines()


@pytest.mark.parametrize("axes", ["", " , ", "dt,foo"])
def test_converge_refuses_an_empty_or_unknown_axes_list_in_one_line(axes, tmp_path):
    """An empty --axes (or only commas) ran no rung and died in a pandas KeyError on the
    empty table; now it is refused like an unknown axis name: one line, exit 2, no folder."""
    got = "foo" if "foo" in axes else axes
    assert _refused(tmp_path, "--axes", axes) == [
        "granchain: error: --axes: expected names from dt, ti, rtol, slow, mesh, model, "
        f"perturb, got {got!r}"]


@pytest.mark.parametrize("axes", ["slow", "mesh,slow"])
def test_converge_with_no_axis_for_the_scenes_level_is_one_line(axes, tmp_path):
    """--axes slow (or mesh) on chain1d scenes, whose level has neither: no rung ran and
    the empty table died in a pandas KeyError (a traceback, exit 1). Now one line naming
    the axes the level has, exit 2, before the folder is made."""
    assert _refused(tmp_path, "--axes", axes) == [
        "granchain: error: --axes: expected an axis with rungs at the scenes' level "
        f"(chain1d: dt, ti, rtol, model, perturb), got {axes!r}"]


def test_an_axis_without_its_reference_gets_the_time_axes_reference():
    """--axes ti alone (or slow alone) had no reference rung: every error NaN, an empty
    figure. The ladder now appends the time axes' reference, the finest DOPRI5 rung, as it
    is when the rtol axis runs: Takahashi-Imada's errors against it are finite and fall
    with every smaller dt, by more than 1e3 over its six rungs (undamped; measured 3.0e-6 at
    dt x24 to 1.7e-9 at x1, as with the rtol axis run: the same reference)."""
    table = run_ladder(make_scene({"contact.alpha_n": 0.0}, mass=113e-3), axes=("ti",))
    assert (table["status"] == "ok").all()
    assert list(table.loc[table["reference"], "setting"]) == ["dopri5 rtol 1e-11"]
    ti = table[table["axis"] == "ti"]
    err = ti["err_peak_force_N"].to_numpy()
    assert np.isfinite(err).all()
    assert np.all(np.diff(err) < 0) and err[0] > 1e3 * err[-1], err
    curved = make_scene({"offsets": ["11.4 mm"]}, mass=113e-3)
    rungs = ladder(curved, axes=("slow",))
    assert [r.axis for r in rungs] == ["slow"] * 4 + ["rtol"]
    assert rungs[-1].is_reference and rungs[-1].label == "dopri5 rtol 1e-11"


@pytest.mark.parametrize("rtols", ["1,1e-6", "2", "1e-6,0"])
def test_converge_refuses_tolerances_outside_0_1_in_one_line(rtols, tmp_path):
    """A relative tolerance of 1 or more ran rungs that all failed; refused before anything
    runs (solver.rtol likewise, at load: a fraction in (0, 1))."""
    from granchain.config import ConfigError

    assert _refused(tmp_path, "--rtols", rtols) == [
        "granchain: error: --rtols: expected relative tolerances in (0, 1) separated by "
        f"commas, got {rtols!r}"]
    with pytest.raises(ConfigError, match=r"solver.rtol: expected a fraction in \(0, 1\)"):
        make_scene({"solver.rtol": 1.0}, mass=113e-3)


def test_a_scene_named_twice_by_only_runs_once(tmp_path):
    """--only 0 --only 0 ran the ladder twice and wrote each rung twice to converge.csv; a
    scene is now picked once, so the table has one row per rung and its errors are the
    rungs' against their own reference (the finest tolerance: 0)."""
    import pandas as pd
    from click.testing import CliRunner

    from granchain_cli.main import cli

    out = tmp_path / "converge"
    r = CliRunner().invoke(cli, ["converge", "configs/smoke.yaml", "--only", "0", "--only", "0",
                                 "--axes", "rtol", "--rtols", "1e-6,1e-8", "-o", str(out)])
    assert r.exit_code == 0, r.output
    table = pd.read_csv(out / "converge.csv")
    assert list(table["setting"]) == ["dopri5 rtol 1e-06", "dopri5 rtol 1e-08"]
    assert table["err_peak_force_N"].iloc[1] == 0.0 < table["err_peak_force_N"].iloc[0]
