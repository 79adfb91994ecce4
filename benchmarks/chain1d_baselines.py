"""Two baselines for the chain1d equations, written the way a user would write them.

* ``minimal_numba``: the smallest hand-written numba velocity-Verlet loop of the same
  equations (Hertz + Tsuji, gravity, flat striker and sensor), recording only the sensor
  force. It sets the floor for what the kernel's extras (damping predictor, sampling,
  energy account, stability guard) may cost.
* ``solve_ivp_rk45``: numpy right-hand side + scipy.integrate.solve_ivp (RK45), the
  approach a user without granchain would take.
``minimal_numba`` takes the arrays of ``granchain.models.chain1d.build_chain`` and
``initial_state`` one by one, as a hand-written loop would; ``solve_ivp_rk45`` the two
structures themselves.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

from granchain.core.structs import Chain1d, Chain1dState


@njit(cache=True)
def minimal_numba(z, v, mass, length, a_coef, gamma_coef, gravity, dt, n_steps, every, out):
    nb = z.shape[0]
    acc = np.zeros(nb)
    for step in range(n_steps + 1):
        for i in range(nb):
            acc[i] = -gravity
        for c in range(nb):
            zl = z[c + 1] if c + 1 < nb else 0.0
            vl = v[c + 1] if c + 1 < nb else 0.0
            d = length[c] - (z[c] - zl)
            f = 0.0
            if d > 0.0:
                r = math.sqrt(d)
                f = a_coef[c] * d * r - gamma_coef[c] * math.sqrt(r) * (v[c] - vl)
                if f < 0.0:
                    f = 0.0
                acc[c] += f / mass[c]
                if c + 1 < nb:
                    acc[c + 1] -= f / mass[c + 1]
            if c == nb - 1 and step % every == 0:
                out[step // every] = f
        if step == n_steps:
            break
        for i in range(nb):  # leapfrog: kick-drift with the half-step velocity
            v[i] += (0.5 if step == 0 else 1.0) * dt * acc[i]
            z[i] += dt * v[i]
    return out


def solve_ivp_rk45(chain: Chain1d, state: Chain1dState, t_end, t_eval, rtol, atol):
    """The same equations with a vectorised numpy RHS; returns the sensor force at t_eval."""
    z, v = state.height, state.velocity
    mass, length, gravity = chain.mass, chain.contact_length, chain.gravity
    a_coef, gamma_coef = chain.hertz_coef, chain.tsuji_coef
    nb = z.size
    z_ref = z.copy()

    def forces(zz, vv):
        zl = np.append(zz[1:], 0.0)
        vl = np.append(vv[1:], 0.0)
        d = length - (zz - zl)
        on = d > 0
        dp = np.where(on, d, 0.0)
        f = np.where(on, a_coef * dp**1.5 - gamma_coef * dp**0.25 * (vv - vl), 0.0)
        return np.maximum(f, 0.0)

    def rhs(_, y):
        zz, vv = z_ref + y[:nb], y[nb:]
        f = forces(zz, vv)
        acc = -gravity + f / mass
        acc[1:] -= f[:-1] / mass[1:]
        return np.concatenate((vv, acc))

    y0 = np.concatenate((np.zeros(nb), v))
    sol = solve_ivp(rhs, (0.0, t_end), y0, method="RK45", t_eval=t_eval, rtol=rtol, atol=atol)
    # the sensor force (forces()[-1]: the last bead on the fixed face) at all samples at once;
    # a Python loop over the samples cost 20 ms, more than half of the solve itself
    d = length[-1] - (z_ref[-1] + sol.y[nb - 1])
    dp = np.where(d > 0, d, 0.0)
    f = np.where(d > 0, a_coef[-1] * dp**1.5 - gamma_coef[-1] * dp**0.25 * sol.y[-1], 0.0)
    return np.maximum(f, 0.0), sol.nfev
