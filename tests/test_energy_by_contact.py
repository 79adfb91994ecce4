"""The energy account's contact dissipation split by contact type (issue 15 item 6)."""

from __future__ import annotations

import math

import pytest
from click.testing import CliRunner

from granchain.assembly import CONTACT_TYPES
from granchain.config import build_config
from granchain.core.structs import DISSIPATION_CHANNELS
from granchain.energy import CHANNEL_TOTALS, format_by_contact, key, split_of
from granchain.executors import SerialExecutor
from granchain.models import chain1d, dem
from granchain.store import Store
from granchain.sweep import run_sweep
from granchain_cli.main import cli
from tests.scenes import make_scene

REDUCED = {"beads.count": 5, "solver.t_end": "0.6 ms"}
LEVELS = [("chain1d", 0.0, {}, integrator) for integrator in
          ("verlet", "takahashi_imada", "dopri5")] + [
    (level, 4e-3, {"guides.elements": 8, "guides.rigid": level == "dem2d"}, integrator)
    for level in ("dem2d", "dem-fe") for integrator in ("verlet", "dopri5")]


def run(level: str, offset: float, overrides: dict, integrator: str):
    scene = make_scene({**REDUCED, **overrides, "solver.model": level,
                        "solver.integrator": integrator}, mass=56.5e-3, offset=offset)
    result = chain1d.simulate(scene) if level == "chain1d" else dem.simulate(scene, level)
    return result, split_of({f"meta_{k}": v for k, v in result.meta.items()})


@pytest.mark.parametrize(("level", "offset", "overrides", "integrator"), LEVELS)
def test_the_split_sums_to_the_totals(level, offset, overrides, integrator):
    """issue 15 item 6: on every level and integrator the split of each contact dissipation
    over the contact types sums to the account's total at its last sample (to rounding: the
    same terms, summed in another order), and it holds the types the level has."""
    result, split = run(level, offset, overrides, integrator)
    h = result.histories
    totals = ({"normal": h["energy_dissipated"][-1]} if level == "chain1d" else
              {c: h[CHANNEL_TOTALS[c]][-1] for c in DISSIPATION_CHANNELS})
    assert set(split) == set(totals)
    types = set(CONTACT_TYPES) - ({"bead_guide"} if level == "chain1d" else set())
    for channel, total in totals.items():
        assert set(split[channel]) == types
        assert total > 0
        assert math.fsum(split[channel].values()) == pytest.approx(total, rel=1e-13, abs=0)
        assert all(v >= 0 for v in split[channel].values()), split[channel]


def test_each_type_books_only_its_own_contacts():
    """issue 15 item 6: with no friction on the steel contacts only the bead-guide contacts
    slide, and with the guides' alpha_n at 0 (contact.alpha_n per role, item 4) their normal
    dashpots dissipate nothing while the steel contacts' still do."""
    _, split = run("dem-fe", 4e-3, {"guides.elements": 8, "contact.friction.steel_steel": 0.0,
                                    "contact.alpha_n": {"steel_steel": 0.05,
                                                        "steel_guide": 0.0}}, "verlet")
    assert split["normal"]["bead_guide"] == 0.0
    assert min(split["normal"][t] for t in ("striker_bead", "bead_bead", "bead_sensor")) > 0
    assert split["sliding"]["bead_guide"] > 0
    assert [split["sliding"][t] for t in ("striker_bead", "bead_bead", "bead_sensor")] == [
        0.0, 0.0, 0.0]


def test_format_by_contact_prints_mJ_and_takes_its_attributes():
    """issue 15 item 6: show's table (mJ, '-' for a type the run does not have, the row's
    sum); other attributes stay."""
    attrs = {"meta_" + key("normal", "striker_bead"): 1e-3,
             "meta_" + key("normal", "bead_bead"): 2.5e-3,
             "meta_" + key("normal", "bead_sensor"): 0.5e-3, "meta_integrator": "verlet"}
    text = format_by_contact(attrs)
    assert text == ("dissipated by contact type (mJ):\n"
                    "                striker_bead     bead_bead   bead_sensor    bead_guide"
                    "           sum\n"
                    "  normal                   1           2.5           0.5             -"
                    "             4\n")
    assert attrs == {"meta_integrator": "verlet"}
    assert format_by_contact({}) == ""


def test_show_prints_the_split_of_a_stored_run(tmp_path):
    """issue 15 item 6: the split is stored with the run and `granchain show RUN_ID` shows
    it."""
    raw = {"name": "split", "offsets": ["4 mm"], "striker": {"masses": ["56.5 g"]},
           "beads": {"count": 5}, "guides": {"elements": 8}, "solver": {"t_end": "0.6 ms"}}
    path = tmp_path / "split.h5"
    run_sweep(build_config(raw), path, SerialExecutor())
    with Store(path) as store:
        (run_id,) = store.run_ids()
        stored = split_of(store.run(run_id).attrs)
    assert set(stored) == set(DISSIPATION_CHANNELS)
    out = CliRunner().invoke(cli, ["show", str(path), run_id])
    assert out.exit_code == 0, out.output
    lines = out.output.splitlines()
    at = lines.index("dissipated by contact type (mJ):")
    assert lines[at + 2].split()[0] == "normal"
    row = [float(v) for v in lines[at + 2].split()[1:]]
    assert row == pytest.approx([stored["normal"][t] * 1e3 for t in CONTACT_TYPES]
                                + [math.fsum(stored["normal"].values()) * 1e3], rel=1e-5)
    assert "meta_dissipated_normal_bead_bead_J" not in out.output
