"""Sobol' indices through Saltelli's design (SALib) and the inputs' inverse CDFs, against
the Ishigami function's analytic indices (issue 16 item 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from SALib.test_functions import Ishigami

from granchain.config import ConfigError
from granchain.study.sensitivity import design, parse_sensitivity, sobol_indices
from granchain.study.uncertainty import parse_uncertainty

# Ishigami, a = 7, b = 0.1: V = a^2/8 + b pi^4/5 + b^2 pi^8/18 + 1/2; V1 = (1 + b pi^4/5)^2/2,
# V2 = a^2/8, V13 = b^2 pi^8 (1/18 - 1/50), V3 = 0 (Saltelli et al., Global Sensitivity
# Analysis: The Primer, 2008, section 4.9)
A, B = 7.0, 0.1
V = A**2 / 8 + B * math.pi**4 / 5 + B**2 * math.pi**8 / 18 + 0.5
V1, V2, V13 = 0.5 * (1 + B * math.pi**4 / 5) ** 2, A**2 / 8, B**2 * math.pi**8 * (1 / 18 - 1 / 50)
S1 = (V1 / V, V2 / V, 0.0)
ST = ((V1 + V13) / V, V2 / V, V13 / V)
KEYS = ("beads.radius", "contact.friction.steel_guide", "striker.drop_height")  # x1, x2, x3


def test_the_analytic_indices_are_the_known_ones():
    """issue 16 item 4: the reference values themselves (S1 = 0.3139, 0.4424, 0; ST =
    0.5576, 0.4424, 0.2437)."""
    assert S1 == pytest.approx((0.3139, 0.4424, 0.0), abs=1e-4)
    assert ST == pytest.approx((0.5576, 0.4424, 0.2437), abs=1e-4)


@pytest.mark.parametrize("second_order", [False, True])
def test_ishigami_indices_within_their_confidence_intervals(second_order):
    """issue 16 item 4: Saltelli's N (2D + 2) (or N (D + 2)) rows on the unit cube, mapped
    through uniform [-pi, pi] inverse CDFs, give S1 and ST of Ishigami within their 95 %
    confidence intervals of the analytic values (and within 0.1)."""
    uq = parse_uncertainty({"samples": 1, "sampling": "lhs", "seed": 5, "inputs": {
        key: {"uniform": [-math.pi, math.pi]} for key in KEYS}}, "s.yaml")
    sens = parse_sensitivity({"method": "sobol", "samples": 1024,
                              "second_order": second_order}, "s.yaml")
    u = design(uq, sens)
    assert u.shape == (1024 * (8 if second_order else 5), 3)
    x = np.column_stack([inp.ppf(u[:, j], 0.0) for j, inp in enumerate(uq.inputs)])
    table = sobol_indices(uq.keys, Ishigami.evaluate(x, A, B), sens, seed=1)
    assert table.attrs["N"] == 1024 and table.attrs["D"] == 3
    for j, key in enumerate(KEYS):
        row = table.loc[key]
        assert abs(row["S1"] - S1[j]) <= max(row["S1_conf"], 1e-3), (key, row)
        assert abs(row["ST"] - ST[j]) <= max(row["ST_conf"], 1e-3), (key, row)
        assert abs(row["S1"] - S1[j]) < 0.1 and abs(row["ST"] - ST[j]) < 0.1
        assert 0 < row["S1_conf"] < 0.1 and 0 < row["ST_conf"] < 0.1


def test_a_block_with_a_missing_value_is_left_out_whole():
    """issue 16 item 4: a failed run (NaN) drops its base sample's block of D + 2 rows;
    the indices come from the N - 1 complete blocks, equal to analysing those alone."""
    uq = parse_uncertainty({"samples": 1, "sampling": "lhs", "seed": 5, "inputs": {
        key: {"uniform": [-math.pi, math.pi]} for key in KEYS}}, "s.yaml")
    sens = parse_sensitivity({"samples": 64}, "s.yaml")
    u = design(uq, sens)
    y = Ishigami.evaluate(np.column_stack([inp.ppf(u[:, j], 0.0)
                                           for j, inp in enumerate(uq.inputs)]))
    holed = y.copy()
    holed[5 * 3 + 2] = np.nan  # block 3 of 64
    table = sobol_indices(uq.keys, holed, sens, seed=1)
    assert table.attrs["N"] == 63 and table.attrs["runs"] == 63 * 5
    kept = np.delete(y.reshape(64, 5), 3, axis=0).ravel()
    from SALib.analyze import sobol

    direct = sobol.analyze({"num_vars": 3, "names": list(KEYS), "bounds": [[0, 1]] * 3},
                           kept, calc_second_order=False, num_resamples=1000, seed=1)
    assert table["S1"].to_numpy() == pytest.approx(direct["S1"], rel=1e-12)
    assert table["ST"].to_numpy() == pytest.approx(direct["ST"], rel=1e-12)


@pytest.mark.parametrize(("raw", "message"), [
    ({"method": "morris"}, "s.yaml: sensitivity.method: expected one of sobol, got 'morris'"),
    ({"samples": 100}, "s.yaml: sensitivity.samples: expected a power of 2 (Saltelli's design "
     "is built on Sobol' points, balanced in powers of 2 only), got 100 (nearest: 64 or 128)"),
    ({"samples": 64, "second_order": "yes"},
     "s.yaml: sensitivity.second_order: expected true or false, got 'yes'"),
    ({"samples": 64, "N": 3}, "s.yaml: sensitivity.N: unknown key (expected method, samples, "
     "second_order)"),
])
def test_bad_sensitivity_sections_get_one_line(raw, message):
    """issue 16 item 4: a bad sensitivity section is one line naming its key."""
    with pytest.raises(ConfigError) as info:
        parse_sensitivity(raw, "s.yaml")
    assert str(info.value) == message
