"""The Python twin of each normal law of core/normal_law.py (docs/model.md section 2.7).

A law's twin builds its contacts' parameter rows from numbers (R*, E*, m*, alpha_n, p_y:
no scene, no config, so the assembly and the models both use it) and answers, on its
loading curve, what the dt bound, the static preload, the settle and the restitution
mapping ask: the force at an overlap, the overlap at a force, the stiffness at a force,
the work to reach an overlap and its inverse. It also declares, per kernel, the integrators
that run it (and why one stays refused), the columns of its state and how a DOPRI5 kernel
carries that state. ``LAWS`` maps the config's
``contact.normal_law`` names to the twins. Imports no numba (the config reads ``LAWS``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

# The law ids and the columns of a contact's parameter and state rows, as the kernels'
# entry (core/normal_law.py) reads them: mirrored there, because the config loads without
# numba (tests/core/test_normal_law.py pins the copies equal).
HERTZ, THORNTON = 0, 1
(PARAM_HERTZ, PARAM_TSUJI, PARAM_MODULUS, PARAM_RADIUS, PARAM_YIELD_PRESSURE,
 PARAM_YIELD_OVERLAP, PARAM_YIELD_FORCE, PARAM_PLASTIC_STIFFNESS) = range(8)
LAW_PARAMS = 8
STATE_MAX_OVERLAP, STATE_PEAK_FORCE, STATE_PLASTIC_OVERLAP, STATE_UNLOADING_SPAN = range(4)
LAW_STATE = 4

# How a DOPRI5 kernel carries a law's state row (docs/model.md section 2.7): not in the ODE
# vector. The stages evaluate the law on a copy of the committed rows, advanced stage by
# stage in order (loading moves the largest overlap); an accepted step commits that copy
# (after its last stage, the FSAL one at the new y), a rejected one starts again from the
# committed rows; the samples and the dense-output peak search evaluate on copies taken at
# their step's start, never advancing the committed rows.
STAGE_COPY = "stage copy committed at acceptance"


@dataclass(frozen=True)
class NormalLaw:
    """A normal law's twin. Hertz's methods; a subclass overrides what its law changes."""

    name: str
    law_id: int
    # per kernel that runs it (granchain.histories: chain1d, dem2d for both 2-D levels, dem3d) on
    # the contacts along the chain (striker, bead-bead, sensor): the solver.integrator
    # values whose kernel runs it
    integrators: Mapping[str, frozenset[str]] = field(hash=False)
    state_columns: tuple[str, ...] = ("max_overlap",)  # the STATE_* its kernel branch reads
    dopri5_state: str = STAGE_COPY  # how a DOPRI5 kernel carries the state row
    needs_yield_pressure: bool = False
    # the kernels that run it on the bead-guide contacts (chain1d has none)
    guide_kernels: frozenset[str] = frozenset()
    # solver.integrator -> why it stays refused with this law (the config's refusal says it)
    refused: Mapping[str, str] = field(default_factory=dict, hash=False)

    @property
    def kernels(self) -> frozenset[str]:
        """The kernels that run it on the contacts along the chain."""
        return frozenset(self.integrators)

    def params(self, r_eff: float, e_eff: float, m_eff: float, alpha: float,
               yield_pressure: float | None = None) -> np.ndarray:
        """The contact's parameter row (normal_law.PARAM_*): A = (4/3) E* sqrt(R*) and Tsuji's
        gamma = alpha sqrt(m* A) (scene.tsuji_coefficient's convention)."""
        row = np.zeros(LAW_PARAMS)
        a = 4.0 / 3.0 * math.sqrt(r_eff) * e_eff
        row[PARAM_HERTZ], row[PARAM_TSUJI] = a, alpha * math.sqrt(m_eff * a)
        row[PARAM_MODULUS], row[PARAM_RADIUS] = e_eff, r_eff
        return row

    def tube_holder(self, p: np.ndarray, tubes: int, cos: float) -> np.ndarray:
        """The in-plane row of ``tubes`` tubes at +-theta (cos theta = ``cos``), each with the
        row ``p`` and overlapped by c delta, their forces summed and projected on the plane:
        F(delta) = n c F_tube(c delta) (docs/model.md section 15). Hertz's is Hertz with
        A' = n c^(5/2) A (E' = n c^3 E*, R' = R*/c); Tsuji's gamma' = n c^(9/4) gamma, as
        every law adds Tsuji's damping. n = 1, c = 1 gives ``p`` itself."""
        row = np.array(p, dtype=float)
        if tubes == 1 and cos == 1.0:
            return row
        row[PARAM_HERTZ] = tubes * cos**2.5 * row[PARAM_HERTZ]
        row[PARAM_TSUJI] = tubes * cos**2.25 * row[PARAM_TSUJI]
        row[PARAM_MODULUS] = tubes * cos**3 * row[PARAM_MODULUS]
        row[PARAM_RADIUS] = row[PARAM_RADIUS] / cos
        return row

    def coefficient_row(self, a_coef: float) -> list[float]:
        """A row holding only the Hertz coefficient ``a_coef``, for the loading-curve methods
        where a site knows A alone (its float type kept: the Hertz sites' arithmetic is the
        one they had, bit for bit)."""
        row = [0.0] * LAW_PARAMS
        row[PARAM_HERTZ] = a_coef
        return row

    # --- the loading curve (the first approach from an unloaded contact) ------------------

    def force_at_overlap(self, p: np.ndarray, delta: float) -> float:
        return p[PARAM_HERTZ] * delta**1.5

    def overlap_at_force(self, p: np.ndarray, force: float) -> float:
        return (force / p[PARAM_HERTZ]) ** (2.0 / 3.0)

    def stiffness_at_force(self, p: np.ndarray, force: float) -> float:
        """dF/d delta on the loading curve at ``force``: (3/2) A^(2/3) F^(1/3)."""
        return 1.5 * p[PARAM_HERTZ] ** (2.0 / 3.0) * force ** (1.0 / 3.0)

    def work_at_overlap(self, p: np.ndarray, delta: float) -> float:
        """The work of loading to ``delta``: (2/5) A d^(5/2)."""
        return 0.4 * p[PARAM_HERTZ] * delta**2.5

    def overlap_at_work(self, p: np.ndarray, work: float) -> float:
        return (2.5 * work / p[PARAM_HERTZ]) ** 0.4

    def stiffness_bound(self, p: np.ndarray, work: float, preload: float) -> float:
        """An upper bound on dF/d delta of a contact that holds at most ``work`` on top of a
        static ``preload`` force: (3/2) A sqrt(delta) at the largest overlap (Hertz; also
        Thornton's unloading stiffness 2 E* a_m, as its a_m^2 = R* delta_m)."""
        delta = self.overlap_at_work(p, work) + self.overlap_at_force(p, preload)
        return 1.5 * p[PARAM_HERTZ] * math.sqrt(delta)

    def rebound_energy(self, p: np.ndarray, delta_max: float) -> float:
        """The elastic energy given back on unloading from ``delta_max`` (damping off)."""
        return self.work_at_overlap(p, delta_max)

    def unloading_force(self, p: np.ndarray, delta_max: float, delta: float) -> float:
        """The elastic force at ``delta`` on the unloading curve from ``delta_max``."""
        return self.force_at_overlap(p, delta)

    def restitution_undamped(self, p: np.ndarray, m_eff: float, speed: float) -> float:
        """e of an impact at ``speed`` with damping off, in closed form from the energies."""
        d_max = self.overlap_at_work(p, 0.5 * m_eff * speed * speed)
        return math.sqrt(self.rebound_energy(p, d_max) / self.work_at_overlap(p, d_max))


@dataclass(frozen=True)
class ThorntonLaw(NormalLaw):
    """Thornton (1997): Hertz to p_y, then F = F_y + pi p_y R* (delta - delta_y)."""

    def params(self, r_eff: float, e_eff: float, m_eff: float, alpha: float,
               yield_pressure: float | None = None) -> np.ndarray:
        if yield_pressure is None or not yield_pressure > 0.0:
            raise ValueError(f"Thornton's law needs a positive yield pressure, "
                             f"not {yield_pressure}")
        row = super().params(r_eff, e_eff, m_eff, alpha)
        d_y = (math.pi * yield_pressure / (2.0 * e_eff)) ** 2 * r_eff
        row[PARAM_YIELD_PRESSURE] = yield_pressure
        row[PARAM_YIELD_OVERLAP] = d_y
        row[PARAM_YIELD_FORCE] = row[PARAM_HERTZ] * d_y**1.5
        row[PARAM_PLASTIC_STIFFNESS] = math.pi * yield_pressure * r_eff
        return row

    def tube_holder(self, p: np.ndarray, tubes: int, cos: float) -> np.ndarray:
        """Hertz's projection (A, gamma, E*, R*), and each yield column by its dimension, as
        Thornton's law is F = E* R*^2 f(delta / R*, p_y / E*): with R' = R*/c, E' = n c^3 E*
        and p_y' = n c^3 p_y it is n c F_tube(c delta), loading and unloading: delta_y' =
        delta_y / c, F_y' = n c F_y, plastic stiffness n c^2 pi p_y R* (and on unloading
        a_m' = a_m / c, u' = u / c)."""
        row = super().tube_holder(p, tubes, cos)
        if tubes == 1 and cos == 1.0:
            return row
        row[PARAM_YIELD_PRESSURE] = tubes * cos**3 * row[PARAM_YIELD_PRESSURE]
        row[PARAM_YIELD_OVERLAP] = row[PARAM_YIELD_OVERLAP] / cos
        row[PARAM_YIELD_FORCE] = tubes * cos * row[PARAM_YIELD_FORCE]
        row[PARAM_PLASTIC_STIFFNESS] = tubes * cos**2 * row[PARAM_PLASTIC_STIFFNESS]
        return row

    def force_at_overlap(self, p: np.ndarray, delta: float) -> float:
        d_y = p[PARAM_YIELD_OVERLAP]
        if delta <= d_y:
            return super().force_at_overlap(p, delta)
        return p[PARAM_YIELD_FORCE] + p[PARAM_PLASTIC_STIFFNESS] * (delta - d_y)

    def overlap_at_force(self, p: np.ndarray, force: float) -> float:
        if force <= p[PARAM_YIELD_FORCE]:
            return super().overlap_at_force(p, force)
        return p[PARAM_YIELD_OVERLAP] + (force - p[PARAM_YIELD_FORCE]) / p[
            PARAM_PLASTIC_STIFFNESS]

    def stiffness_at_force(self, p: np.ndarray, force: float) -> float:
        if force <= p[PARAM_YIELD_FORCE]:
            return super().stiffness_at_force(p, force)
        return p[PARAM_PLASTIC_STIFFNESS]

    def work_at_overlap(self, p: np.ndarray, delta: float) -> float:
        d_y = p[PARAM_YIELD_OVERLAP]
        if delta <= d_y:
            return super().work_at_overlap(p, delta)
        x, f_y = delta - d_y, p[PARAM_YIELD_FORCE]
        return 0.4 * f_y * d_y + f_y * x + 0.5 * p[PARAM_PLASTIC_STIFFNESS] * x * x

    def overlap_at_work(self, p: np.ndarray, work: float) -> float:
        d_y, f_y, k = p[PARAM_YIELD_OVERLAP], p[PARAM_YIELD_FORCE], p[PARAM_PLASTIC_STIFFNESS]
        rest = work - 0.4 * f_y * d_y
        if rest <= 0.0:
            return super().overlap_at_work(p, work)
        return d_y + (-f_y + math.sqrt(f_y * f_y + 2.0 * k * rest)) / k  # 0.5 k x^2 + F_y x

    def unloading(self, p: np.ndarray, delta_max: float) -> tuple[float, float, float]:
        """(F_m, delta_p, R_p) of the unloading curve from ``delta_max`` (Thornton's eqs.)."""
        f_y, p_y, e_eff = p[PARAM_YIELD_FORCE], p[PARAM_YIELD_PRESSURE], p[PARAM_MODULUS]
        f_m = self.force_at_overlap(p, delta_max)
        if delta_max <= p[PARAM_YIELD_OVERLAP]:
            return f_m, 0.0, p[PARAM_RADIUS]
        a_m = math.sqrt((2.0 * f_m + f_y) / (2.0 * math.pi * p_y))
        r_p = 4.0 * e_eff * a_m**3 / (3.0 * f_m)
        return f_m, delta_max - 3.0 * f_m / (4.0 * e_eff * a_m), r_p

    def rebound_energy(self, p: np.ndarray, delta_max: float) -> float:
        f_m, d_p, _r_p = self.unloading(p, delta_max)
        return 0.4 * f_m * (delta_max - d_p)

    def unloading_force(self, p: np.ndarray, delta_max: float, delta: float) -> float:
        f_m, d_p, _r_p = self.unloading(p, delta_max)
        if delta_max <= p[PARAM_YIELD_OVERLAP]:
            return super().force_at_overlap(p, delta)
        s = delta - d_p
        return f_m * (s / (delta_max - d_p)) ** 1.5 if s > 0.0 else 0.0

    def yield_force(self, p: np.ndarray) -> float:
        """F_y: the force at which the contact starts to yield."""
        return float(p[PARAM_YIELD_FORCE])

    def yield_speed(self, p: np.ndarray, m_eff: float) -> float:
        """v_y: the impact speed whose Hertz contact just reaches p_y."""
        return math.sqrt(2.0 * super().work_at_overlap(p, p[PARAM_YIELD_OVERLAP]) / m_eff)


HERTZ_LAW = NormalLaw("hertz", HERTZ,
                      {"chain1d": frozenset({"verlet", "takahashi_imada", "dopri5"}),
                       "dem2d": frozenset({"verlet", "dopri5"}), "dem3d": frozenset({"verlet"})},
                      guide_kernels=frozenset({"dem2d", "dem3d"}))
THORNTON_LAW = ThorntonLaw(
    "thornton", THORNTON,
    # DOPRI5 carries the law state outside the ODE vector (dopri5_state: STAGE_COPY)
    {"chain1d": frozenset({"verlet", "dopri5"}), "dem2d": frozenset({"verlet", "dopri5"}),
     "dem3d": frozenset({"verlet"})},
    guide_kernels=frozenset({"dem2d", "dem3d"}),
    state_columns=("max_overlap", "peak_force", "plastic_overlap", "unloading_span"),
    needs_yield_pressure=True,
    refused={"takahashi_imada": "its processed force is fourth order for a smooth conservative "
                                "law only; Thornton's history law is neither"})
LAWS: dict[str, NormalLaw] = {law.name: law for law in (HERTZ_LAW, THORNTON_LAW)}
BY_ID: dict[int, NormalLaw] = {law.law_id: law for law in LAWS.values()}


def thornton_restitution(speed_ratio: float) -> float:
    """Thornton's (1997) closed-form e of an undamped impact at v_y / v = ``speed_ratio`` <= 1:
    e = sqrt(6 sqrt(3) / 5) sqrt(1 - r^2 / 6) [r / (r + 2 sqrt(6/5 - r^2 / 5))]^(1/4)."""
    r = speed_ratio
    return (math.sqrt(6.0 * math.sqrt(3.0) / 5.0) * math.sqrt(1.0 - r * r / 6.0)
            * (r / (r + 2.0 * math.sqrt(6.0 / 5.0 - r * r / 5.0))) ** 0.25)


# --- the restitution mapping (docs/model.md section 2.9) ------------------------------------


def restitution(law: NormalLaw, p: np.ndarray, m_eff: float, speed: float) -> float:
    """e of one impact of reduced mass ``m_eff`` at ``speed`` under ``law`` with its Tsuji
    damping (row ``p``), integrated (scipy's DOP853, rtol 1e-10): loading to the turning
    point, then the unloading curve until the applied force (elastic + damping, clipped at 0
    as the kernels clip it) vanishes; the parting speed over the impact speed."""
    gamma = p[PARAM_TSUJI]

    def force(d: float, d_dot: float, d_max: float | None) -> float:
        elastic = (law.force_at_overlap(p, d) if d_max is None
                   else law.unloading_force(p, d_max, d))
        return elastic + gamma * max(d, 0.0) ** 0.25 * d_dot

    def loading(_t, y):
        return [y[1], -force(max(y[0], 0.0), y[1], None) / m_eff]

    def turned(_t, y):
        return y[1]

    turned.terminal, turned.direction = True, -1
    t_scale = (m_eff * m_eff / (p[PARAM_HERTZ] ** 2 * speed)) ** 0.2
    if law.needs_yield_pressure:  # a yielding contact lasts longer than Hertz's
        t_scale *= 1.0 + speed / law.yield_speed(p, m_eff)
    first = solve_ivp(loading, (0.0, 50 * t_scale), [0.0, speed], method="DOP853",
                      rtol=1e-10, atol=1e-14 * speed * t_scale, events=turned)
    d_max = float(first.y[0, -1])

    def unloading(_t, y):
        return [y[1], -max(force(max(y[0], 0.0), y[1], d_max), 0.0) / m_eff]

    def parted(_t, y):
        return force(max(y[0], 0.0), y[1], d_max) if y[0] > 0.0 else -1.0

    parted.terminal, parted.direction = True, -1
    second = solve_ivp(unloading, (0.0, 50 * t_scale), [d_max, 0.0], method="DOP853",
                       rtol=1e-10, atol=1e-14 * speed * t_scale, events=parted)
    return float(-second.y[1, -1] / speed)


@functools.lru_cache(maxsize=256)
def alpha_for_restitution(law_name: str, r_eff: float, e_eff: float, m_eff: float,
                          yield_pressure: float | None, e: float, speed: float) -> float:
    """Tsuji's alpha_n that gives restitution ``e`` at ``speed`` under law ``law_name``
    (Hertz-Tsuji: the same at every speed and for every contact). ValueError where ``e``
    exceeds the law's undamped restitution there."""
    law = LAWS[law_name]

    def e_of(alpha: float) -> float:
        return restitution(law, law.params(r_eff, e_eff, m_eff, alpha, yield_pressure), m_eff,
                           speed)

    top = e_of(0.0)
    if e > top * (1.0 - 1e-9):
        if e <= top * (1.0 + 1e-9):
            return 0.0
        raise ValueError(f"at most {top:.4g} ({law_name} undamped at {speed:.3g} m/s)")
    high = 0.5
    while e_of(high) > e:
        high *= 2.0
    return float(brentq(lambda a: e_of(a) - e, 0.0, high, xtol=1e-12, rtol=1e-10))
