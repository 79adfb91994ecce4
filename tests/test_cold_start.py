"""A sweep's kernels compile once, before its runs, and only those its runs use (issue 25
item 3).

Each check runs in fresh interpreters: a child that prepares a config's kernels
(sweep.prepare_sweep_kernels) and a child that runs its scenes, each reporting the
(dispatcher, argument types) it holds machine code for and those it compiled (numba's cache
misses, core.compiled_signatures). Each test has a kernel cache of its own (a fresh
GRANCHAIN_CACHE_DIR), which no other test process writes.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

from granchain.config import load_config
from granchain.core.chain1d import runs_undamped
from granchain.models import chain1d
from granchain.models.base import kernel_variant

ROOT = Path(__file__).resolve().parents[1]
SMOKE = "configs/smoke.yaml"  # straight chain1d, 14.1 g, 28.2 g and 678 g
SMALL = ["beads.count=5", "solver.t_end=3 ms"]
# the paper's matrix cut to two offsets (0: chain1d, 24.1 mm: dem-fe) and two strikers
PAPER_CUT = ["offsets=[0 mm, 24.1 mm]", "striker.masses=[14.1 g, 678 g]",
             "solver.t_end=3 ms"]
# plain njit helpers of the 2-D kernels, which LLVM inlines (core/contact.py says why)
SCALAR_HELPERS = ("contact.hertz_normal", "contact.hertz_normal_root", "contact.hertz_energy",
                  "contact.mindlin_coulomb", "dem2d._closing_rate")
DEM_KERNEL_FILES = ("dem2d", "dem2d_dopri5", "beam", "guide_contact", "top_plate", "prony",
                    "colouring")
# what only the guides' mechanisms call (core.dem2d: ``mechanisms`` None compiles none of it)
MECHANISM_KERNELS = {"prony.prony_forces", "prony.prony_energy", "top_plate.plate_gather",
                     "top_plate.plate_accelerate", "top_plate.plate_forces",
                     "top_plate.plate_energy", "top_plate.slider_forces",
                     "top_plate.slider_energy", "top_plate.plate_own_kinetic",
                     "top_plate.plate_own_mass_damping", "dem2d._rayleigh",
                     "beam.guide_acceleration", "beam.mass_solve"}

CHILD = textwrap.dedent("""
    import hashlib, json, re, sys
    from granchain.config import load_config
    from granchain.core import compiled_signatures, loaded_signatures
    from granchain.executors import SerialExecutor
    from granchain.sweep import execute, prepare_sweep_kernels

    class InProcess(SerialExecutor):  # the pool's pre-pass, in this process
        prepares_kernels = True

    class InProcessOfTwo(InProcess):  # ... as a pool of two splits it (models.base parts)
        workers = 2

    mode, config, overrides = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
    scenes = list(load_config(config, overrides).scenes)
    lines, digests = [], []
    if mode in ("dask", "serial"):  # a sweep into the store argv[4]
        from granchain.executors import DaskExecutor
        from granchain.sweep import run_sweep
        ex = DaskExecutor(None, 2) if mode == "dask" else SerialExecutor()
        try:
            run_sweep(load_config(config, overrides), sys.argv[4], ex, on_kernels=lines.append)
        finally:
            ex.close()
    if mode.startswith("part:"):  # one part of the first scene that has parts
        from granchain.models.base import prepare_kernels, prepare_parts
        scene = next(s for s in scenes if prepare_parts(s) != ("all",))
        assert prepare_kernels(scene, mode[5:]).error is None
    if "prepare" in mode:
        ex = InProcessOfTwo() if "of two" in mode else InProcess()
        prepare_sweep_kernels(ex, scenes, set(), lines.append)
    if "run" in mode:
        for scene in scenes:
            result = execute(scene)
            assert result.status == "ok", result.error
            h = hashlib.sha256()
            for name in sorted(result.histories):
                h.update(name.encode() + result.histories[name].tobytes())
            digests.append(h.hexdigest())
    calls = {}  # what each dem kernel compiled here calls in its final LLVM IR
    from granchain.core import dispatchers
    for name, d in dispatchers().items():
        if name in ("dem2d.dem2d_forces", "dem2d.dem2d_energy", "dem2d.integrate_dem2d"):
            for sig in d.stats.cache_misses:
                calls[name] = sorted(set(re.findall(r'call [^@]*@"?([A-Za-z0-9_.$]+)',
                                                    d.inspect_llvm(sig))))
    print(json.dumps({"loaded": sorted(loaded_signatures()),
                      "compiled": sorted(compiled_signatures()),
                      "lines": lines, "digests": digests, "calls": calls}))
""")


def _env(cache: Path | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    if cache is not None:
        env["GRANCHAIN_CACHE_DIR"] = str(cache)
    return env


def _child(mode: str, config: str, overrides: list[str], cache: Path | None,
           *store: str) -> dict:
    r = subprocess.run([sys.executable, "-c", CHILD, mode, config, json.dumps(overrides),
                        *store],
                       capture_output=True, text=True, env=_env(cache), cwd=ROOT,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out["loaded"] = {tuple(x) for x in out["loaded"]}
    out["compiled"] = {tuple(x) for x in out["compiled"]}
    return out


def _forget(cache: Path) -> None:
    """Remove the markers of variants prepared (core.prepared_marker): the next sweep
    prepares them again, loading their kernels from the cache."""
    for marker in cache.rglob("prepared-*"):
        marker.unlink()


def _files(signatures: set[tuple[str, str]]) -> set[str]:
    """The core modules (files) of these kernels."""
    return {name.split(".")[0] for name, _ in signatures}


def test_a_chain1d_config_compiles_its_kernels_once_and_no_dem_kernel(tmp_path):
    """issue 25 item 3: in an empty kernel cache, preparing the smoke config (straight
    chain1d, Verlet) compiles the kernels its runs use and none of a 2-D level's files,
    saying so on two lines; a process started after it runs every scene and compiles
    nothing. A second pre-pass does nothing (the variant is marked prepared); without the
    mark it loads exactly the kernels (dispatchers and argument types) that the runs load (a
    kernel's callees compile with it and are not loaded again)."""
    cache = tmp_path / "cache"
    cold = _child("prepare", SMOKE, SMALL, cache)
    assert cold["compiled"] == cold["loaded"]  # an empty cache: all of it compiled
    assert not _files(cold["compiled"]) & set(DEM_KERNEL_FILES)
    assert len(cold["lines"]) == 2
    assert re.fullmatch(r"compiling kernels for chain1d/verlet \(once: later sweeps load "
                        r"them from .*\) \.\.\.", cold["lines"][0])
    assert re.fullmatch(r"compiled kernels for chain1d/verlet in \d+\.\d s",
                        cold["lines"][1])
    runs = _child("run", SMOKE, SMALL, cache)
    assert runs["compiled"] == set()  # every kernel loaded from what the pre-pass cached
    assert {name for name, _ in runs["loaded"]} == {"chain1d.integrate_chain1d"}
    assert runs["loaded"] <= cold["compiled"]
    again = _child("prepare", SMOKE, SMALL, cache)  # prepared before: nothing to do
    assert (again["loaded"], again["lines"]) == (set(), [])
    _forget(cache)  # a warm cache without the marker: loaded, nothing to say
    again = _child("prepare", SMOKE, SMALL, cache)
    assert (again["compiled"], again["lines"]) == (set(), [])
    assert again["loaded"] == runs["loaded"]


def test_each_law_and_state_variant_is_prepared_apart(tmp_path):
    """issue 25 item 3: a chain1d config with a non-Hertz normal law and the state record
    is its own kernel variant ("chain1d/verlet (normal laws, states)"): its pre-pass
    compiles the Verlet kernel for the laws and the states (not None), which its runs then
    load, compiling nothing."""
    cache = tmp_path / "cache"
    overrides = [*SMALL, "contact.normal_law.steel_steel=thornton",
                 "solver.state_sample_rate=100 kHz"]
    cold = _child("prepare", SMOKE, overrides, cache)
    assert len(cold["lines"]) == 2
    assert re.fullmatch(r"compiled kernels for chain1d/verlet \(normal laws, states\) in "
                        r"\d+\.\d s", cold["lines"][1])
    runs = _child("run", SMOKE, overrides, cache)
    assert runs["compiled"] == set()
    ((name, signature),) = runs["loaded"]
    assert name == "chain1d.integrate_chain1d"
    assert "Chain1dLaws(" in signature and "Chain1dStates(" in signature
    assert (name, signature) in cold["compiled"]


def test_an_undamped_chain_is_its_own_variant_prepared_apart(tmp_path):
    """An undamped all-Hertz chain (contact.alpha_n 0) on a rigid sensor runs
    core.chain1d.integrate_chain1d_undamped ("chain1d/verlet (undamped)"): its pre-pass
    compiles that kernel, which its runs load, compiling nothing; the scene's variant
    agrees with the built chain's runs_undamped."""
    scene = load_config(ROOT / SMOKE, [*SMALL, "contact.alpha_n=0"]).scenes[0]
    assert kernel_variant(scene).undamped
    assert runs_undamped(chain1d.build_chain(scene), None)
    cache = tmp_path / "cache"
    cold = _child("prepare", SMOKE, [*SMALL, "contact.alpha_n=0"], cache)
    assert re.fullmatch(r"compiled kernels for chain1d/verlet \(undamped\) in \d+\.\d s",
                        cold["lines"][1])
    runs = _child("run", SMOKE, [*SMALL, "contact.alpha_n=0"], cache)
    assert runs["compiled"] == set()
    ((name, signature),) = runs["loaded"]
    assert name == "chain1d.integrate_chain1d_undamped"
    assert (name, signature) in cold["compiled"]


def test_a_sweep_prepares_the_kernels_its_runs_use_with_the_same_results(tmp_path):
    """issue 25 item 3: the paper's matrix cut to a straight and a curved offset, two
    strikers each. In an empty cache the pre-pass compiles chain1d/verlet and
    dem-fe/verlet and nothing of DOPRI5, one machine code of dem2d_forces and of
    dem2d_energy (the settle calls them with the types the integrator does). Then a pre-pass
    and the runs in one process compile nothing and load exactly what the runs alone load
    in another; and their histories are bit-identical to those of the runs without the
    pre-pass (whose settled states it caches in its process). The scalar helpers of the
    2-D kernels (SCALAR_HELPERS: issue 25 item 3, again) compile once each, on their own,
    and no dem kernel's final LLVM IR calls them (LLVM inlined every call); _pair_contact,
    whose arguments are arrays, has no machine code of its own (numba inlines its IR).
    The paper's scene has none of the guides' mechanisms, so its kernels are the plain
    chain's: none of the mechanisms' kernels is compiled (MECHANISM_KERNELS)."""
    cache = tmp_path / "cache"
    cold = _child("prepare", "configs/paper.yaml", PAPER_CUT, cache)
    names = [name for name, _ in cold["compiled"]]
    assert {"chain1d.integrate_chain1d", "dem2d.integrate_dem2d"} <= set(names)
    assert names.count("dem2d.dem2d_forces") == names.count("dem2d.dem2d_energy") == 1
    assert "dem2d_dopri5" not in _files(cold["compiled"])
    for helper in SCALAR_HELPERS:  # machine code of its own, once, and every call inlined
        assert names.count(helper) == 1, helper
        short = helper.split(".")[1]
        for kernel, called in cold["calls"].items():
            assert not [c for c in called if short in c], (kernel, helper)
    assert set(cold["calls"]) == {"dem2d.dem2d_forces", "dem2d.dem2d_energy",
                                  "dem2d.integrate_dem2d"}
    assert "dem2d._pair_contact" not in names  # its IR inlined (array arguments)
    assert not set(names) & MECHANISM_KERNELS
    _forget(cache)
    prepared = _child("prepare run", "configs/paper.yaml", PAPER_CUT, cache)
    alone = _child("run", "configs/paper.yaml", PAPER_CUT, cache)
    assert prepared["compiled"] == alone["compiled"] == set()
    assert prepared["loaded"] == alone["loaded"]
    assert len(prepared["digests"]) == 4
    assert prepared["digests"] == alone["digests"]


def test_a_settled_dem_variant_is_prepared_in_parts_that_compile_each_kernel_once(tmp_path):
    """issue 25 item 3, on two workers: a settled dem-fe variant is prepared in two parts
    (models.base.prepare_parts), "first" (the kernels that call no force kernel: the energy
    kernel, the settle's colouring, the Verlet kernel's own callees) and "integrator" (the
    run without its settle, the force kernel then the Verlet kernel, which meets those after
    it and loads them; then the settle's kernels). Each in a fresh process, "first" then
    "integrator", in an empty cache: "integrator" compiles no kernel "first" did (by name:
    "first" compiled them for the argument types the integrator calls them with),
    and together what the pre-pass of a pool of two compiles (queued by part, in one
    process); the runs then compile nothing, and the pre-pass says one line for the
    variant."""
    curved = ["offsets=[24.1 mm]", "striker.masses=[14.1 g]", "solver.t_end=3 ms"]
    cache = tmp_path / "cache"
    parts = {part: _child(f"part:{part}", "configs/paper.yaml", curved, cache)["compiled"]
             for part in ("first", "integrator")}
    names = {part: {name for name, _ in compiled} for part, compiled in parts.items()}
    kernels = {"dem2d.dem2d_forces", "dem2d.dem2d_energy", "dem2d.integrate_dem2d",
               "colouring.greedy_colouring", "beam.lumped_acceleration"}
    assert names["first"] & kernels == kernels - {"dem2d.dem2d_forces", "dem2d.integrate_dem2d"}
    assert names["integrator"] & kernels == {"dem2d.dem2d_forces", "dem2d.integrate_dem2d"}
    assert not names["first"] & names["integrator"]  # by name: the same signatures
    union = parts["first"] | parts["integrator"]
    assert _child("run", "configs/paper.yaml", curved, cache)["compiled"] == set()
    pool = _child("prepare of two", "configs/paper.yaml", curved, tmp_path / "cache-pool")
    assert pool["compiled"] == union
    assert len(pool["lines"]) == 2
    assert re.fullmatch(r"compiled kernels for dem-fe/verlet in \d+\.\d s", pool["lines"][1])


def test_a_local_dask_cluster_prepares_the_kernels_too(tmp_path):
    """issue 25 item 3: a local dask cluster's workers share this machine's kernel cache, so
    a sweep on it prepares the kernels as the pool does (one of its two workers compiles
    chain1d/verlet, once); its store is bit-identical to a serial sweep's, which prepares
    nothing (its one process loads what the cluster compiled). A
    scheduler's workers, elsewhere, compile or load their own (DaskExecutor with an
    address: prepares_kernels False; test_executors.py runs a sweep on one)."""
    from benchmarks.compare_stores import compare

    dask = _child("dask", SMOKE, SMALL, tmp_path / "cache-d", str(tmp_path / "d.h5"))
    assert len(dask["lines"]) == 2
    assert re.fullmatch(r"compiled kernels for chain1d/verlet in \d+\.\d s",
                        dask["lines"][1])
    serial = _child("serial", SMOKE, SMALL, tmp_path / "cache-d", str(tmp_path / "s.h5"))
    assert serial["lines"] == []
    assert compare(str(tmp_path / "s.h5"), str(tmp_path / "d.h5")) == []


def test_a_cold_pool_sweep_says_what_it_compiles_then_runs(tmp_path):
    """issue 25 item 3: `granchain sweep -j 2` in an empty kernel cache (a straight chain):
    the plan, the line that kernels compile (naming the cache), the variant compiled, then
    the runs' lines; the same command on another store, warm, has the plan and the runs'
    lines alone."""
    env = _env(tmp_path / "cache")
    lines = []
    for store in ("a.h5", "b.h5"):
        r = subprocess.run([sys.executable, "-c", "from granchain_cli.main import cli; cli()",
                            "sweep", SMOKE, "-o",
                            str(tmp_path / store), "-j", "2", "--set", SMALL[0], "--set",
                            SMALL[1]], capture_output=True, text=True, env=env, cwd=ROOT,
                           timeout=600)
        assert r.returncode == 0, r.stderr[-3000:]
        lines.append(r.stderr.splitlines())
    cold, warm = lines
    kernel_dir = re.escape(str(tmp_path / "cache")) + r"/kernels-[0-9a-f]{16}"
    assert cold[0] == warm[0] == "3 run(s) to run"
    assert re.fullmatch(rf"compiling kernels for chain1d/verlet \(once: later sweeps load "
                        rf"them from {kernel_dir}\) \.\.\.", cold[1])
    assert re.fullmatch(r"compiled kernels for chain1d/verlet in \d+\.\d s", cold[2])
    assert len(cold) == 6 and len(warm) == 4
    assert all(line.startswith("[") for line in cold[3:] + warm[1:])
