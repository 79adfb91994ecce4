"""The wave analysis (issue 24 item 2): the leading pulse's arrival and amplitude at every
contact, its speed against Nesterenko's solitary wave, its decay along the chain, and the
report's wave-speed figure."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from granchain import analysis, quantities
from granchain.assembly import contact_positions
from granchain.models import chain1d
from granchain.quantities import AnalysisInputs, derive, wave_profile
from granchain.scene import nesterenko_speed
from granchain.store import Store
from granchain_cli.main import cli
from tests.conftest import CONSERVATIVE, make_scene

M_BEAD = 28.2e-3
LONG = 80  # beads: contacts 5..75 are the interior the fits use
# the uniform undamped chain's fitted decay per bead is ~3e-5 (the wave sheds a little into
# its tail while it forms); 2e-4 per bead is a 1.4 % amplitude change over the interior
UNIFORM_DECAY_TOLERANCE = 2e-4


def long_chain(velocity: float, **more):
    """A long uniform chain, g = 0, no damping, a half-bead striker (one solitary wave)."""
    return make_scene({**CONSERVATIVE, "beads.count": LONG, "striker.impact_velocity": velocity,
                       "solver.t_end": "4 ms", **more}, mass=0.5 * M_BEAD)


def gaussian(t, centre, width, height):
    return height * np.exp(-0.5 * ((t - centre) / width) ** 2)


def test_the_leading_pulse_is_the_first_maximum_not_the_largest():
    """issue 24 item 2: on a preload of 5 N, a 40 N pulse at 0.3 ms, then a 3x larger one
    (a reflection) at 0.8 ms: the leading pulse is the first, its time and height from the
    parabola through the samples at its top within 1e-3 of a sample interval and 1e-4."""
    t = np.arange(0.0, 1.2e-3, 1e-6)
    f = 5.0 + gaussian(t, 0.3003e-3, 30e-6, 40.0) + gaussian(t, 0.8e-3, 30e-6, 120.0)
    time, amplitude = analysis.leading_pulse(t, f)
    assert time == pytest.approx(0.3003e-3, abs=1e-9)
    assert amplitude == pytest.approx(40.0, rel=1e-4)  # above F(0): the preload is not in it
    # still rising at the run's end, and never rising: no pulse
    assert all(math.isnan(v) for v in analysis.leading_pulse(t, t))
    assert all(math.isnan(v) for v in analysis.leading_pulse(t, np.full(t.size, 5.0)))


def test_fits_on_an_exact_wave():
    """issue 24 item 2: arrivals on a line x / V and amplitudes A0 e^(b c) give back V and b
    exactly; the interior is contacts WAVE_END_CONTACTS..N - WAVE_END_CONTACTS."""
    c = np.arange(21)
    x = 0.019 * c
    assert analysis.wave_speed(x, 1e-5 + x / 456.0) == pytest.approx(456.0, rel=1e-12)
    assert analysis.amplitude_decay(c, 300.0 * np.exp(-0.02 * c)) == pytest.approx(-0.02,
                                                                                  rel=1e-10)
    mask = analysis.interior(c, 20)
    assert analysis.WAVE_END_CONTACTS == 5 and list(c[mask]) == list(range(5, 16))
    assert math.isnan(analysis.wave_speed(x[:2], x[:2] / 456.0))  # fewer than 3 arrivals


def test_solitary_wave_speed_against_nesterenko_over_a_decade_of_amplitudes():
    """issue 24 item 2 (must show): on an 80-bead uniform chain, g = 0 and no damping, the
    leading pulse's speed fitted over contacts 5-75 against its amplitude is within 3 % of
    Nesterenko's V_s (scene.nesterenko_speed) from 6.8 N to 199 N, a factor 29 in amplitude,
    at impact speeds of 0.03-0.5 m/s that keep every contact elastic (yield_onset_ratio at
    most 0.94) (measured: 1.24 % faster at every amplitude, the discrete chain's known
    excess); its amplitude is steady along the chain (decay within UNIFORM_DECAY_TOLERANCE
    per bead)."""
    amplitudes, ratios = [], []
    for velocity in (0.03, 0.12, 0.5):
        scene = long_chain(velocity)
        res = chain1d.simulate(scene)
        values = derive(res.histories, AnalysisInputs.of_scene(scene), "chain1d")
        speed, amplitude = values["wave_speed_m_s"], values["wave_amplitude_N"]
        ratios.append(speed / nesterenko_speed(scene, amplitude))
        amplitudes.append(amplitude)
        assert abs(values["wave_decay_per_bead"]) < UNIFORM_DECAY_TOLERANCE
    assert max(amplitudes) / min(amplitudes) > 20  # more than a decade
    for ratio in ratios:
        assert ratio == pytest.approx(1.0, abs=0.03)
        assert 1.0 < ratio < 1.02  # faster than the long-wave limit, by about 1 %


def test_a_tapered_chain_decays_and_its_local_speed_grows():
    """issue 24 item 2: a chain tapered as configs/tapered.yaml (20 beads, each 0.95 the one
    before), g = 0 and no damping, 14.1 g striker: the leading pulse's amplitude falls
    contact by contact over the interior (measured decay -0.021 per bead, 100x the uniform
    chain's tolerance) while the smaller beads carry it faster."""
    scene = make_scene({**CONSERVATIVE, "beads.count": 20,
                        "beads.radius": {"taper": 0.95, "first": "9.53 mm"}}, mass=14.1e-3)
    res = chain1d.simulate(scene)
    wave = wave_profile(res.histories, AnalysisInputs.of_scene(scene))
    inner = wave.amplitude[wave.fitted]
    assert np.all(np.diff(inner) < 0)
    assert wave.decay < -100 * UNIFORM_DECAY_TOLERANCE
    assert wave.decay == pytest.approx(np.log(inner[-1] / inner[0]) / (inner.size - 1),
                                       rel=0.05)
    local = wave.local_speed[wave.fitted]
    assert np.all(np.diff(local) > 0)
    # contact c sits at the sum of the diameters of beads 1..c
    radii = np.array(scene.beads.radius)
    np.testing.assert_allclose(contact_positions(scene)[1:], np.cumsum(2 * radii), rtol=1e-15)


def test_the_wave_reads_contact_forces_alone_and_probes_copy_their_columns():
    """issue 24 item 2: the wave analysis reads every contact's force, contact_forces (every
    level stores it), and nothing else: probes beside it change nothing, and a run stored
    without it (a 2-D run before the 2-D levels stored it) has no wave and NaN wave values,
    its contact probes notwithstanding. A contact probe's probe_force column is its
    contact's contact_forces column bit for bit, a bead probe's the mean of its two."""
    probes = [{"contact": k} for k in range(4, 17, 2)] + [{"bead": 10}]
    scene = make_scene({**CONSERVATIVE, "sensors": probes}, mass=14.1e-3)
    res = chain1d.simulate(scene)
    inputs = AnalysisInputs.of_scene(scene)
    every = wave_profile(res.histories, inputs)
    assert list(every.contact) == list(range(scene.beads.count + 1))
    bare = make_scene(CONSERVATIVE, mass=14.1e-3)
    alone = wave_profile(chain1d.simulate(bare).histories, AnalysisInputs.of_scene(bare))
    np.testing.assert_array_equal(every.arrival, alone.arrival)
    np.testing.assert_array_equal(every.amplitude, alone.amplitude)
    forces, probed = res.histories["contact_forces"], res.histories["probe_force"]
    for j, k in enumerate(range(4, 17, 2)):
        np.testing.assert_array_equal(probed[:, j], forces[:, k])
    np.testing.assert_array_equal(probed[:, -1], 0.5 * (forces[:, 9] + forces[:, 10]))
    only_probes = {k: v for k, v in res.histories.items() if k != "contact_forces"}
    assert wave_profile(only_probes, inputs) is None
    assert math.isnan(derive(only_probes, inputs)["wave_speed_m_s"])


@pytest.fixture(scope="module")
def wave_store(tmp_path_factory):
    """configs/wave_speed.yaml cut to three impact speeds and 40 beads, swept by the CLI."""
    tmp = tmp_path_factory.mktemp("wave")
    store = tmp / "wave.h5"
    out = CliRunner().invoke(cli, [
        "sweep", "configs/wave_speed.yaml", "-o", str(store), "-j", "1",
        "--set", "beads.count=40",
        "--set", "matrix.striker.impact_velocity={logspace: [0.05 m/s, 0.5 m/s, 3]}"])
    assert out.exit_code == 0, out.output
    return store


def test_stored_runs_carry_the_wave_values_and_the_report_draws_them(wave_store, tmp_path):
    """issue 24 item 2/3: each stored run's wave values (run attributes, in SI) are the wave
    analysis of its stored contact_forces, which `show --format json` lists contact by
    contact; the report draws the wave-speed figure, one point
    per run at (wave_amplitude_N, wave_speed_m_s), and report.md shows it under its title."""
    from granchain import report
    from granchain.report import figures

    s = Store(wave_store)
    rids = s.run_ids()
    assert len(rids) == 3
    for rid in rids:
        run = s.run(rid)
        wave = quantities.run_wave_profile(run)
        assert run.attrs["wave_speed_m_s"] == wave.speed
        assert run.attrs["wave_amplitude_N"] == wave.mean_amplitude
        assert run.attrs["wave_decay_per_bead"] == wave.decay
    # granchain show's JSON carries the per-contact arrays
    shown = CliRunner().invoke(cli, ["show", str(wave_store), rids[0], "--format", "json"])
    assert shown.exit_code == 0, shown.output
    rows = json.loads(shown.output)["wave"]
    wave = quantities.run_wave_profile(s.run(rids[0]))
    assert [r["contact"] for r in rows] == list(range(41))
    assert [r["arrival_s"] for r in rows] == [None if math.isnan(t) else t
                                              for t in wave.arrival.tolist()]
    assert [r["fitted"] for r in rows] == [5 <= c <= 35 for c in range(41)]
    written = report.write_report(wave_store, tmp_path)
    assert "wave_speed" in written
    md = (tmp_path / "report.md").read_text()
    assert "### Leading-pulse speed against its amplitude\n\n![" in md
    fig = figures.wave_speed(report.load(wave_store))
    ax = fig.axes[0]
    (points,) = ax.collections
    attrs = [s.run(rid).attrs for rid in rids]
    expected = sorted((a["wave_amplitude_N"], a["wave_speed_m_s"]) for a in attrs)
    assert sorted(map(tuple, points.get_offsets().tolist())) == expected
    assert ax.get_xlabel() == "leading-pulse amplitude $F_m$ (N)"
    assert ax.get_ylabel() == "leading-pulse speed $V$ (m/s)"
    figures.pyplot().close(fig)


# dem2d against chain1d on the same straight chain (issue 24 item 2): the levels' own time
# steps (chain1d 45 ns, dem2d Verlet 200 ns) and the 2-D chain's tiny lateral terms part
# them; measured on 16 beads: arrivals 1.5e-9 s apart at most (Verlet; DOPRI5 8e-11 s), the
# speed 1.9e-6 (1.0e-7), the amplitude 1.1e-5 (5.5e-7), the decay 7.5e-11 per bead (4e-12)
ARRIVAL_TOLERANCE = 5e-9  # s: 0.5 % of the 1 µs sample interval
SPEED_TOLERANCE, AMPLITUDE_TOLERANCE, DECAY_TOLERANCE = 1e-5, 5e-5, 3e-7


@pytest.mark.parametrize("integrator", ["verlet", "dopri5"])
def test_dem2d_gets_the_chain1d_wave_from_its_own_contact_forces(integrator):
    """issue 24 item 2: on a straight 16-bead chain in rigid guides (Δ = 0, g = 0, no
    damping, no probes) a dem2d run, Verlet or DOPRI5, stores every contact's force at
    solver.sample_rate and its wave analysis gets the chain1d run's leading-pulse arrival
    at every contact 0..N within 5 ns (0.5 % of a sample), its speed within 1e-5, its
    amplitude within 5e-5 and its decay within 3e-7 per bead: the 2-D straight chain is
    the 1-D chain plus tiny lateral terms (measured: ARRIVAL_TOLERANCE's comment)."""
    from granchain.sweep import execute

    runs, waves = {}, {}
    for model in ("chain1d", "dem2d"):
        scene = make_scene({**CONSERVATIVE, "beads.count": 16, "guides.rigid": True,
                            "solver.model": model, "solver.integrator": integrator
                            if model == "dem2d" else "verlet"}, mass=14.1e-3)
        run = execute(scene)
        assert run.status == "ok", run.error
        assert run.histories["contact_forces"].shape == (run.histories["t"].size, 17)
        runs[model] = run.derived
        waves[model] = wave_profile(run.histories, AnalysisInputs.of_scene(scene))
    one, two = waves["chain1d"], waves["dem2d"]
    assert list(two.contact) == list(range(17)) and np.all(np.isfinite(two.arrival))
    np.testing.assert_allclose(two.arrival, one.arrival, rtol=0, atol=ARRIVAL_TOLERANCE)
    for name, rel in (("wave_speed_m_s", SPEED_TOLERANCE),
                      ("wave_amplitude_N", AMPLITUDE_TOLERANCE)):
        assert runs["dem2d"][name] == pytest.approx(runs["chain1d"][name], rel=rel)
    assert runs["dem2d"]["wave_decay_per_bead"] == pytest.approx(
        runs["chain1d"]["wave_decay_per_bead"], abs=DECAY_TOLERANCE)
