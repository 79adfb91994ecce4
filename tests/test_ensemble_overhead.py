"""What an ensemble's run costs outside its kernel (issue 25 item 4): the pool's workers keep
to one BLAS thread and run the runs that share a cache key on the worker that built it, and
the settle's cache key leaves out the contacts' damping and friction. None of it changes a
result: a cache hit is the cold value's copy, whatever worker or order."""

from __future__ import annotations

import os
from collections import deque

import numpy as np

from granchain import sweep
from granchain.executors import (
    WORKER_BLAS_THREADS,
    ProcessPoolExecutor,
    SerialExecutor,
    _interned,
    _openblas,
    _pick,
    _Worker,
)
from granchain.models import dem, settle
from tests.conftest import make_scene


def blas_environment(_x: int) -> dict[str, str | None]:
    return {k: os.environ.get(k) for k in WORKER_BLAS_THREADS}


def _worker(keys=()):
    w = _Worker.__new__(_Worker)  # no process: _pick reads the keys alone
    w.keys = deque(keys, maxlen=16)
    return w


def test_pool_workers_run_one_blas_thread_and_the_driver_keeps_its_environment(monkeypatch):
    """issue 25 item 4: a worker's BLAS threads are 1 (the small dense solves of a run's
    setup ran 10-100 times slower with OpenBLAS threads competing with the other workers),
    unless the environment sets its own; the driver's environment is left as it was."""
    for k in WORKER_BLAS_THREADS:
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")  # the user's own value stays
    ex = ProcessPoolExecutor(1)
    try:
        [(_, got)] = list(ex.map_unordered(blas_environment, [0]))
    finally:
        ex.close()
    assert got == {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "3"}
    assert "OPENBLAS_NUM_THREADS" not in os.environ and "OMP_NUM_THREADS" not in os.environ
    assert os.environ["MKL_NUM_THREADS"] == "3"


def test_a_free_worker_takes_an_item_of_its_own_key_then_a_fresh_one_then_any():
    """issue 25 item 4: the pool's choice for a free worker (``_pick``): the first queued
    item of a key it ran, else the first of a key no other worker ran (or of none), else the
    first; the key it takes becomes its most recent one."""
    keys = ["a", "b", None, "c", "b"]
    mine, theirs = _worker(["b"]), _worker(["a", "c"])
    queue = deque(range(5))
    assert _pick(queue, keys, mine, [mine, theirs]) == 1  # its own key
    assert list(queue) == [0, 2, 3, 4] and list(mine.keys) == ["b"]
    assert _pick(queue, keys, mine, [mine, theirs]) == 4  # its own key again, further down
    assert _pick(queue, keys, mine, [mine, theirs]) == 2  # no key: anyone's
    assert _pick(queue, keys, mine, [mine, theirs]) == 0  # only theirs left: never waits
    assert list(mine.keys) == ["b", "a"] and list(queue) == [3]
    fresh = _worker()
    assert _pick(deque([0, 3]), ["a", "b", "x", "d"], fresh, [fresh, _worker(["a"])]) == 3
    assert list(fresh.keys) == ["d"]
    assert _pick(deque([2, 0]), keys, fresh, [fresh]) == 2  # no affinity: the first
    assert _pick(deque([4, 1]), None, fresh, [fresh]) == 4
    # the pool compares the keys as the ints of their first places
    assert _interned([("x", 1.0), None, "b", ("x", 1.0)]) == [0, None, 1, 0]


def test_a_sweep_groups_its_runs_by_the_caches_key():
    """issue 25 item 4: ``sweep.execute`` carries the affinity the pool reads: the two strikers
    of one row share it (offset, beads, guides); another offset or guide modulus does not."""
    light, heavy = (make_scene({}, mass=m, offset=0.0405) for m in (0.0141, 0.678))
    other = make_scene({"materials.ptfe.youngs_modulus": "500 MPa"}, mass=0.0141,
                       offset=0.0405)
    assert sweep.execute.affinity is sweep.cache_group
    assert sweep.cache_group(light) == sweep.cache_group(heavy)
    assert sweep.cache_group(other) != sweep.cache_group(light)
    assert sweep.cache_group(make_scene({}, mass=0.0141, offset=0.04)) != \
        sweep.cache_group(light)


def test_rows_that_change_only_the_beads_mass_share_one_guides_build():
    """issue 25 item 4: the guides' build (models.dem._guides) keys on the beads' count and
    radii (``Beads.shape``), not their mass: a row changing only the mass is a cache hit and
    groups with its row for the pool, and what it gets is its own cold build, bit for bit;
    a row changing the radius is not."""
    base = {"solver.t_end": "3 ms"}
    light = make_scene(base, mass=0.0282, offset=0.0405)
    massive = make_scene({**base, "beads.mass": "30 g"}, mass=0.0282, offset=0.0405)
    wider = make_scene({**base, "beads.radius": "9.6 mm"}, mass=0.0282, offset=0.0405)
    assert sweep.cache_group(massive) == sweep.cache_group(light)
    assert sweep.cache_group(wider) != sweep.cache_group(light)
    dem._guides.cache_clear()
    dem.setup(light, "dem-fe")
    hit = dem.setup(massive, "dem-fe")
    assert dem._guides.cache_info().misses == 1
    dem.setup(wider, "dem-fe")
    assert dem._guides.cache_info().misses == 2
    dem._guides.cache_clear()
    cold = dem.setup(massive, "dem-fe")
    assert np.array_equal(hit.geometry.beads, cold.geometry.beads)
    assert all(np.array_equal(a, b) for p, q in zip(hit.geometry.guides, cold.geometry.guides,
                                                   strict=True) for a, b in zip(p, q, strict=True))
    assert hit.frame.n_dof == cold.frame.n_dof
    assert np.array_equal(hit.frame.free, cold.frame.free)
    assert hit.frame.eigen(1, guide=0)[0][0] == cold.frame.eigen(1, guide=0)[0][0]
    assert np.array_equal(hit.model.bodies.beads, cold.model.bodies.beads)


def _settle_once(scene):
    s = dem.setup(scene, "dem-fe")
    x = dem.initial_state(s)
    diag = settle.settle(scene, s, x)
    return (x.pos, x.guide_dof, x.guide_element, x.guide_search), diag


def test_rows_that_change_only_damping_and_friction_share_one_settle():
    """issue 25 item 4: the settle's cache key leaves out the contacts' damping (Tsuji, the
    tangential one) and friction, which the frictionless settle at rest never reads: a row of
    a study that changes only them is a cache hit, and the state it gets is the one its own
    cold settle finds, bit for bit."""
    base = {"solver.t_end": "3 ms"}
    varied = {**base, "contact.alpha_n": 0.013, "contact.friction.steel_guide": 0.055,
              "contact.friction.steel_steel": 0.11}
    settle.settle_cache_clear()
    _settle_once(make_scene(base, mass=0.0282, offset=0.0405))
    hit, diag = _settle_once(make_scene(varied, mass=0.0282, offset=0.0405))
    assert diag["settle_cached"] == 1
    settle.settle_cache_clear()
    cold, diag = _settle_once(make_scene(varied, mass=0.0282, offset=0.0405))
    assert diag["settle_cached"] == 0
    settle.settle_cache_clear()
    assert all(np.array_equal(a, b) for a, b in zip(hit, cold, strict=True))


def test_the_pool_with_affinity_stores_the_serial_bits(tmp_path):
    """issue 25 item 4: a small curved study (two moduli x two strikers, its runs cut short)
    run by the pool of 2 with affinity gives every history bit-identical to the serial run."""
    from granchain.config import load_config
    from granchain.store import Store

    overrides = ["offsets=[40.5 mm]", "striker.masses=[14.1 g, 678 g]",
                 "solver.t_end=2.1 ms"]
    config = load_config("configs/paper.yaml", overrides)
    extra = load_config("configs/paper.yaml",
                        [*overrides, "materials.ptfe.youngs_modulus=0.5 GPa"])
    import dataclasses

    config = dataclasses.replace(config, scenes=tuple(config.scenes) + tuple(extra.scenes))
    stores = {}
    for name, ex in (("serial", SerialExecutor()), ("pool", ProcessPoolExecutor(2))):
        settle.settle_cache_clear()
        try:
            sweep.run_sweep(config, tmp_path / f"{name}.h5", ex)
        finally:
            ex.close()
        stores[name] = Store(tmp_path / f"{name}.h5")
    settle.settle_cache_clear()
    ids = [scene.run_id for scene in config.scenes]
    assert len(set(ids)) == 4
    for rid in ids:
        a, b = stores["serial"].run(rid), stores["pool"].run(rid)
        assert a.status == b.status == "ok"
        assert a.arrays.keys() == b.arrays.keys()
        for name in a.arrays:
            assert np.array_equal(a.arrays[name], b.arrays[name]), (rid, name)


def blas_thread_counts(_x: int) -> list[int]:
    return [get() for get, _ in _openblas()]


def test_the_serial_executor_runs_one_blas_thread_and_restores_the_count(monkeypatch):
    """issue 25 item 4: the serial executor runs each item with this process's OpenBLAS
    libraries (numpy's and scipy's) at one thread, as a pool worker, and leaves them as they
    were; an OPENBLAS_NUM_THREADS of the user's leaves them alone."""
    libs = _openblas()
    assert len(libs) >= 1
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    before = blas_thread_counts(0)
    [(_, inside)] = list(SerialExecutor().map_unordered(blas_thread_counts, [0]))
    assert inside == [1] * len(libs)
    assert blas_thread_counts(0) == before
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    [(_, inside)] = list(SerialExecutor().map_unordered(blas_thread_counts, [0]))
    assert inside == before


def test_the_damped_hessian_is_scipys_sum_entry_for_entry():
    """issue 25 item 4: the settle's H + lambda diag|H| (``settle._damped``, the CSC SuperLU
    factors) has the indices, index pointers and values of scipy's
    ``(H + lambda * sp.diags(scale)).tocsc()`` (so the same LDL^T ordering and factor),
    exact zeros dropped alike, and its levenberg scale's medians are np.median's."""
    import scipy.sparse as sp

    from granchain.core.structs import FLAG_FRICTION

    scene = make_scene({"solver.t_end": "3 ms"}, mass=0.0282, offset=0.0405)
    s = dem.setup(scene, "dem-fe")
    x = dem.initial_state(s)
    flags = s.model.flags.copy()
    flags[FLAG_FRICTION] = 0
    p = settle._Static(scene, s, x, flags)
    p.frac = 0.125
    z = p.z()
    z[1:2 * p.n:2] -= 1e-6  # every bead-bead contact closed
    h, _ = p.hessian(z, p.force(z))
    rows = np.repeat(np.arange(h.shape[0]), np.diff(h.indptr))
    h.data[(rows + h.indices) % 7 == 0] = 0.0  # exact zeros, symmetric, some on the diagonal
    assert (h.diagonal() == 0.0).any()
    scale = p.levenberg_scale(h)
    d = np.abs(h.diagonal())
    rotation = p.scale != 1.0
    for kind in (rotation, ~rotation):
        assert settle._median(d[kind]) == np.median(d[kind])
        assert settle._median(d[kind][1:]) == np.median(d[kind][1:])  # odd and even counts
    assert np.isnan(settle._median(np.array([1.0, np.nan, 2.0])))
    for lam in (1e-8, 1e-3, 10.0, 1e6):
        want, got = (h + lam * sp.diags(scale)).tocsc(), settle._damped(h, lam, scale)
        assert got.format == "csc" and settle._as_csc(got) is got
        assert np.array_equal(want.indptr, got.indptr)
        assert np.array_equal(want.indices, got.indices)
        assert np.array_equal(want.data, got.data)


def square(x: int) -> int:
    return x * x


def test_a_freed_worker_has_its_next_item_before_the_driver_sees_the_result():
    """issue 25 item 4: the pool sends a worker its next item before it yields the worker's
    result, so the driver's journal write of that result does not idle the worker."""
    ex = ProcessPoolExecutor(1)
    try:
        results = ex.map_unordered(square, [3, 4, 5])
        item, out = next(results)
        [w] = ex._pool
        assert (item, out) == (3, 9) and w.task is not None and w.task[0] == 1
        assert list(results) == [(4, 16), (5, 25)]
        assert w.task is None
    finally:
        ex.close()
