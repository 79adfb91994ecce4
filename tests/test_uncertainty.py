"""The ``uncertainty:`` section: its grammar and errors, the unit-cube samples, the draws
(inverse CDFs, nominal and relative parameters, the offset truncated at zero) and their
reproducibility and common random numbers (issue 16 item 3)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from granchain.config import ConfigError
from granchain.study.uncertainty import parse_uncertainty, unit_cube


def _section(inputs: dict, samples: int = 16, **extra) -> dict:
    return {"samples": samples, "seed": 7, "inputs": inputs, **extra}


def _refused(raw: dict) -> str:
    with pytest.raises(ConfigError) as info:
        uq = parse_uncertainty(raw, "s.yaml")
        for k, u in enumerate(uq.unit_cube()):
            uq.draws(u, lambda key: 1e-2, curved=True, source="s.yaml", sample=k)
    return str(info.value)


def _draw_all(uq, nominal: dict[str, float], curved: bool = True) -> dict[str, np.ndarray]:
    rows = [dict(uq.draws(u, nominal.__getitem__, curved, "s.yaml", k))
            for k, u in enumerate(uq.unit_cube())]
    return {key: np.array([r[key] for r in rows]) for key in rows[0]}


@pytest.mark.parametrize(("raw", "message"), [
    (_section({"striker.hieght": {"normal": [1, 2]}}),
     "s.yaml: uncertainty.inputs.striker.hieght: unknown key (did you mean "
     "'striker.drop_height'?)"),
    (_section({"striker.mass": {"normal": ["nominal", "1 %"]}}),
     "s.yaml: uncertainty.inputs.striker.mass: unknown key (did you mean 'striker.masses'?)"),
    (_section({"beads.count": {"normal": [21, 1]}}),
     "s.yaml: uncertainty.inputs.beads.count: expected a key of a continuous quantity (a "
     "length, mass, modulus, ratio ...), got a key of kind int"),
    (_section({"striker.drop_height": {"gauss": ["nominal", "1 mm"]}}),
     "s.yaml: uncertainty.inputs.striker.drop_height: expected one of {normal: [mean, sd]} | "
     "{uniform: [lo, hi]} | {lognormal: [median, sd of ln]} | {truncnormal: [mean, sd, lo, "
     "hi]}, got {gauss: [nominal, 1 mm]}"),
    (_section({"striker.drop_height": {"normal": ["nominal"]}}),
     "s.yaml: uncertainty.inputs.striker.drop_height: expected normal: [mean, sd], got "
     "{normal: [nominal]}"),
    (_section({"striker.drop_height": {"normal": ["nominal", "0.5 kg"]}}),
     "s.yaml: uncertainty.inputs.striker.drop_height (sd): expected a length, 'x %' or "
     "nominal ('kg' is not a unit of length (m)), got '0.5 kg' in {normal: [nominal, 0.5 kg]}"),
    (_section({"striker.drop_height": {"normal": ["nominal", "nominal"]}}),
     "s.yaml: uncertainty.inputs.striker.drop_height (sd): expected a spread (a quantity or "
     "'x %'), got 'nominal'"),
    (_section({"striker.drop_height": {"normal": ["nominal", "1 mm"]}}, samples=10),
     "s.yaml: uncertainty.samples: expected a power of 2 with sampling: sobol (scrambled "
     "Sobol' points are balanced in powers of 2 only; or sampling: lhs), got 10 (nearest: 8 "
     "or 16)"),
    (_section({"striker.drop_height": {"normal": ["nominal", "1 mm"]}}, sampling="halton"),
     "s.yaml: uncertainty.sampling: expected one of sobol | lhs | random, got 'halton'"),
    (_section({"striker.drop_height": {"normal": ["nominal", "1 mm"]}}, seed=-1),
     "s.yaml: uncertainty.seed: expected a non-negative integer, got -1"),
    (_section({"striker.drop_height": {"normal": ["nominal", "1 mm"]}}, repeats=3),
     "s.yaml: uncertainty.repeats: unknown key (expected samples, sampling, seed, inputs)"),
    (_section({"striker.drop_height": {"uniform": ["2 cm", "1 cm"]}}),
     "s.yaml: uncertainty.inputs.striker.drop_height: expected [lo, hi] with lo < hi, got "
     "{uniform: [2 cm, 1 cm]} (0.02 m and 0.01 m for a nominal 0.01 m)"),
    (_section({"striker.drop_height": {"truncnormal": ["nominal", "1 mm", "-1 mm", "1 mm"]}}),
     "s.yaml: uncertainty.inputs.striker.drop_height: expected [mean, sd, lo, hi] with lo <= "
     "mean <= hi, lo < hi, got {truncnormal: [nominal, 1 mm, -1 mm, 1 mm]} (-0.001 m, 0.01 m, "
     "0.001 m for a nominal 0.01 m; a bound in 'x %' is relative to the nominal value)"),
    (_section({"striker.drop_height": {"normal": ["nominal", "200 %"]}}),
     "s.yaml: uncertainty.inputs.striker.drop_height: expected a distribution whose draws are "
     "each a positive value, got {normal: [nominal, 200 %]} (sample "),
])
def test_bad_sections_get_one_line_naming_the_key(raw, message):
    """issue 16 item 3: every bad uncertainty section is refused in one line naming the file
    and uncertainty.<key>, what was expected and what was given."""
    text = _refused(raw)
    assert text.startswith(message), text
    assert "\n" not in text


def test_draws_are_the_inverse_cdfs_of_nominal_and_relative_parameters():
    """issue 16 item 3: draws are each distribution's ppf at u_k: normal (nominal mean, a
    relative sd), uniform in units, lognormal (median, sd of ln in %), truncnormal with
    bounds relative to the nominal."""
    uq = parse_uncertainty(_section({
        "striker.drop_height": {"normal": ["nominal", "2 %"]},
        "contact.friction.steel_guide": {"uniform": [0.03, 0.05]},
        "materials.ptfe.youngs_modulus": {"lognormal": ["nominal", "10 %"]},
        "beads.radius": {"truncnormal": ["9.53 mm", "0.01 mm", "-0.1 %", "+0.1 %"]},
    }, samples=64), "s.yaml")
    nominal = {"striker.drop_height": 0.01, "contact.friction.steel_guide": 0.04,
               "materials.ptfe.youngs_modulus": 0.46e9, "beads.radius": 9.53e-3}
    cube = uq.unit_cube()
    u = {key: cube[:, uq.keys.index(key)] for key in nominal}  # columns in sorted key order
    d = _draw_all(uq, nominal)
    assert d["striker.drop_height"] == pytest.approx(
        0.01 * (1 + 0.02 * stats.norm.ppf(u["striker.drop_height"])), rel=1e-13)
    assert d["contact.friction.steel_guide"] == pytest.approx(
        0.03 + 0.02 * u["contact.friction.steel_guide"], rel=1e-13)
    assert d["materials.ptfe.youngs_modulus"] == pytest.approx(
        0.46e9 * np.exp(0.1 * stats.norm.ppf(u["materials.ptfe.youngs_modulus"])), rel=1e-13)
    r = d["beads.radius"]
    assert r.min() >= 9.53e-3 * 0.999 and r.max() <= 9.53e-3 * 1.001
    a = b = 9.53e-6 / 1e-5  # the bounds, in sds from the mean
    assert r == pytest.approx(stats.truncnorm.ppf(u["beads.radius"], -a, b, 9.53e-3, 1e-5),
                              rel=1e-13)


def test_an_uncertain_offset_applies_to_curved_scenes_only_truncated_at_zero():
    """issue 16 item 3: a straight scene takes no offset draw; a curved one's is its
    distribution conditioned on a positive offset (the median of N(1 mm, 2 mm) truncated at
    0 is 1 mm + 2 mm ppf((1 + F(0)) / 2)), the other keys drawn alike in both scenes."""
    uq = parse_uncertainty(_section({
        "offsets": {"normal": ["nominal", "2 mm"]},
        "striker.drop_height": {"normal": ["nominal", "1 %"]}}, samples=1024), "s.yaml")
    nominal = {"offsets": 1e-3, "striker.drop_height": 0.01}
    curved = _draw_all(uq, nominal, curved=True)
    straight = _draw_all(uq, nominal | {"offsets": 0.0}, curved=False)
    assert set(straight) == {"striker.drop_height"}
    assert np.array_equal(straight["striker.drop_height"], curved["striker.drop_height"])
    assert curved["offsets"].min() > 0
    f0 = stats.norm.cdf(0.0, 1e-3, 2e-3)
    median = 1e-3 + 2e-3 * stats.norm.ppf(0.5 * (1 + f0))
    assert np.median(curved["offsets"]) == pytest.approx(median, rel=0.02)


@pytest.mark.parametrize("sampling", ["sobol", "lhs", "random"])
def test_same_seed_same_draws_another_seed_others(sampling):
    """issue 16 item 3: the unit cube is reproducible from the seed (so are the draws and
    the run ids); another seed gives other points; Sobol' and LHS points are stratified
    (each of 16 equal bins of every coordinate holds one of 16 points)."""
    a = unit_cube(16, 3, sampling, 11)
    assert np.array_equal(a, unit_cube(16, 3, sampling, 11))
    assert not np.allclose(a, unit_cube(16, 3, sampling, 12))
    assert a.shape == (16, 3) and np.all((a > 0) & (a < 1))
    if sampling != "random":
        for j in range(3):
            assert sorted(np.floor(a[:, j] * 16).astype(int)) == list(range(16))


def test_the_draws_do_not_depend_on_the_order_the_inputs_are_written_in():
    """issue 16 item 3: the unit cube's columns go to the keys in sorted order, so a config
    stored as JSON with sorted keys draws what the config as written drew."""
    inputs = {"striker.drop_height": {"normal": ["nominal", "1 %"]},
              "beads.mass": {"normal": ["nominal", "1 %"]}}
    a = parse_uncertainty(_section(inputs), "s.yaml")
    b = parse_uncertainty(_section(dict(reversed(inputs.items()))), "s.yaml")
    assert a.keys == b.keys == ("beads.mass", "striker.drop_height")
    nominal = {"striker.drop_height": 0.01, "beads.mass": 0.0282}
    assert [a.draws(u, nominal.__getitem__, True) for u in a.unit_cube()] == \
        [b.draws(u, nominal.__getitem__, True) for u in b.unit_cube()]


# --- issue 23 item 7: per-bead draws -----------------------------------------------------------


def test_per_bead_draws_each_bead_independently_with_the_inputs_distribution():
    """issue 23 item 7: an input of a per-bead key with per_bead: true has one unit-cube
    column per bead, named beads.radius[1] ... [N] (beads from the striker end), so each bead
    is drawn on its own: over 1024 seeded Sobol' samples every bead's mean and sd match the
    normal's (within 0.1 % of the mean and 1 % of the sd), two beads' draws are uncorrelated
    (|r| < 0.02), and each bead's draw is the ppf at its own column. A per-bead nominal (a
    taper) centres each bead on its own value; without per_bead one draw is every bead's."""
    n, mean = 5, 9.53e-3
    uq = parse_uncertainty(_section({"beads.radius": {"normal": ["nominal", "2.1 %"],
                                                      "per_bead": True},
                                     "striker.drop_height": {"normal": ["nominal", "1 %"]}},
                                    samples=1024), "s.yaml", bead_count=n)
    columns = tuple(f"beads.radius[{k}]" for k in range(1, n + 1))
    assert uq.keys == (*columns, "striker.drop_height") and uq.dimensions == n + 1
    d = _draw_all(uq, {"beads.radius": mean, "striker.drop_height": 0.01})
    cube = uq.unit_cube()
    sd = mean * 0.021
    for j, column in enumerate(columns):
        assert d[column] == pytest.approx(stats.norm.ppf(cube[:, j], mean, sd), rel=1e-13)
        assert abs(d[column].mean() - mean) < 1e-3 * mean, column
        assert d[column].std(ddof=1) == pytest.approx(sd, rel=1e-2), column
    r = np.corrcoef(np.array([d[c] for c in columns]))
    assert np.abs(r[np.triu_indices(n, 1)]).max() < 0.02
    taper = tuple(mean * 0.9 ** k for k in range(n))
    own = _draw_all(uq, {"beads.radius": taper, "striker.drop_height": 0.01})
    for column, centre in zip(columns, taper, strict=True):
        assert abs(own[column].mean() - centre) < 1e-3 * centre, column
        assert own[column].std(ddof=1) == pytest.approx(0.021 * centre, rel=1e-2), column
    shared = parse_uncertainty(_section({"beads.radius": {"normal": ["nominal", "2.1 %"]}}),
                               "s.yaml", bead_count=n)
    assert shared.keys == ("beads.radius",) and shared.dimensions == 1


@pytest.mark.parametrize(("inputs", "message"), [
    ({"striker.drop_height": {"normal": ["nominal", "1 %"], "per_bead": True}},
     "s.yaml: uncertainty.inputs.striker.drop_height: expected per_bead on a per-bead key "
     "(beads.radius, beads.mass), got per_bead: true on striker.drop_height, a key of one "
     "value"),
    ({"beads.mass": {"normal": ["nominal", "1 %"], "per_bead": "yes"}},
     "s.yaml: uncertainty.inputs.beads.mass.per_bead: expected true or false, got 'yes'"),
    ({"beads.mass": {"per_bead": True}},
     "s.yaml: uncertainty.inputs.beads.mass: expected one of {normal: [mean, sd]} | {uniform: "
     "[lo, hi]} | {lognormal: [median, sd of ln]} | {truncnormal: [mean, sd, lo, hi]} (and "
     "per_bead: true | false), got {per_bead: true}"),
])
def test_a_bad_per_bead_is_refused_in_one_line(inputs, message):
    """issue 23 item 7: per_bead on a key of one value, a per_bead that is not true or
    false, or a per_bead without a distribution is refused in one line naming the input."""
    assert _refused(_section(inputs)) == message
