"""contact.normal_law, contact.yield_pressure and contact.restitution (issue 23 item 2): the
restitution mapping against the kernel, the run ids, and the one-line refusals."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from granchain.config import ConfigError, apply_overrides, build_config
from granchain.contact_laws import (
    HERTZ_LAW,
    PARAM_YIELD_PRESSURE,
    THORNTON_LAW,
    alpha_for_restitution,
    restitution,
)
from granchain.core.normal_law import HERTZ, THORNTON
from granchain.models import chain1d
from granchain.scene import canonical
from tests.core.test_normal_law import E_STEEL, NU, P_Y, M, R, _impact

E_EFF = E_STEEL / (2 * (1 - NU**2))
STRAIGHT = {"offsets": [0.0]}


def scene_of(*overrides: str, raw: dict | None = None):
    return build_config(apply_overrides(raw or STRAIGHT, overrides)).scenes[0]


def refusal(*overrides: str, raw: dict | None = None) -> str:
    with pytest.raises(ConfigError) as err:
        scene_of(*overrides, raw=raw)
    message = str(err.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize("e", [0.3, 0.7, 0.95])
def test_hertz_tsuji_restitution_round_trip_on_the_kernel(e):
    """issue 23 item 2: alpha_n from e (scipy's DOP853 on the contact ODE) gives e back on the
    chain1d kernel to 1e-5, at speeds a decade apart, on a flat and on a sphere: Hertz-Tsuji's
    e(alpha) is speed- and contact-independent; and e from that alpha is e (round trip)."""
    alpha = alpha_for_restitution("hertz", 1.0, 1.0, 1.0, None, e, 1.0)
    p = HERTZ_LAW.params(R, E_EFF, M, alpha)
    assert restitution(HERTZ_LAW, p, M, 0.3) == pytest.approx(e, rel=1e-8)
    assert alpha_for_restitution("hertz", R, E_EFF, M, None, e, 3.0) == pytest.approx(
        alpha, rel=1e-8)
    for speed in (0.1, 1.0):
        got, _samples, _p = _impact(HERTZ, R, E_EFF, M, None, speed, alpha=alpha)
        assert got == pytest.approx(e, rel=1e-5)
    got, _samples, _p = _impact(HERTZ, R / 2, E_EFF, M, M, 0.5, alpha=alpha)
    assert got == pytest.approx(e, rel=1e-5)


def test_thornton_restitution_depends_on_the_speed_and_maps_at_its_reference():
    """issue 23 item 2: Thornton-Tsuji's alpha_n for e at a reference speed gives e there on
    the kernel (1e-5), a lower e at twice the speed; an e above the undamped law's is refused."""
    p0 = THORNTON_LAW.params(R, E_EFF, M, 0.0, P_Y)
    v_ref = 3 * THORNTON_LAW.yield_speed(p0, M)
    alpha = alpha_for_restitution("thornton", R, E_EFF, M, P_Y, 0.5, v_ref)
    got, samples, _p = _impact(THORNTON, R, E_EFF, M, None, v_ref, alpha=alpha)
    assert got == pytest.approx(0.5, rel=1e-5)
    faster, _s, _p = _impact(THORNTON, R, E_EFF, M, None, 2 * v_ref, alpha=alpha)
    assert faster < 0.5 - 0.03
    top = THORNTON_LAW.restitution_undamped(p0, M, v_ref)
    with pytest.raises(ValueError, match=f"at most {top:.4g}"):
        alpha_for_restitution("thornton", R, E_EFF, M, P_Y, top + 0.01, v_ref)


def test_restitution_enters_the_id_as_its_alpha_n():
    """issue 23 item 2: a scene given contact.restitution holds the converted alpha_n (10
    digits) and shares the run id of that alpha_n given directly; per role it converts each."""
    scene = scene_of("contact.restitution=0.9")
    alpha = scene.contact.alpha_n
    assert alpha == float(f"{alpha_for_restitution('hertz', 1.0, 1.0, 1.0, None, 0.9, 1.0):.10g}")
    assert scene.run_id == scene_of(f"contact.alpha_n={alpha!r}").run_id
    per_role = scene_of("contact.restitution.steel_guide=0.5")
    assert per_role.contact.damping("steel_steel")[0] == 0.01
    assert per_role.contact.damping("steel_guide")[0] == pytest.approx(
        alpha_for_restitution("hertz", 1.0, 1.0, 1.0, None, 0.5, 1.0), rel=1e-9)


def test_hertz_ids_ignore_the_yield_pressure_and_thornton_ids_hold_it():
    """issue 23 item 2: contact.yield_pressure enters the id only where a Thornton law uses it,
    resolved (auto: C(nu) Y of the softer material, 3.02 GPa for 440C)."""
    base = scene_of()
    assert scene_of("contact.yield_pressure=2 GPa").run_id == base.run_id
    thornton = scene_of("contact.normal_law.steel_steel=thornton")
    keys = canonical(thornton)
    assert keys["contact.yield_pressure.steel_steel"] == pytest.approx(3.019e9, rel=1e-3)
    assert "contact.yield_pressure.steel_guide" not in keys
    given = scene_of("contact.normal_law.steel_steel=thornton", "contact.yield_pressure=2 GPa")
    assert canonical(given)["contact.yield_pressure.steel_steel"] == 2e9
    assert given.run_id != thornton.run_id


def test_thornton_on_the_guide_role_warns_that_ptfe_yields_at_a_few_newtons():
    """issue 23 item 2: allowed, with one warning naming the guide contact's yield force."""
    scene = scene_of("contact.normal_law.steel_guide=thornton")
    (warning,) = [w for w in scene.warnings if "steel_guide" in w]
    assert warning.startswith("contact.normal_law thornton on steel_guide: a bead-guide contact "
                              "yields at 3.6 N (p_y = 18.2 MPa)")


def test_the_law_refusals_are_one_line_naming_the_key():
    """issue 23 item 2: alpha_n and restitution for one role; an integrator or a level the law
    does not run on; a yield pressure auto cannot resolve; e too high."""
    assert refusal("contact.restitution=0.9", "contact.alpha_n=0.02") == (
        "<config>: contact.restitution: expected no contact.alpha_n for steel_steel as well "
        "(give its damping one way), got 0.9")
    assert refusal("contact.restitution.steel_guide=0.9",
                   "contact.alpha_n.steel_guide=0.02").startswith(
        "<config>: contact.restitution.steel_guide: expected no contact.alpha_n for "
        "steel_guide")
    assert refusal("contact.normal_law=thornton", "solver.integrator=takahashi_imada") == (
        "<config>: solver.integrator: expected verlet with contact.normal_law thornton "
        "(steel_steel) on chain1d, got 'takahashi_imada'")
    assert refusal("contact.normal_law.steel_guide=thornton", "guides.tubes_per_side=2",
                   "guides.tube_angle=45 deg", raw={"offsets": [0.0405]}) == (
        "<config>: contact.normal_law: expected hertz for steel_guide with "
        "guides.tubes_per_side 2 (a holder's tube laws are summed as Hertz's only), got "
        "'thornton'")
    assert refusal("contact.normal_law=thornton", "contact.restitution=0.99",
                   "striker.impact_velocity=5") == (
        "<config>: contact.restitution: expected a coefficient of restitution at most 0.8197 "
        "(thornton undamped at 5 m/s), got 0.99")
    raw = {**STRAIGHT, "materials": {"soft": {"youngs_modulus": "200 GPa",
                                              "poisson_ratio": 0.28, "density": 7800}},
           "beads": {"material": "soft"}, "striker": {"material": "soft"},
           "sensor": {"material": "soft"}}
    assert refusal("contact.normal_law=thornton", raw=raw) == (
        "<config>: contact.yield_pressure: expected a pressure (auto needs a yield_strength "
        "of soft, soft, soft), got 'auto'")


def test_a_thornton_chain_closes_its_energy_account_with_plastic_work():
    """issue 23 item 2: the paper's straight chain at 113 g with Thornton on steel: the sensor
    peak falls below Hertz's, the plastic channel holds the work of yielding, and kinetic +
    contact + gravity + damping + plastic stays at its start within 1e-6 of the impact."""
    hertz = chain1d.simulate(scene_of("striker.masses=[113 g]"))
    plastic = chain1d.simulate(scene_of("striker.masses=[113 g]",
                                        "contact.normal_law.steel_steel=thornton"))
    e_in = plastic.meta["impact_energy_J"]
    h = plastic.histories
    assert h["step_peak_force"][0] < 0.9 * hertz.histories["step_peak_force"][0]
    assert h["energy_dissipated_plastic"][-1] > 0.1 * e_in
    assert h["energy_dissipated_plastic"][0] == 0.0
    account = (h["energy_kinetic"] + h["energy_contact"] + h["energy_gravity"]
               + h["energy_dissipated"] + h["energy_dissipated_plastic"])
    assert abs(account - account[0]).max() < 1e-6 * e_in
    assert abs(h["energy_error"]).max() < 1e-6 * e_in


TOY_KERNEL = '''
    if law == TOY:  # the toy: Hertz with twice the twin's A
        f, f_el, root = hertz_normal_root(delta, delta_dot, p[PARAM_HERTZ], p[PARAM_TSUJI])
        return f, f_el, 1.5 * p[PARAM_HERTZ] * root, 0.4 * p[PARAM_HERTZ] * delta * delta * root
    f_el, k, energy = thornton_elastic('''
TOY_TWIN = '''

@dataclass(frozen=True)
class ToyLaw(NormalLaw):
    def params(self, r_eff, e_eff, m_eff, alpha, yield_pressure=None):
        return super().params(r_eff, 2.0 * e_eff, m_eff, alpha)


TOY_LAW = ToyLaw("toy", 2, {"chain1d": frozenset({"verlet"})}, frozenset({"chain1d"}))
'''
TOY_PROBE = """
import json
from granchain.config import ConfigError, apply_overrides, build_config
from granchain.models import chain1d
def run(*overrides, raw=None):
    scene = build_config(apply_overrides(raw or {"offsets": [0.0]},
                                         ["striker.masses=[113 g]", "solver.t_end=1 ms",
                                          "solver.dt=2 ns", *overrides])).scenes[0]
    return chain1d.simulate(scene).histories["sensor_force"].tolist()
try:
    run("contact.normal_law=tooy")
except ConfigError as exc:
    error = str(exc)
stiff = {"offsets": [0.0], "materials": {"steel_440c": {"youngs_modulus": 400e9}}}
print(json.dumps({"toy": run("contact.normal_law.steel_steel=toy"),
                  "hertz": run(raw=stiff), "error": error}))
"""


def test_a_toy_law_in_two_files_is_selectable_and_runs(tmp_path):
    """issue 23 item 2: a new normal law is its kernel branch (core/normal_law.py) and its
    twin (contact_laws.py), in a copy of the package: the config offers it, the level runs it
    through the law interface, and (a Hertz law with twice the twin's A) it gives the Hertz
    run with twice the modulus to 1e-9 of the peak, at an equal dt and t_end (their auto
    rules still read the Hertz coefficients of the scene: item 1's assembly)."""
    from tests.test_config import PACKAGE

    shutil.copytree(PACKAGE, tmp_path / "granchain", ignore=shutil.ignore_patterns("__pycache__"))
    kernel = tmp_path / "granchain" / "core" / "normal_law.py"
    text = kernel.read_text()
    anchor = "\n    f_el, k, energy = thornton_elastic("
    assert text.count(anchor) == 1 and text.count("THORNTON = 1\n") == 1
    kernel.write_text(text.replace(anchor, TOY_KERNEL, 1).replace("THORNTON = 1\n",
                                                                "THORNTON = 1\nTOY = 2\n", 1))
    twin = tmp_path / "granchain" / "contact_laws.py"
    text = twin.read_text()
    anchor = "LAWS: dict[str, NormalLaw] = {law.name: law for law in (HERTZ_LAW, THORNTON_LAW)}"
    assert text.count(anchor) == 1
    twin.write_text(text.replace(anchor, TOY_TWIN + anchor.replace("THORNTON_LAW)",
                                                                  "THORNTON_LAW, TOY_LAW)"), 1))
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    r = subprocess.run([sys.executable, "-c", TOY_PROBE], capture_output=True, text=True,
                       env=env, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["error"].endswith("expected one of hertz | thornton | toy, got 'tooy'")
    toy, hertz = np.array(got["toy"]), np.array(got["hertz"])
    assert toy.shape == hertz.shape
    assert np.abs(toy - hertz).max() <= 1e-9 * hertz.max()


def test_the_output_estimate_counts_the_plastic_history():
    """issue 23 item 2: config.run_plan's chain1d size holds energy_dissipated_plastic where a
    yielding law runs: exact, every history the level returns (the declaration's)."""
    from granchain.config import run_plan

    for overrides in ((), ("contact.normal_law.steel_steel=thornton",)):
        scene = scene_of("striker.masses=[113 g]", *overrides)
        result = chain1d.simulate(scene)
        assert ("energy_dissipated_plastic" in result.histories) == bool(overrides)
        assert run_plan(scene).output_bytes == sum(np.asarray(v).nbytes
                                                   for v in result.histories.values())


def test_thornton_on_the_sensor_cap():
    """issue 23 item 2: the bead-sensor contact on the cap (docs/model.md section 2.6) runs the
    law too: below yield (14.1 g) its transducer signal is Hertz's to 1e-12 of the peak;
    past it (678 g) the cap's contact yields, the plastic channel fills and the account
    (with the cap's energies) closes to 1e-6 of the impact."""
    cap = ("sensor.stiffness=1e9", "sensor.cap_mass=5.2 g")
    for mass, yields in (("14.1 g", False), ("678 g", True)):
        hertz = chain1d.simulate(scene_of(f"striker.masses=[{mass}]", *cap))
        plastic = chain1d.simulate(scene_of(f"striker.masses=[{mass}]", *cap,
                                            "contact.normal_law.steel_steel=thornton"))
        h, e_in = plastic.histories, plastic.meta["impact_energy_J"]
        signal, reference = h["sensor_signal"], hertz.histories["sensor_signal"]
        assert abs(h["energy_error"]).max() < 1e-6 * e_in
        if yields:
            assert h["energy_dissipated_plastic"][-1] > 0.1 * e_in
            assert signal.max() < 0.8 * reference.max()
        else:
            assert h["energy_dissipated_plastic"][-1] == 0.0
            assert np.abs(signal - reference).max() <= 1e-12 * reference.max()


def test_thornton_on_a_dimer_chain_takes_each_contacts_own_coefficients():
    """issue 23 items 2 and 7: Thornton on a chain of unequal beads (a dimer, masses from
    density) runs (it raised a TypeError from the scalar-mass law rows), each contact's law
    row is the twin's of that contact's own R*, E* and m* (the assembly's), and the energy
    account closes with the plastic work in it."""
    from granchain.assembly import assemble
    from granchain.models.base import chain_laws

    dimer = ("beads.count=8", "beads.radius={repeat: [9.53 mm, 6.35 mm]}",
             "striker.masses=[113 g]", "contact.normal_law.steel_steel=thornton")
    scene = scene_of(*dimer)
    x = assemble(scene)
    ids, rows = chain_laws(scene)
    for c in range(x.count + 1):
        want = THORNTON_LAW.params(float(x.r_eff[c]), float(x.e_eff[c]), float(x.m_eff[c]),
                                   scene.contact.damping("steel_steel")[0],
                                   rows[c][PARAM_YIELD_PRESSURE])
        assert np.array_equal(rows[c], want)
    assert len(set(x.r_eff[1:x.count].tolist())) == 1  # R1 R2 / (R1 + R2) at every pair
    result = chain1d.simulate(scene)
    h, e_in = result.histories, result.meta["impact_energy_J"]
    assert h["energy_dissipated_plastic"][-1] > 0.0
    assert abs(h["energy_error"]).max() < 1e-6 * e_in
