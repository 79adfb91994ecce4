"""The fold check's bound (geometry.surely_unfolded): a chain it calls unfolded never folds
by the march's own answer (geometry.fold_excess), so the config's check skips the march for
it and refuses exactly what it refused before."""

from __future__ import annotations

import itertools
import math

import pytest

from granchain import geometry
from granchain.config import ConfigError, load_config


@pytest.mark.parametrize("shape", ["sine", "clamped"])
def test_a_chain_the_bound_calls_unfolded_never_folds(shape):
    """Over bead counts, radii (equal and tapered), reaches and offsets up to the fold,
    the bound never calls a folding chain unfolded, and it calls most of the unfolded
    ones so (the march is skipped for them)."""
    calls = unfolded = 0
    for count, radius, reach_ratio in itertools.product(
            (2, 3, 8, 21, 60), (9.53e-3, 1e-3, (6e-3, 7e-3, 8e-3)), (1.2, 1.7, 3.0)):
        if isinstance(radius, tuple):
            if count != 3:
                continue
        big = max(radius) if isinstance(radius, tuple) else radius
        reach = reach_ratio * big
        height = geometry.chain_height(shape, 0.0, count, radius)
        for fraction in (1e-3, 0.01, 0.03, 0.06, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35):
            offset = fraction * height
            excess = geometry.fold_excess(shape, offset, count, radius, reach)
            sure = geometry.surely_unfolded(shape, offset, count, radius, reach)
            assert not (sure and excess >= 0.0), (count, radius, reach, offset, excess)
            calls += excess < 0.0
            unfolded += sure
    assert unfolded >= 0.5 * calls


def test_the_bound_says_nothing_of_an_arc_a_straight_chain_or_a_long_one():
    assert not geometry.surely_unfolded("arc", 0.04, 21, 9.53e-3, 0.016)
    assert not geometry.surely_unfolded("sine", 0.0, 21, 9.53e-3, 0.016)
    long_chain = math.ceil(geometry.SURELY_UNFOLDED_LENGTH / (2 * 9.53e-3)) + 2
    assert not geometry.surely_unfolded("sine", 0.04, long_chain, 9.53e-3, 0.016)


def test_the_papers_curved_chains_skip_the_march_and_a_folding_offset_is_still_refused():
    """The paper's offsets (up to 40.5 mm, 21 beads of 9.53 mm, 15.9 mm to the guides'
    axes) are sure not to fold; a folding one (two beads bowed 5 mm) is not, and is refused
    as before."""
    for offset in (24.1e-3, 40.5e-3):
        assert geometry.surely_unfolded("sine", offset, 21, 9.53e-3, 9.53e-3 + 6.35e-3)
    assert not geometry.surely_unfolded("sine", 5e-3, 2, 9.53e-3, 9.53e-3 + 6.35e-3)
    with pytest.raises(ConfigError, match=r"offsets\[0\]: .*inner guide would fold over "):
        load_config("configs/smoke.yaml", ("offsets=[5 mm]", "beads.count=2"))
