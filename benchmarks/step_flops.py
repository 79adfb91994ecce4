"""The floating-point operations and array traffic of one dem-fe Verlet step (issue 25 item 6).

    .venv/bin/python benchmarks/step_flops.py [--level dem-fe] [--offset 40.5mm]
        [--mass 28.2g] [--at 0.5ms] [--window 20000]

Counted, not estimated: the kernel's own source (granchain/core, unedited) is executed in
plain Python (each numba function's ``py_func``) on the paper scene's state at ``--at``
(benchmarks/profile_dem_step.py ``mid_impact``), with every float a counting float and
every array a counting array. Python's float arithmetic is IEEE double, as numba's default
(no fastmath, no FMA contraction), so the counted run computes the compiled kernel's
numbers bit for bit (tests/test_step_flops.py holds it). One step is the difference of
``integrate_dem2d`` over two steps and over one (no samples in either), so the set-up
cancels; each operation is booked to the innermost kernel function of the table's parts
(a helper called straight from the step's body gets its own row).

Columns: add (add and subtract), mul, div, sqrt; flops = their sum (a division or square
root one flop each); "other" the comparisons, abs, min, max, copysign, negations (no
flops: they go to the same FP ports). Traffic: bytes of array elements read and written as
the source writes the accesses (element size times count: an upper bound on the loads and
stores the compiled code issues, which keeps some in registers), and the footprint, the
distinct array bytes the step touches (what a cold cache would have to bring in).

The step is counted at ``--at``; the impact moves on while profile_dem_step.py times
``--repeat`` steps from there, so the same count is also taken at every (window / 20)-th
step of a ``--window`` of steps (its default, 20000, is profile_dem_step's ``--repeat``)
and averaged: the flops that timing actually covers. The energy account (at the slow
samples only, not in profile_dem_step's "step") is counted apart.

Division and square root by their cost: benchmarks/machine_peak.py measures their
throughput (cycles per independent op) and latency (per dependent op) against an add's.
Counts are source-level: the compiler may still fold e.g. ``x * 1.0`` or ``x - 0.0``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import Counter, defaultdict
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType, SimpleNamespace

import numpy as np
from numba.core.registry import CPUDispatcher

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import granchain.core as _core_pkg  # noqa: E402

# --- the tally --------------------------------------------------------------------------------

OPS = ("add", "mul", "div", "sqrt", "other")


class Tally:
    """Operations and array traffic, booked to the part on top of the call stack."""

    def __init__(self) -> None:
        self.ops: dict[str, Counter] = defaultdict(Counter)
        self.read: Counter = Counter()
        self.written: Counter = Counter()
        self.touched: dict[str, set] = defaultdict(set)
        self.calls: Counter = Counter()  # (function, caller)
        self.stack: list[str] = ["(outside)"]
        self.part = "(outside)"
        self.forces_calls = 0
        self.mark_at = 0  # the dem2d_forces call from which the footprint is taken

    def op(self, kind: str) -> None:
        self.ops[self.part][kind] += 1

    def snapshot(self) -> dict:
        return {"ops": {p: Counter(c) for p, c in self.ops.items()},
                "read": Counter(self.read), "written": Counter(self.written),
                "calls": Counter(self.calls),
                "touched": {p: set(s) for p, s in self.touched.items()}}


TALLY = Tally()


def _f(x) -> CFloat:
    return x if type(x) is CFloat else CFloat(x)


class CFloat(float):
    """A float that books each arithmetic operation on it."""

    __slots__ = ()

    def _bin(kind, name):  # noqa: N805 -- a method factory
        base = getattr(float, name)

        def method(self, other):
            TALLY.op(kind)
            r = base(self, other)
            return NotImplemented if r is NotImplemented else CFloat(r)
        return method

    __add__ = _bin("add", "__add__")
    __radd__ = _bin("add", "__radd__")
    __sub__ = _bin("add", "__sub__")
    __rsub__ = _bin("add", "__rsub__")
    __mul__ = _bin("mul", "__mul__")
    __rmul__ = _bin("mul", "__rmul__")
    __truediv__ = _bin("div", "__truediv__")
    __rtruediv__ = _bin("div", "__rtruediv__")

    def _cmp(name):  # noqa: N805 -- a method factory; a comparison gives a bool
        base = getattr(float, name)

        def method(self, other):
            TALLY.op("other")
            return base(self, other)
        return method

    __lt__ = _cmp("__lt__")
    __le__ = _cmp("__le__")
    __gt__ = _cmp("__gt__")
    __ge__ = _cmp("__ge__")
    __eq__ = _cmp("__eq__")
    __ne__ = _cmp("__ne__")
    __hash__ = float.__hash__

    def __pow__(self, p):
        if p != 2:
            raise NotImplementedError("only x ** 2 (one multiply) is counted")
        TALLY.op("mul")
        return CFloat(float(self) * float(self))

    def __neg__(self):
        TALLY.op("other")
        return CFloat(-float(self))

    def __abs__(self):
        TALLY.op("other")
        return CFloat(abs(float(self)))

    def __bool__(self):
        return float(self) != 0.0

    del _bin, _cmp


def _sqrt(x):
    TALLY.op("sqrt")
    return CFloat(math.sqrt(x))


def _copysign(x, y):
    TALLY.op("other")
    return CFloat(math.copysign(x, y))


COUNTING_MATH = SimpleNamespace(**{n: getattr(math, n) for n in dir(math) if not n.startswith("_")})
COUNTING_MATH.sqrt = _sqrt
COUNTING_MATH.copysign = _copysign


class CArray:
    """An array whose element reads and writes are booked (bytes of the original dtype);
    float elements are CFloats."""

    __slots__ = ("a", "itemsize", "name", "is_float")

    def __init__(self, a: np.ndarray, name: str, view: bool = False) -> None:
        self.name = name
        self.itemsize = a.dtype.itemsize if a.dtype != object else 8
        self.is_float = a.dtype.kind == "f" or a.dtype == object
        if view or not self.is_float:
            self.a = a
        else:
            self.a = np.empty(a.shape, dtype=object)
            flat = self.a.reshape(-1)
            for k, v in enumerate(a.reshape(-1)):
                flat[k] = CFloat(v)

    shape = property(lambda self: self.a.shape)
    ndim = property(lambda self: self.a.ndim)
    size = property(lambda self: self.a.size)

    def __len__(self) -> int:
        return len(self.a)

    def _book(self, idx, counter) -> bool:
        r = self.a[idx]
        if isinstance(r, np.ndarray):
            return False
        counter[TALLY.part] += self.itemsize
        key = tuple(int(k) for k in idx) if isinstance(idx, tuple) else (int(idx),)
        TALLY.touched[self.name].add((id(self.a), key, self.itemsize))
        return True

    def __getitem__(self, idx):
        if not self._book(idx, TALLY.read):
            return CArray(self.a[idx], self.name, view=True)
        r = self.a[idx]
        return r if self.is_float else r.item() if hasattr(r, "item") else r

    def __setitem__(self, idx, v):
        self._book(idx, TALLY.written)
        self.a[idx] = _f(v) if self.is_float else v

    def __iter__(self):
        return (self[k] for k in range(len(self.a)))

    def copy(self) -> CArray:
        TALLY.read[TALLY.part] += self.itemsize * self.a.size  # a copy reads every element
        return CArray(self.a.copy(), self.name, view=True)

    def plain(self) -> np.ndarray:
        return self.a.astype(float) if self.is_float else self.a


def counted(x, name: str = ""):
    """x with every array a CArray and every float a CFloat (NamedTuples field by field)."""
    if isinstance(x, np.ndarray):
        return CArray(x, name)
    if isinstance(x, tuple) and hasattr(x, "_fields"):
        return type(x)(*(counted(getattr(x, f), f"{name}.{f}") for f in x._fields))
    if isinstance(x, float):
        return CFloat(x)
    return x


def plain(x):
    if isinstance(x, CArray):
        return x.plain()
    if isinstance(x, tuple) and hasattr(x, "_fields"):
        return type(x)(*(plain(getattr(x, f)) for f in x._fields))
    return x


class _CountingNumpy(ModuleType):
    """numpy for the kernels' py_funcs: new float arrays are counting arrays."""

    def __init__(self) -> None:
        super().__init__("numpy")

    def __getattr__(self, name):
        return getattr(np, name)

    @staticmethod
    def zeros(shape, dtype=float):
        return counted(np.zeros(shape, dtype))

    @staticmethod
    def empty(shape, dtype=float):
        return counted(np.zeros(shape, dtype))

    @staticmethod
    def array(values, dtype=float):
        return counted(np.array([float(v) for v in values], dtype))


# --- the parts ------------------------------------------------------------------------------

# kernel functions that are rows of the table (innermost wins); a helper called straight from
# a "body" gets its own row
PARTS = {
    "integrate_dem2d": "Verlet kicks, drifts, extrema, dissipation trapezoid",
    "accumulate_by_contact": "dissipation by contact type",
    "dem2d_forces": "forces body: geometry, skip test, gravity, clears",
    "hertz_normal": "Hertz-Tsuji normal force",
    "_pair_contact": "contact force, powers, tangential history",
    "mindlin_coulomb": "Mindlin-Coulomb tangential force",
    "closest_point": "closest-point Newton search",
    "curve_position": "guide point at the contact",
    "curve_velocity": "guide velocity at the contact",
    "element_local_dofs": "element-local rates (contact)",
    "spread_point_load": "spread the reaction to the nodes",
    "internal_force": "beam internal force K u",
    "internal_force_lanes": "beam internal force K u, vectorised (the step's)",
    "guide_acceleration": "guide acceleration M^-1 f",
}
BODIES = {"integrate_dem2d", "dem2d_forces"}


def _part_of(stack: list[str]) -> str:
    top = max((k for k, name in enumerate(stack) if name in PARTS), default=None)
    if top is None:
        return "(outside)"
    if stack[top] in BODIES and top + 1 < len(stack):
        return stack[top + 1]
    return stack[top]


def _wrap(name: str, fn):
    def call(*args, **kw):
        if name == "dem2d_forces":
            TALLY.forces_calls += 1
            if TALLY.forces_calls == TALLY.mark_at:
                TALLY.touched.clear()
        TALLY.calls[(name, TALLY.stack[-1])] += 1
        TALLY.stack.append(name)
        TALLY.part = _part_of(TALLY.stack)
        try:
            return fn(*args, **kw)
        finally:
            TALLY.stack.pop()
            TALLY.part = _part_of(TALLY.stack)
    call.py_func = fn
    return call


def _core_modules() -> list[ModuleType]:
    import importlib
    import pkgutil
    return [importlib.import_module(f"granchain.core.{m.name}")
            for m in pkgutil.iter_modules(_core_pkg.__path__)]


@contextmanager
def counting_kernels():
    """Inside: every numba function of granchain.core, as seen from every core module,
    is its Python source, wrapped to book its calls; ``math`` and ``np`` count."""
    saved = []
    for mod in _core_modules():
        for key, value in list(vars(mod).items()):
            if isinstance(value, CPUDispatcher):
                new = _wrap(value.py_func.__name__, value.py_func)
            elif value is math:
                new = COUNTING_MATH
            elif value is np:
                new = _CountingNumpy()
            else:
                continue
            saved.append((mod, key, value))
            setattr(mod, key, new)
    try:
        yield
    finally:
        for mod, key, value in saved:
            setattr(mod, key, value)


def reset() -> None:
    TALLY.__init__()


def diff(after: dict, before: dict) -> dict:
    ops = {p: after["ops"][p] - before["ops"].get(p, Counter()) for p in after["ops"]}
    return {"ops": {p: c for p, c in ops.items() if sum(c.values())},
            "read": after["read"] - before["read"],
            "written": after["written"] - before["written"],
            "calls": after["calls"] - before["calls"],
            "touched": {p: s for p, s in after["touched"].items()}}


# --- the step -------------------------------------------------------------------------------


def _copy(state):
    return type(state)(*(np.array(a, copy=True) for a in state))


def count_steps(model, state, dt: float, monitor, scale: float, steps: int) -> dict:
    """The tally of ``integrate_dem2d`` over ``steps`` steps from ``state`` (no samples)."""
    from granchain.core import dem2d
    from granchain.core.structs import Dem2dVerletRun, dem2d_histories

    out = dem2d_histories(1, 1, monitor)
    run = Dem2dVerletRun(dt=dt, n_steps=steps, fast_every=steps + 1, slow_every=steps + 1,
                         energy_scale=scale, energy_tolerance=1e300)
    reset()
    TALLY.mark_at = steps + 1  # the last step's forces: the footprint from there on
    m, x, o, r = (counted(model, "model"), counted(_copy(state), "state"),
                  counted(out, "out"), counted(run))
    with counting_kernels():
        dem2d.integrate_dem2d(m, x, r, o, None, None, None)
    return TALLY.snapshot()


def count_step(model, state, dt: float, monitor, scale: float) -> dict:
    """One step's tally: two steps minus one (the set-up cancels). Its footprint ("touched",
    by array) is the two-step run's from the second step's force call on (the drift before
    it writes arrays the forces and the kick read again)."""
    one = count_steps(model, state, dt, monitor, scale, 1)
    two = count_steps(model, state, dt, monitor, scale, 2)
    return diff(two, one)


def forces_counted(model, state, dt: float):
    """``dem2d_forces`` on a counted copy of ``state`` (springs: its own velocities):
    (returned striker force, work arrays as floats, state after, tally)."""
    from granchain.core import dem2d
    from granchain.core.dem2d import dem2d_work
    from granchain.core.structs import Dem2dVelocities

    x = _copy(state)
    work = dem2d_work(x.pos.shape[0], x.guide_dof.shape[0], model.guides)
    reset()
    m, cx, cw = counted(model, "model"), counted(x, "state"), counted(work, "work")
    springs = Dem2dVelocities(cx.vel, cx.spin, cx.guide_vel)
    with counting_kernels():
        fs = dem2d.dem2d_forces(m, cx, springs, CFloat(dt), cw)
    return float(fs), plain(cw), plain(cx), TALLY.snapshot()


def energy_counted(model, state) -> dict:
    """The tally of one ``dem2d_energy`` call as the kernel makes it at a slow sample
    (skip_open: the pairs the last force call found open are passed over)."""
    from granchain.core import dem2d
    from granchain.core.dem2d import dem2d_work
    from granchain.core.structs import ENERGY_ENTRIES

    x = _copy(state)
    work = dem2d_work(x.pos.shape[0], x.guide_dof.shape[0], model.guides)
    reset()
    m, cx, cw = counted(model, "model"), counted(x, "state"), counted(work, "work")
    en = counted(np.zeros(ENERGY_ENTRIES), "energies")
    with counting_kernels():
        dem2d.dem2d_energy(m, cx, cw, en, None, None, True)
    return TALLY.snapshot()


def window(model, state, dt: float, monitor, scale: float, steps: int, every: int
           ) -> list[dict]:
    """The one-step count every ``every`` steps over ``steps`` compiled Verlet steps from
    ``state`` (profile_dem_step's timed window: its contacts open and close): for each
    sample the step's ops, bytes and pair counts."""
    from granchain.core.dem2d import integrate_dem2d
    from granchain.core.structs import Dem2dVerletRun, dem2d_histories

    x = _copy(state)
    run = Dem2dVerletRun(dt=dt, n_steps=every, fast_every=every + 1, slow_every=every + 1,
                         energy_scale=scale, energy_tolerance=1e300)
    samples = []
    for _ in range(steps // every):
        step = count_step(model, x, dt, monitor, scale)
        total = Counter()
        for c in step["ops"].values():
            total += c
        samples.append({"ops": total, "bytes": sum(step["read"].values())
                        + sum(step["written"].values()), **pair_counts(step)})
        integrate_dem2d(model, x, run, dem2d_histories(1, 1, monitor), None, None, None)
    return samples


def hertz_normal_counted(delta: float, ddot: float, a: float, gamma: float):
    """(force, elastic force, ops) of one ``hertz_normal`` call."""
    from granchain.core import contact

    reset()
    with counting_kernels():
        f, fel = contact.hertz_normal(CFloat(delta), CFloat(ddot), CFloat(a), CFloat(gamma))
    return float(f), float(fel), Counter(TALLY.ops["hertz_normal"])


# --- the table ------------------------------------------------------------------------------


def flops(c: Counter) -> int:
    return c["add"] + c["mul"] + c["div"] + c["sqrt"]


def pair_counts(tally: dict) -> dict[str, float]:
    """Searched and closed bead-guide pairs, closed pair contacts and Newton iterations."""
    calls = tally["calls"]

    def n(fn, caller=None):
        return sum(v for (f, c), v in calls.items() if f == fn and caller in (None, c))

    searched = n("closest_point")
    newton = n("hermite", "closest_point")
    return {"searched": searched, "closed_guide": n("spread_point_load"),
            "hertz": n("hertz_normal"), "newton": newton,
            "element_visits": n("element_local_dofs", "closest_point"),
            "newton_per_search": newton / searched if searched else math.nan}


def table(tally: dict) -> list[tuple[str, Counter, int, int]]:
    rows = []
    for part, c in sorted(tally["ops"].items(), key=lambda pc: -flops(pc[1])):
        rows.append((part, c, tally["read"][part], tally["written"][part]))
    return rows


def footprint(tally: dict) -> dict[str, int]:
    """Distinct bytes touched, by array."""
    return {name: sum(size for _a, _k, size in s) for name, s in tally["touched"].items()}


def main() -> None:
    from benchmarks.profile_dem_step import add_scene_options, mid_impact_of
    from granchain.scene import impact_energy

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_scene_options(parser)
    parser.add_argument("--window", type=int, default=20000,
                        help="steps of profile_dem_step's timed window (its --repeat)")
    a = parser.parse_args()
    scene, s, x, p = mid_impact_of(a)
    step = count_step(s.model, x, p.dt, s.monitor, impact_energy(scene))
    pc = pair_counts(step)
    nb, nd = x.pos.shape[0], x.guide_dof.shape[0]
    ng = s.model.guides.guide_elems.shape[0]
    print(f"{a.level}, Δ = {a.offset}, {a.mass}, state at {a.at}: {nb} beads, {nd} guide DOF, "
          f"{s.model.guides.elem_nodes.shape[0]} elements, {nb + 1} pair contacts, "
          f"{nb * ng} bead-guide pairs: {pc['searched']} searched, {pc['closed_guide']} closed; "
          f"{pc['hertz']} closed contacts in all; Newton iterations {pc['newton']} "
          f"({pc['newton_per_search']:.2f} per search, {pc['element_visits']} element visits)")
    print("one Verlet step (two steps minus one), source-level counts, traffic in bytes")
    head = f"  {'part':48s} {'add':>6s} {'mul':>6s} {'div':>5s} {'sqrt':>5s} {'flops':>6s} " \
           f"{'other':>6s} {'read':>7s} {'written':>7s}"
    print(head)
    total = Counter()
    rd = wr = 0
    for part, c, r, w in table(step):
        label = f"{part}: {PARTS[part]}" if part in PARTS else part
        print(f"  {label[:48]:48s} {c['add']:6d} {c['mul']:6d} {c['div']:5d} {c['sqrt']:5d} "
              f"{flops(c):6d} {c['other']:6d} {r:7d} {w:7d}")
        total += c
        rd += r
        wr += w
    print(f"  {'total':48s} {total['add']:6d} {total['mul']:6d} {total['div']:5d} "
          f"{total['sqrt']:5d} {flops(total):6d} {total['other']:6d} {rd:7d} {wr:7d}")
    w = window(s.model, x, p.dt, monitor=s.monitor, scale=impact_energy(scene),
               steps=a.window, every=a.window // 20)
    mean = {k: float(np.mean([flops(v["ops"]) if k == "flops" else v["ops"][k]
                              if k in OPS else v[k] for v in w]))
            for k in ("flops", "div", "sqrt", "bytes", "searched", "closed_guide", "hertz",
                      "newton_per_search")}
    print(f"  over profile_dem_step's timed window ({a.window} steps from this state, "
          f"every {a.window // 20}th step counted): {mean['flops']:.0f} flops a step "
          f"({min(flops(v['ops']) for v in w)}-{max(flops(v['ops']) for v in w)}), "
          f"{mean['div']:.0f} div, {mean['sqrt']:.0f} sqrt, {mean['bytes']:.0f} B; "
          f"searched {mean['searched']:.1f}, closed bead-guide {mean['closed_guide']:.1f}, "
          f"contact laws {mean['hertz']:.1f}, Newton {mean['newton_per_search']:.2f} a search")
    energy = energy_counted(s.model, x)
    every = p.strides["t_guide"]
    e_ops = Counter()
    for c in energy["ops"].values():
        e_ops += c
    e_bytes = sum(energy["read"].values()) + sum(energy["written"].values())
    print(f"  not in the step: the energy account at each slow sample (every {every} steps), "
          f"{flops(e_ops)} flops ({e_ops['div']} div, {e_ops['sqrt']} sqrt) and {e_bytes} B "
          f"a call: {flops(e_ops) / every:.1f} flops and {e_bytes / every:.1f} B a step")
    fp = footprint(step)
    print(f"  traffic {rd + wr} B a step ({rd} read, {wr} written); arithmetic intensity "
          f"{flops(total) / (rd + wr):.3f} flop/B; footprint (distinct bytes) "
          f"{sum(fp.values())} B:")
    for name, size in sorted(fp.items(), key=lambda kv: -kv[1])[:8]:
        print(f"    {name or '(kernel-local arrays)':40s} {size:6d}")


if __name__ == "__main__":
    main()
