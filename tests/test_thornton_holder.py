"""Thornton's law in a tube holder (issue 23 item 2; docs/model.md section 15): n tubes per
side at +-theta, each overlapped by c delta (c = cos theta), their forces summed and
projected on the bending plane, F_plane(delta) = n c F_tube(c delta). For Thornton this is
again a Thornton law, R' = R*/c, E' = n c^3 E*, p_y' = n c^3 p_y (the law's twin,
contact_laws.NormalLaw.tube_holder, builds it; the assembly's bead-guide rows hold it)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain.assembly import LAW_HERTZ_A, LAW_TSUJI, NORMAL_LAW, assemble, yield_pressure
from granchain.config import apply_overrides, build_config
from granchain.contact_laws import (
    HERTZ_LAW,
    PARAM_YIELD_OVERLAP,
    THORNTON,
    THORNTON_LAW,
)
from granchain.core.normal_law import LAW_STATE, normal_force, plastic_work
from granchain.models import dem
from granchain.models.base import guide_laws
from granchain.scene import impact_energy
from tests.scenes import TUBES, reduced_scene

# one tube's contact: a 440C bead (R = 5 mm, lambda R) on a PTFE tube, its Tsuji damping on
R_EFF, E_EFF, M_EFF, ALPHA, P_Y = 0.656 * 5e-3, 0.52e9, 4.1e-3, 0.05, 18.2e6
HOLDERS = [(2, 20.0), (2, 45.0), (4, 45.0), (6, 70.0)]  # (tubes per side, theta in deg)


def _tube_and_plane(n: int, theta_deg: float) -> tuple[np.ndarray, np.ndarray, float]:
    c = math.cos(math.radians(theta_deg))
    tube = THORNTON_LAW.params(R_EFF, E_EFF, M_EFF, ALPHA, P_Y)
    return tube, THORNTON_LAW.tube_holder(tube, n, c), c


@pytest.mark.parametrize(("n", "theta"), HOLDERS)
def test_the_holders_thornton_law_is_n_c_times_the_tubes_at_c_delta(n, theta):
    """issue 23 item 2: the projected law's force against the in-plane overlap, on loading
    (Hertz below yield, the plastic line past it) and on unloading from a plastic overlap
    (its twin's unloading curve), equals n c F_tube(c delta) of the tube's own Thornton law
    within 1e-12; so does its work to an overlap (n times the tube's: the energies the
    account sums). Its yield overlap is the tube's over c."""
    tube, plane, c = _tube_and_plane(n, theta)
    d_y = plane[PARAM_YIELD_OVERLAP]
    assert d_y == pytest.approx(tube[PARAM_YIELD_OVERLAP] / c, rel=1e-14, abs=0.0)
    law = THORNTON_LAW
    for delta in np.geomspace(0.05 * d_y, 30.0 * d_y, 41):
        want = n * c * law.force_at_overlap(tube, c * delta)
        assert law.force_at_overlap(plane, delta) == pytest.approx(want, rel=1e-12, abs=0.0)
        assert law.work_at_overlap(plane, delta) == pytest.approx(
            n * law.work_at_overlap(tube, c * delta), rel=1e-12, abs=0.0)
    d_max = 12.0 * d_y  # well past yield: the unloading curve about the plastic radius
    _f_m, d_p, _r_p = law.unloading(plane, d_max)
    assert d_p == pytest.approx(law.unloading(tube, c * d_max)[1] / c, rel=1e-12, abs=0.0)
    assert d_p > 0.5 * d_max  # plastic: most of the overlap stays
    for delta in np.linspace(d_p + 1e-3 * (d_max - d_p), d_max, 25):
        want = n * c * law.unloading_force(tube, c * d_max, c * delta)
        assert law.unloading_force(plane, d_max, delta) == pytest.approx(want, rel=1e-12, abs=0.0)


@pytest.mark.parametrize(("n", "theta"), HOLDERS)
def test_the_kernels_law_on_the_holders_row_is_n_c_times_the_tubes(n, theta):
    """issue 23 item 2: the kernels' entry (core/normal_law.normal_force) on the projected
    row, loaded past yield and unloaded with the overlap's rate, gives n c times the tube's
    applied force (Tsuji's damping included: n c^(9/4) gamma) and elastic force at c delta,
    its stiffness n c^2 times, its stored energy and its plastic work n times, within
    1e-12 (one path per row, each state row advanced by the kernel)."""
    tube, plane, c = _tube_and_plane(n, theta)
    d_y = plane[PARAM_YIELD_OVERLAP]
    s_plane, s_tube = np.zeros(LAW_STATE), np.zeros(LAW_STATE)
    rate = 0.01  # m/s, closing then opening
    path = [(d, rate) for d in np.linspace(0.1 * d_y, 8.0 * d_y, 30)]
    path += [(d, -rate) for d in np.linspace(8.0 * d_y, 5.5 * d_y, 20)[1:]]
    checked_unloading = False
    for delta, d_dot in path:
        f, f_el, k, e = normal_force(THORNTON, plane, s_plane, delta, d_dot)
        g, g_el, kt, et = normal_force(THORNTON, tube, s_tube, c * delta, c * d_dot)
        if g_el == 0.0:  # parted on unloading: both
            assert f_el == 0.0
            continue
        checked_unloading |= d_dot < 0.0
        assert f == pytest.approx(n * c * g, rel=1e-12, abs=0.0)
        assert f_el == pytest.approx(n * c * g_el, rel=1e-12, abs=0.0)
        assert k == pytest.approx(n * c * c * kt, rel=1e-12, abs=0.0)
        assert e == pytest.approx(n * et, rel=1e-12, abs=0.0)
        assert plastic_work(THORNTON, plane, s_plane) == pytest.approx(
            n * plastic_work(THORNTON, tube, s_tube), rel=1e-12, abs=0.0)
    assert checked_unloading
    assert plastic_work(THORNTON, plane, s_plane) > 0.0


@pytest.mark.parametrize("law", [HERTZ_LAW, THORNTON_LAW], ids=["hertz", "thornton"])
def test_one_tube_in_the_plane_is_the_tubes_own_law_bit_for_bit(law):
    """issue 23 item 2: with theta = 0 and n = 1 the holder's projection leaves the row as it
    is, bit for bit; and the assembly's bead-guide rows of a one-tube Thornton scene are the
    twin's row of each contact's own R*, E* and m*, exactly (the path the kernels read)."""
    row = law.params(R_EFF, E_EFF, M_EFF, ALPHA, P_Y if law.needs_yield_pressure else None)
    assert np.array_equal(law.tube_holder(row, 1, 1.0), row)
    scene = reduced_scene("dem-fe", contact__normal_law__steel_guide=law.name)
    x = assemble(scene)
    p_y = yield_pressure(scene, "steel_guide") if law.needs_yield_pressure else None
    for r in range(x.guide.start, x.guide.stop):
        own = law.params(float(x.r_eff[r]), float(x.e_eff[r]), float(x.m_eff[r]),
                         scene.contact.damping("steel_guide")[0], p_y)
        assert np.array_equal(x.params[r, NORMAL_LAW], own)
        assert x.law[r] == law.law_id
    explicit = reduced_scene("dem-fe", contact__normal_law__steel_guide=law.name,
                             guides__tubes_per_side=1, guides__tube_angle=0)
    a, b = guide_laws(scene, 2), guide_laws(explicit, 2)
    if law is HERTZ_LAW:
        assert a is None and b is None  # Hertz: the kernels' Hertz loop alone
    else:
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_the_assemblys_holder_rows_are_the_twins_projection():
    """issue 23 item 2: the assembly builds a holder's bead-guide rows with the twin's
    projection (one place), so they equal tube_holder of the tube's own row exactly; its
    law id is Thornton's; models.base.guide_laws hands the kernels those rows, one per
    bead and guide line."""
    scene = reduced_scene("dem-fe", contact__normal_law__steel_guide="thornton", **{
        k.replace(".", "__"): v for k, v in TUBES.items()})
    x = assemble(scene)
    g = scene.guides
    p_y = yield_pressure(scene, "steel_guide")
    alpha = scene.contact.damping("steel_guide")[0]
    for r in range(x.guide.start, x.guide.stop):
        tube = THORNTON_LAW.params(float(x.r_eff[r]), float(x.e_eff[r]), float(x.m_eff[r]),
                                   alpha, p_y)
        assert np.array_equal(x.params[r, NORMAL_LAW],
                              THORNTON_LAW.tube_holder(tube, g.tubes_per_side, g.tube_cos))
    ids, rows = guide_laws(scene, 2)
    assert (ids == THORNTON).all()
    assert np.array_equal(rows, np.repeat(x.params[x.guide, NORMAL_LAW], 2, axis=0))


def test_the_holder_the_config_refused_loads():
    """issue 23 item 2: the paper's curved chain with Thornton on the bead-guide role in 2
    tubes per side at 45 deg, refused before (its tube laws were summed as Hertz's), loads,
    with the one warning of each tube's yield force and its in-plane force."""
    raw = {"offsets": [0.0405]}
    scene = build_config(apply_overrides(raw, (
        "contact.normal_law.steel_guide=thornton", "guides.tubes_per_side=2",
        "guides.tube_angle=45 deg"))).scenes[0]
    assert scene.contact.law("steel_guide") == "thornton"
    (warning,) = [w for w in scene.warnings if "steel_guide" in w]
    assert warning.startswith("contact.normal_law thornton on steel_guide: each tube's contact "
                              "(2 per side at 45 deg) yields at 3.6 N (p_y = 18.2 MPa), an "
                              "in-plane bead-guide force of 5.09 N")


def test_on_dem3d_fe_the_warning_gives_each_tubes_own_yield_force():
    """issue 26 item 4: the same holder at dem3d-fe (guides.out_of_plane: free) warns of each
    tube's own yield force, from the exact R_eq its law runs with (3.58 N: lambda 0.6546
    against the projection's 0.656), and of no in-plane force (the 3-D holder has no
    projected contact)."""
    raw = {"offsets": [0.0405]}
    scene = build_config(apply_overrides(raw, (
        "contact.normal_law.steel_guide=thornton", "guides.tubes_per_side=2",
        "guides.tube_angle=45 deg", "guides.out_of_plane=free"))).scenes[0]
    (warning,) = [w for w in scene.warnings if "steel_guide" in w]
    assert warning.startswith("contact.normal_law thornton on steel_guide: each tube's contact "
                              "(2 per side at 45 deg) yields at 3.58 N (p_y = 18.2 MPa), far "
                              "below the chain's forces")
    assert "in-plane" not in warning


def test_thornton_in_a_tube_holder_yields_and_closes_the_account():
    """issue 23 item 2: the reduced curved chain in soft guides held by 2 tubes per side at
    45 deg runs with Thornton on the bead-guide role (no longer refused; the config warns at
    what force each tube's contact yields and what in-plane force that is): its bead-guide
    contacts pass the projected yield overlap, the plastic channel
    ``energy_dissipated_plastic`` starts at 0 and ends above 1e-3 of the impact energy, and
    the energy account with it closes as the Hertz holder's does (its largest error within
    1e-6 of the impact energy of the Hertz run's)."""
    holder = {k.replace(".", "__"): v for k, v in TUBES.items()}
    hertz = dem.simulate(reduced_scene("dem-fe", **holder), "dem-fe")
    scene = reduced_scene("dem-fe", contact__normal_law__steel_guide="thornton", **holder)
    (warning,) = [w for w in scene.warnings if w.startswith("contact.normal_law thornton")]
    assert "each tube's contact (2 per side at 45 deg) yields at" in warning
    assert "an in-plane bead-guide force of" in warning
    run = dem.simulate(scene, "dem-fe")
    h = run.histories
    e_in = run.meta["impact_energy_J"]
    x = assemble(scene)
    assert h["max_overlap"][3] > x.params[x.guide, PARAM_YIELD_OVERLAP].min()
    plastic = h["energy_dissipated_plastic"]
    assert plastic[0] == 0.0
    assert plastic[-1] > 1e-3 * e_in
    assert "energy_dissipated_plastic" not in hertz.histories
    assert abs(np.abs(h["energy_error"]).max()
               - np.abs(hertz.histories["energy_error"]).max()) < 1e-6 * e_in


def test_a_holders_thornton_law_below_yield_is_the_hertz_holders():
    """issue 23 item 2: below yield Thornton is Hertz, and the projection gives Thornton's
    A and gamma_n the Hertz holder's B_h = n c^(5/2) B and gamma_h = n c^(9/4) gamma_n as
    the same floats: the reduced curved dem-fe chain in 2 tubes per side at 45 deg with
    p_y = 30 GPa on the bead-guide role (no contact yields) gives the Hertz holder's sensor
    force and guide deflection within 1e-11 of their peaks and its energy error within
    1e-11 of the impact energy, with no plastic work. Not bit for bit: a law scene settles
    through the law entry on its loading curves (models.settle), which lands the Hertz
    holder's static state to rounding (1e-20 m), and the run carries that rounding."""
    holder = {k.replace(".", "__"): v for k, v in TUBES.items()}
    hertz_scene = reduced_scene("dem-fe", **holder)
    hertz = dem.simulate(hertz_scene, "dem-fe").histories
    scene = reduced_scene("dem-fe", contact__normal_law__steel_guide="thornton",
                          contact__yield_pressure__steel_guide="30 GPa", **holder)
    x = assemble(scene)
    columns = [LAW_HERTZ_A, LAW_TSUJI]  # B_h, gamma_h
    hertz_rows = assemble(hertz_scene).params[x.guide][:, columns]
    assert np.array_equal(x.params[x.guide][:, columns], hertz_rows)
    got = dem.simulate(scene, "dem-fe").histories
    for name in ("sensor_force", "guide_deflection"):
        peak = np.max(np.abs(hertz[name]))
        assert np.max(np.abs(got[name] - hertz[name])) <= 1e-11 * peak, name
    impact = impact_energy(hertz_scene)
    assert np.max(np.abs(got["energy_error"] - hertz["energy_error"])) <= 1e-11 * impact
    assert not got["energy_dissipated_plastic"].any()
