"""The 2-D kernels of the plain chain (``mechanisms`` None: no Rayleigh damping, Maxwell
arms, top plate or slider, or consistent guide mass) against the kernels with every
mechanism's code (True): the same floats where the scene has none, a refusal where it has
one, and a scene's kernel variant that says which of the two its runs call (issue 25
item 3: the plain chain's kernels compile without the mechanisms' code)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from granchain.core.dem2d import (
    dem2d_energy,
    dem2d_forces,
    dem2d_work,
    integrate_dem2d,
    mechanisms_of,
)
from granchain.core.structs import (
    ENERGY_ENTRIES,
    Dem2dVelocities,
    Dem2dVerletRun,
    dem2d_histories,
)
from granchain.models import dem
from granchain.models.base import kernel_variant
from granchain.scene import impact_energy
from tests.scenes import PLATE, SLIDER, VISCO, make_scene

SHORT = {"solver.t_end": "1 ms"}
WITH_MECHANISMS = {"Rayleigh damping": {"guides.rayleigh_alpha": "3 Hz"},
                   "Maxwell arms": VISCO, "consistent mass": {"guides.mass_matrix": "consistent"},
                   "top plate": PLATE, "top slider": SLIDER}


def _setup(overrides: dict, level: str = "dem-fe"):
    scene = make_scene(SHORT | overrides, mass=28.2e-3, offset=40.5e-3)
    s = dem.setup(scene, level)
    x = dem.initial_state(s)
    return scene, s, x


@pytest.mark.parametrize("level", ["dem-fe", "dem2d"])
def test_the_plain_chains_kernels_give_the_floats_of_the_kernels_with_mechanisms(level):
    """The paper's scene (no mechanism) settled and run 1 ms through integrate_dem2d with
    ``mechanisms`` None and True: every history, extremum and end state bit for bit (the
    branches None prunes are never taken here)."""
    scene, s, x = _setup({}, level)
    assert mechanisms_of(s.model) is None
    dem.settle(scene, s, x)
    dem.at_impact(scene, s, x)
    p = dem.run_plan(scene, s)
    run = Dem2dVerletRun(dt=p.dt, n_steps=p.steps, fast_every=p.strides["t"],
                         slow_every=p.strides["t_guide"], energy_scale=impact_energy(scene),
                         energy_tolerance=scene.solver.energy_tolerance,
                         switch_step=p.switch_step, slow_multiple=p.slow_multiple)
    ends = []
    for mechanisms in (None, True):
        y = copy.deepcopy(x)
        out = dem2d_histories(p.samples["t"], p.samples["t_guide"], s.monitor,
                              scene.beads.count + 1)
        status, *_ = integrate_dem2d(s.model, y, run, out, None, None, None, mechanisms)
        assert status == 0
        ends.append((out, y))
    (plain, y_plain), (full, y_full) = ends
    for a, b in zip(plain, full, strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(y_plain, y_full, strict=True):
        np.testing.assert_array_equal(a, b)
    assert plain.contact_force[:, -1].max() > 0.0  # the impact reached the sensor


@pytest.mark.parametrize("name", list(WITH_MECHANISMS))
def test_the_plain_chains_kernels_refuse_a_model_with_a_mechanism(name):
    """Each mechanism makes the model one the plain kernels refuse: dem2d_forces,
    dem2d_energy and integrate_dem2d raise, naming the argument, rather than leave the
    mechanism out; with True they run it."""
    _, s, x = _setup(WITH_MECHANISMS[name])
    assert mechanisms_of(s.model) is True
    work = dem2d_work(x.pos.shape[0], s.frame.n_dof, s.model.guides)
    springs = Dem2dVelocities(x.vel, x.spin, x.guide_vel)
    with pytest.raises(ValueError, match="need mechanisms=True"):
        dem2d_forces(s.model, x, springs, 0.0, work, None, None, None)
    with pytest.raises(ValueError, match="need mechanisms=True"):
        dem2d_energy(s.model, x, work, np.zeros(ENERGY_ENTRIES), None, None, False, None)
    run = Dem2dVerletRun(dt=1e-8, n_steps=2, fast_every=1, slow_every=1, energy_scale=1.0,
                         energy_tolerance=1e300)
    with pytest.raises(ValueError, match="need mechanisms=True"):
        integrate_dem2d(s.model, x, run, dem2d_histories(3, 3, s.monitor), None, None, None,
                        None)
    dem2d_forces(s.model, x, springs, 0.0, work, None, None, True)
    assert np.isfinite(work.guide_force).all()


@pytest.mark.parametrize("name", ["none", "rigid guides", *WITH_MECHANISMS])
def test_a_scenes_kernel_variant_names_the_mechanisms_its_model_has(name):
    """models.dem.kernel_mechanisms reads from the scene what core.dem2d.mechanisms_of
    finds in the model setup builds, so the pre-pass prepares the variant the runs call;
    rigid guides (dem2d) have none of the mechanisms whatever the keys say."""
    overrides, level = {"none": ({}, "dem-fe"),
                        "rigid guides": ({"guides.rigid": True,
                                          "guides.rayleigh_alpha": "3 Hz"}, "dem2d")}.get(
        name, (WITH_MECHANISMS.get(name), "dem-fe"))
    scene, s, _ = _setup(overrides, level)
    found = mechanisms_of(s.model) is not None
    assert dem.kernel_mechanisms(scene, level) == found == (name in WITH_MECHANISMS)
    variant = kernel_variant(scene)
    assert variant.level == level and variant.mechanisms == found
    assert ("mechanisms" in variant.label) == found
