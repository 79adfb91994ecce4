"""The assembly's one per-contact layout (issue 23 item 1): each contact row carries its
role's normal law id and the law's own parameter row (contact_laws.PARAM_*, built by the
law's twin), the tangential columns beside; the kernels' law rows are its slices."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain import assembly
from granchain.assembly import (
    LAW_COLUMNS,
    LAW_FRICTION,
    LAW_HERTZ_A,
    LAW_MINDLIN,
    LAW_TANGENTIAL_DAMPING,
    LAW_TSUJI,
    NORMAL_LAW,
    ROLE_BEAD_GUIDE,
    assemble,
    yield_pressure,
)
from granchain.contact_laws import LAW_PARAMS, LAWS, PARAM_HERTZ, PARAM_TSUJI
from granchain.models.base import chain_laws, guide_laws, normal_contacts
from granchain.roles import CONTACT_ROLES, of_role
from tests.scenes import reduced_scene

MIXES = [("hertz", "hertz"), ("thornton", "hertz"), ("hertz", "thornton"),
         ("thornton", "thornton")]


def _scene(bead_bead: str, bead_guide: str):
    return reduced_scene("dem-fe", contact__normal_law__steel_steel=bead_bead,
                         contact__normal_law__steel_guide=bead_guide)


@pytest.mark.parametrize(("bead_bead", "bead_guide"), MIXES)
def test_each_contact_row_holds_its_roles_law_and_the_twins_row(bead_bead, bead_guide):
    """issue 23 item 1: every contact row's law id is its role's contact.normal_law; its
    columns 0..LAW_PARAMS - 1 are that law's twin row of the contact's own R*, E*, m*, the
    role's alpha_n and yield pressure, bit for bit; beside them Mindlin's 8 sqrt(R*) G*,
    the tangential dashpot alpha_t_ratio x gamma_n and the role's mu (one tube: no holder)."""
    scene = _scene(bead_bead, bead_guide)
    x = assemble(scene)
    assert x.params.shape == (2 * x.count + 1, LAW_COLUMNS) and LAW_COLUMNS == LAW_PARAMS + 3
    assert (LAW_HERTZ_A, LAW_TSUJI) == (PARAM_HERTZ, PARAM_TSUJI)
    mu = {"steel_steel": scene.contact.mu_steel_steel,
          "steel_guide": scene.contact.mu_steel_guide}
    for r in range(x.params.shape[0]):
        role = CONTACT_ROLES[1 if x.role[r] == ROLE_BEAD_GUIDE else 0]
        law = LAWS[scene.contact.law(role)]
        assert x.law[r] == law.law_id
        p_y = yield_pressure(scene, role) if law.needs_yield_pressure else None
        alpha, ratio = scene.contact.damping(role)[0], of_role(scene.contact.alpha_t_ratio, role)
        want = law.params(float(x.r_eff[r]), float(x.e_eff[r]), float(x.m_eff[r]), alpha, p_y)
        assert np.array_equal(x.params[r, NORMAL_LAW], want)
        assert x.params[r, LAW_MINDLIN] == assembly.mindlin_coefficient(x.r_eff[r], x.g_eff[r])
        assert x.params[r, LAW_TANGENTIAL_DAMPING] == ratio * want[PARAM_TSUJI]
        assert x.params[r, LAW_FRICTION] == mu[role]


@pytest.mark.parametrize(("bead_bead", "bead_guide"), MIXES)
def test_the_kernels_law_rows_are_slices_of_the_assembly(bead_bead, bead_guide):
    """issue 23 item 1: models.base.chain_laws is the assembly's chain rows (ids and law
    columns) and guide_laws its bead-guide rows, one per bead and guide line, as fresh
    C-contiguous writable arrays (the assembly's are read-only); a role whose law is Hertz
    gives None (the kernels compile their Hertz loop alone); the Hertz kernels' A and
    gamma_n (normal_contacts) are the same columns."""
    scene = _scene(bead_bead, bead_guide)
    x = assemble(scene)
    assert not x.params.flags.writeable and not x.law.flags.writeable
    for rows, got, law in ((x.chain, chain_laws(scene), bead_bead),
                           (x.guide, guide_laws(scene, 2), bead_guide)):
        if law == "hertz":
            assert got is None
            continue
        ids, params = got
        lines = 2 if rows == x.guide else 1
        assert np.array_equal(ids, np.repeat(x.law[rows], lines))
        assert np.array_equal(params, np.repeat(x.params[rows, NORMAL_LAW], lines, axis=0))
        assert params.flags.c_contiguous and params.flags.writeable and ids.flags.writeable
    a, gamma = normal_contacts(scene)
    assert np.array_equal(a, x.params[x.chain, LAW_HERTZ_A])
    assert np.array_equal(gamma, x.params[x.chain, LAW_TSUJI])


def test_hertz_rows_keep_the_coefficients_floats():
    """issue 23 item 1: the Hertz columns the kernels read are the assembly's closed forms
    with the same operations in the same order, A = (4/3) sqrt(R*) E* and gamma_n = alpha
    sqrt(m* A), bit for bit (configs/paper.yaml's 52 runs stay bit-identical:
    benchmarks/compare_stores.py), and a holder's B is n cos^(5/2) theta times the tube's."""
    for holder in ({}, {"guides__tubes_per_side": 2, "guides__tube_angle": "45 deg"}):
        scene = reduced_scene("dem-fe", **holder)
        x = assemble(scene)
        n, c = scene.guides.tubes_per_side, scene.guides.tube_cos
        for r in range(x.params.shape[0]):
            role = CONTACT_ROLES[1 if x.role[r] == ROLE_BEAD_GUIDE else 0]
            a = assembly.hertz_coefficient(float(x.r_eff[r]), float(x.e_eff[r]))
            gamma = assembly.tsuji_coefficient(scene.contact.damping(role)[0],
                                               float(x.m_eff[r]), a)
            if x.role[r] == ROLE_BEAD_GUIDE and n > 1:
                a, gamma = n * c**2.5 * a, n * c**2.25 * gamma
                assert c == pytest.approx(math.sqrt(0.5), rel=1e-15)
            assert x.params[r, LAW_HERTZ_A] == a and x.params[r, LAW_TSUJI] == gamma
