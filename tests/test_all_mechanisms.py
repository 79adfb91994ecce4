"""Every mechanism of issue 15 on at once: the energy account closes."""

from __future__ import annotations

import numpy as np
import pytest

from granchain.models.base import simulate
from granchain.scene import impact_energy
from tests.scenes import MECHANISMS, make_scene

ALL_ON = [name for name in MECHANISMS if name.startswith("all on")]


@pytest.mark.parametrize("name", ALL_ON)
def test_the_energy_balance_closes_with_every_mechanism_on(name):
    """issue 15 item 6: tubes, viscoelastic guides or the top plate, the top slider, damping
    per role and the transducer together, 678 g at 40.5 mm: every dissipation channel works
    (each one positive) and the account closes to 1e-5 of the impact energy (each alone
    closes to 3e-6; the viscoelastic guides with the top plate are refused at load, as they
    did not, 3e-2)."""
    scene = make_scene({**MECHANISMS[name], "solver.t_end": "5 ms"}, mass=678e-3, offset=40.5e-3)
    result = simulate(scene)
    assert result.status == "ok" and result.model == "dem-fe"
    h = result.histories
    channels = ["normal", "tangential", "sliding", "top_slider"]
    if "viscoelastic" in name:
        channels.append("viscoelastic")
    for channel in channels:
        assert h[f"energy_dissipated_{channel}"][-1] > 0, channel
    assert "sensor_signal" in h
    assert np.max(np.abs(h["energy_error"])) < 1e-5 * impact_energy(scene)
