"""Damping per contact role: contact.alpha_n and contact.alpha_t_ratio as one number or a map
of the roles contact.friction uses (issue 15 item 4)."""

from __future__ import annotations

import pytest

from granchain.assembly import bead_guide_hertz, tsuji_coefficient
from granchain.config import ConfigError, apply_overrides, build_config
from granchain.core.structs import (
    GUIDE_TANGENTIAL_DAMPING,
    GUIDE_TSUJI,
    PAIR_TANGENTIAL_DAMPING,
    PAIR_TSUJI,
)
from granchain.models.base import normal_contacts
from granchain.models.dem import contact_table
from granchain.roles import RoleValues
from granchain.scene import (
    canonical,
)
from tests.core.test_dem2d import R_G, Kernel, R

CURVED = {"offsets": [40.5e-3]}


def scene_of(*overrides: str, raw: dict | None = None):
    return build_config(apply_overrides(raw or CURVED, overrides)).scenes[0]


def test_a_scalar_then_one_role_keeps_the_scalar_for_the_other_roles():
    """issue 15 item 4: ``contact.alpha_n=0.05`` then ``--set contact.alpha_n.steel_guide=0.1``
    is 0.05 on the steel contacts and 0.1 on the guides, not a one-key map; a role left out
    of a map keeps the key's default."""
    both = scene_of("contact.alpha_n=0.05", "contact.alpha_n.steel_guide=0.1")
    assert both.contact.alpha_n == RoleValues(steel_steel=0.05, steel_guide=0.1)
    assert both.contact.damping("steel_steel") == (0.05, pytest.approx(0.5))
    assert both.contact.damping("steel_guide") == (0.1, pytest.approx(1.0))
    in_file = scene_of("contact.alpha_t_ratio.steel_guide=3",
                       raw={**CURVED, "contact": {"alpha_t_ratio": 4}})
    assert in_file.contact.alpha_t_ratio == RoleValues(steel_steel=4.0, steel_guide=3.0)
    alone = scene_of("contact.alpha_n.steel_guide=0.1")
    assert alone.contact.alpha_n == RoleValues(steel_steel=0.01, steel_guide=0.1)


def test_the_roles_reach_the_contact_tables_of_every_level():
    """issue 15 item 4: steel_steel sets the striker, bead-bead and sensor contacts (chain1d and
    the 2-D levels alike), steel_guide the bead-guide law."""
    plain = scene_of("contact.alpha_n=0.05")
    roles = scene_of("contact.alpha_n=0.05", "contact.alpha_n.steel_guide=0.4",
                     "contact.alpha_t_ratio.steel_guide=2")
    a, gamma = normal_contacts(roles)
    assert (gamma == normal_contacts(plain)[1]).all()
    table = contact_table(roles)
    assert (table.pairs[:, PAIR_TSUJI] == gamma).all()
    assert (table.pairs[:, PAIR_TANGENTIAL_DAMPING] == 10.0 * gamma).all()
    gn = tsuji_coefficient(0.4, roles.beads.mass, bead_guide_hertz(roles))
    assert (table.guide[:, GUIDE_TSUJI] == gn).all()
    assert (table.guide[:, GUIDE_TANGENTIAL_DAMPING] == 2.0 * gn).all()
    assert contact_table(plain).guide[0, GUIDE_TSUJI] == pytest.approx(gn / 8, rel=1e-15)


def test_a_scalar_or_a_map_of_equal_values_keeps_the_run_id():
    """issue 15 item 4: a scalar, and a map whose roles agree, hold one float and share the
    run id (the paper's ids stay, tests/test_run_ids.py); differing roles enter the id."""
    default = scene_of()
    same = scene_of("contact.alpha_n={steel_steel: 0.01, steel_guide: 0.01}")
    assert same.contact.alpha_n == 0.01 and same.run_id == default.run_id
    assert scene_of("contact.alpha_n=0.05").run_id == scene_of(
        "contact.alpha_n={steel_steel: 0.05, steel_guide: 0.05}").run_id
    keys = {k: v for k, v in canonical(scene_of("contact.alpha_n.steel_guide=0.1")).items()
            if k.startswith("contact.")}
    assert keys == {"contact.alpha_n.steel_guide": 0.1, "contact.alpha_n.steel_steel": 0.01}


@pytest.mark.parametrize(("override", "message"), [
    ("contact.alpha_n.steel_glass=0.1",
     "--set contact.alpha_n.steel_glass=0.1: contact.alpha_n.steel_glass: unknown role of "
     "contact.alpha_n, expected one of steel_steel | steel_guide (did you mean 'steel_steel'?)"),
    ("contact.alpha_n.steel_guide=-1",
     "--set contact.alpha_n.steel_guide=-1: contact.alpha_n.steel_guide: expected a value >= 0,"
     " got -1"),
])
def test_a_bad_role_or_value_is_refused_in_one_line(override, message):
    """issue 15 item 4: the message names the --set, the role's key, what was expected."""
    from granchain.config import Origins, _apply, _build_config

    raw, set_by = _apply(CURVED, [override])
    with pytest.raises(ConfigError) as err:
        _build_config(raw, Origins("cfg.yaml", set_by))
    assert str(err.value) == message


@pytest.mark.parametrize(("alpha", "restitution"), [(0.0766, 0.90), (0.4044, 0.60)])
def test_steel_on_ptfe_restitution_maps_to_the_documented_alpha(alpha, restitution):
    """issue 15 item 4: a bead hitting a rigid guide with contact.alpha_n.steel_guide = alpha
    rebounds at e of Tsuji's relation (docs/model.md section 2.5: e = 0.9 <-> 0.077,
    e = 0.6 <-> 0.40), whatever the steel contacts' alpha."""
    scene = scene_of(f"contact.alpha_n.steel_guide={alpha}")
    k = Kernel([[0.0, 1.0 + R + R_G + 1e-7]], gravity=0.0,
               gamma_n=contact_table(scene).guide[0, GUIDE_TSUJI])
    v0 = 0.3
    k.vel[0, 1] = -v0
    k.run(1e-7, 20000)  # 2 ms: the bead-on-PTFE contact lasts 0.76 ms
    assert k.vel[0, 1] / v0 == pytest.approx(restitution, abs=1e-3)
