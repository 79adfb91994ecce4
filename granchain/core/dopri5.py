"""Dormand-Prince 5(4): the tableau and the stage arithmetic shared by every level's driver.

Coefficients from Dormand & Prince (1980) and Hairer, Norsett & Wanner, Solving ODEs I,
Table II.5.2; the dense-output weights are those of Hairer's DOPRI5 code (contd5).
"""

from __future__ import annotations

import numpy as np
from numba import njit

A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
])
B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
# 5th minus embedded 4th order weights: the local error estimate is h sum_q E_q k_q
E = B - np.array([5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100,
                  1 / 40])
# dense output: samples between steps cost one right-hand side each
D = np.array([-12715105075 / 11282082432, 0.0, 87487479700 / 32700410799,
              -10690763975 / 1880347072, 701980252875 / 199316789632,
              -1453857185 / 822651844, 69997945 / 29380423])


@njit(cache=True, inline="always")
def stage_state(y, k, stage, h, out):
    """out = y + h sum_{q < stage} A[stage, q] k[q]: the state at which stage is evaluated.

    stage 6 gives the 5th-order solution itself (its derivative is the next step's k[0])."""
    for j in range(y.shape[0]):
        acc = y[j]
        for q in range(stage):
            acc += h * A[stage, q] * k[q, j]
        out[j] = acc
