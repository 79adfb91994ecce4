"""Viscoelastic tubes on the 3-D frame element (core.beam3d): the internal variables of a
generalized Maxwell (Prony series) beam, core.prony's in 3-D (docs/model.md sections 14 and
15.12; issue 26 item 4).

The section's resultants are the relaxed frame's (the tubes built with E_inf: beam3d's
``internal_force``) plus, for each Maxwell arm k (spring E_k, relaxation time tau_k), its
own axial force N_k, torque T_k and bending moments: dS_k/dt = K_k X' - S_k / tau_k, with X
the strain (axial eps, twist rate phi, the curvatures v'' of the x-y plane and w'' of the
x-z plane) and K_k the arm's section stiffness: E_k A, G_k J, E_k I_z, E_k I_y. The arm's
shear modulus is G_k = E_k / (2 (1 + nu)) with the material's Poisson ratio nu (a constant
nu: the shear relaxes as the tension does, G(t) / E(t) = 1 / (2 (1 + nu)) at all times).

In an element (local DOF (u, v, w, theta_x, theta_y, theta_z) x 2, from the nodal frames by
T_n = E3_T1 / E3_T2 as ``internal_force`` takes them; its chord axes, the curved reference's
slopes E3_SY* / E3_SZ* entering neither, as in ``internal_force``: the shallow-element
stiffness) eps and phi are constant, the curvatures linear: N_k and T_k are one value per
element, each plane's moment is held at the two Gauss points xi_g = 1/2 -+ 1/(2 sqrt 3),
where the two-point rule integrates the virtual work exactly. Row e of ``visco`` holds, for
arm k from column 6 k: N_k, T_k, M_v at the two Gauss points (x-y plane, conjugate to v''),
M_w at the two (x-z plane, conjugate to w''; theta_y = -w').

The update over a Verlet step is core.prony's exact exponential one (the strain moves
linearly in time over the step), s_new = a s_old + K_k c (X_new - X_old), a = exp(-dt/tau),
c = tau (1 - a) / dt; the step's dissipation is the trapezoid of the arm's forces times the
strain increment minus the change of the arm springs' stored energy, so the energy balance
stays second order in dt. The driver (core.dem3d.integrate_dem3d) calls ``prony3d_forces``
after dem3d_forces (which leaves the arms out: the static settle's arms are relaxed, zero)
and only where the model has arms, so that an elastic run's force evaluation is unchanged.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from granchain.core.beam3d import (
    E3_L,
    E3_R10,
    E3_R11,
    E3_R12,
    E3_R20,
    E3_R21,
    E3_R22,
    E3_T1,
    E3_T2,
    STRAIN3_AXIAL,
    STRAIN3_BENDING_IN_PLANE,
    STRAIN3_BENDING_OUT_OF_PLANE,
    STRAIN3_TORSION,
    Section,
    _subtract_nodal,
    _to_local,
    shear_modulus,
)

# columns of the arms' table (Dem3dModel.arms, one row per Maxwell arm): its relaxation
# time and its section stiffnesses E_k A, G_k J, E_k I_z (the x-y plane), E_k I_y (x-z)
ARM3_TIME, ARM3_AXIAL, ARM3_TORSION, ARM3_BENDING_XY, ARM3_BENDING_XZ = range(5)
ARM3_COLUMNS = 5
VISCO3_PER_ARM = 6  # per arm and element: N, T, M_v at two Gauss points, M_w at two
GAUSS_1 = 0.5 - 0.5 / math.sqrt(3.0)
GAUSS_2 = 0.5 + 0.5 / math.sqrt(3.0)
# core.beam3d.strain_energy_by_mechanism's: below this sin^2 of the angle between an
# element's axis and the plane's normal, all its bending is in the plane
_NORMAL_AXIS_SIN2 = 1e-20


def arm_table3d(arms: tuple[tuple[float, float], ...], poisson_ratio: float,
                section: Section) -> np.ndarray:
    """Dem3dModel.arms from the material's arms (E_k, tau_k) (viscoelastic.relaxed_and_arms),
    its Poisson ratio (G_k = E_k / (2 (1 + nu))) and the tubes' section; () gives the empty
    table of an elastic tube."""
    table = np.zeros((len(arms), ARM3_COLUMNS))
    for k, (modulus, tau) in enumerate(arms):
        table[k, ARM3_TIME] = tau
        table[k, ARM3_AXIAL] = modulus * section.area
        table[k, ARM3_TORSION] = shear_modulus(modulus, poisson_ratio) * section.torsion_constant
        table[k, ARM3_BENDING_XY] = modulus * section.second_moment_z
        table[k, ARM3_BENDING_XZ] = modulus * section.second_moment_y
    return table


def visco_state3d(n_elements: int, arms: np.ndarray) -> np.ndarray:
    """Dem3dState.visco: every arm relaxed (zero internal forces)."""
    return np.zeros((n_elements, VISCO3_PER_ARM * arms.shape[0]))


# columns of ``prony3d_forces``'s per-arm coefficients: the step they are for, the decay
# exp(-dt / tau), the gain tau (1 - a) / dt and the inverse section stiffnesses
COEF3_DT, COEF3_DECAY, COEF3_GAIN, COEF3_INV_AXIAL, COEF3_INV_TORSION, COEF3_INV_XY, \
    COEF3_INV_XZ = range(7)
COEF3_COLUMNS = 7


def arm_coefficients(arms: np.ndarray) -> np.ndarray:
    """``prony3d_forces``'s coefficient rows, one per arm, for no step yet (filled at the
    first call, and again whenever dt changes)."""
    return np.full((arms.shape[0], COEF3_COLUMNS), -1.0)


@njit(cache=True)
def _coefficients(dt, arms, coef):
    """coef's rows for a step of dt (the exponentials once per arm and step length, not
    per element)."""
    for k in range(arms.shape[0]):
        if coef[k, COEF3_DT] != dt:
            h = dt / arms[k, ARM3_TIME]
            coef[k, COEF3_DT] = dt
            coef[k, COEF3_DECAY] = math.exp(-h)
            coef[k, COEF3_GAIN] = -math.expm1(-h) / h  # tau (1 - a) / dt, for small h too
            coef[k, COEF3_INV_AXIAL] = 1.0 / arms[k, ARM3_AXIAL]
            coef[k, COEF3_INV_TORSION] = 1.0 / arms[k, ARM3_TORSION]
            coef[k, COEF3_INV_XY] = 1.0 / arms[k, ARM3_BENDING_XY]
            coef[k, COEF3_INV_XZ] = 1.0 / arms[k, ARM3_BENDING_XZ]


@njit(cache=True, inline="always")
def _curvature(length, a, c, d, g):
    """A plane's Hermite curvature at xi = g: ((12 xi - 6) a / L + (6 xi - 4) c + (6 xi - 2) d)
    / L, with a = w1 - w2 of its translations and c, d its end rotations (signed as dw/dx)."""
    inv = 1.0 / length
    return ((12.0 * g - 6.0) * a * inv + (6.0 * g - 4.0) * c + (6.0 * g - 2.0) * d) * inv


@njit(cache=True, inline="always")
def _strains(row, rates, n1, n2, scale):
    """The element's axial strain, twist rate, v'' and w'' at the two Gauss points of the
    nodal-frame DOF ``scale`` x rates (internal_force's transforms and signs)."""
    length = row[E3_L]
    u1, v1, w1 = _to_local(row, E3_T1, rates[n1], rates[n1 + 1], rates[n1 + 2])
    x1, y1, z1 = _to_local(row, E3_T1, rates[n1 + 3], rates[n1 + 4], rates[n1 + 5])
    u2, v2, w2 = _to_local(row, E3_T2, rates[n2], rates[n2 + 1], rates[n2 + 2])
    x2, y2, z2 = _to_local(row, E3_T2, rates[n2 + 3], rates[n2 + 4], rates[n2 + 5])
    inv = scale / length
    eps = (u2 - u1) * inv
    phi = (x2 - x1) * inv
    kv1 = scale * _curvature(length, v1 - v2, z1, z2, GAUSS_1)
    kv2 = scale * _curvature(length, v1 - v2, z1, z2, GAUSS_2)
    kw1 = scale * _curvature(length, w1 - w2, -y1, -y2, GAUSS_1)
    kw2 = scale * _curvature(length, w1 - w2, -y1, -y2, GAUSS_2)
    return eps, phi, kv1, kv2, kw1, kw2


@njit(cache=True, inline="always")
def _apply(row, n1, n2, axial, torque, mv1, mv2, mw1, mw2, fg):
    """fg -= the nodal forces of the resultants (virtual work L (N eps + T phi + sum_g 1/2
    (M_v v'' + M_w w'')_g)), back to the nodal frames by T_n^T."""
    length = row[E3_L]
    inv = 1.0 / length
    hl = 0.5 * length
    sv = hl * ((12.0 * GAUSS_1 - 6.0) * mv1 + (12.0 * GAUSS_2 - 6.0) * mv2) * inv * inv
    zv1 = hl * ((6.0 * GAUSS_1 - 4.0) * mv1 + (6.0 * GAUSS_2 - 4.0) * mv2) * inv
    zv2 = hl * ((6.0 * GAUSS_1 - 2.0) * mv1 + (6.0 * GAUSS_2 - 2.0) * mv2) * inv
    sw = hl * ((12.0 * GAUSS_1 - 6.0) * mw1 + (12.0 * GAUSS_2 - 6.0) * mw2) * inv * inv
    yw1 = -hl * ((6.0 * GAUSS_1 - 4.0) * mw1 + (6.0 * GAUSS_2 - 4.0) * mw2) * inv
    yw2 = -hl * ((6.0 * GAUSS_1 - 2.0) * mw1 + (6.0 * GAUSS_2 - 2.0) * mw2) * inv
    _subtract_nodal(fg, n1, row, E3_T1, -axial, sv, sw)
    _subtract_nodal(fg, n1 + 3, row, E3_T1, -torque, yw1, zv1)
    _subtract_nodal(fg, n2, row, E3_T2, axial, -sv, -sw)
    _subtract_nodal(fg, n2 + 3, row, E3_T2, torque, yw2, zv2)


@njit(cache=True)
def prony3d_forces(dt, rates, elem_nodes, elem, arms, visco, fg, coef):
    """fg -= the arms' nodal forces after advancing them over dt (0: no advance) with the
    nodal-frame DOF rates ``rates`` (a Verlet step: the half-step velocities, so that dt
    times them is the step's displacement); returns the energy the arms dissipated over the
    step (the trapezoid of their work minus the change of their stored energy; 0 at dt = 0).
    ``coef`` (``arm_coefficients``) keeps each arm's coefficients for the last dt. No
    allocation: element by element, the arms summed in registers."""
    n_arms = arms.shape[0]
    loss = 0.0
    if dt > 0.0:
        _coefficients(dt, arms, coef)
    for e in range(elem_nodes.shape[0]):
        row = elem[e]
        n1 = 6 * elem_nodes[e, 0]
        n2 = 6 * elem_nodes[e, 1]
        s_n = s_t = s_v1 = s_v2 = s_w1 = s_w2 = 0.0
        if dt > 0.0:
            d_eps, d_phi, d_v1, d_v2, d_w1, d_w2 = _strains(row, rates, n1, n2, dt)
            part = 0.0
            for k in range(n_arms):
                a = coef[k, COEF3_DECAY]
                gain = coef[k, COEF3_GAIN]
                c = VISCO3_PER_ARM * k
                k_n, k_t = arms[k, ARM3_AXIAL], arms[k, ARM3_TORSION]
                k_v, k_w = arms[k, ARM3_BENDING_XY], arms[k, ARM3_BENDING_XZ]
                i_n, i_t = coef[k, COEF3_INV_AXIAL], coef[k, COEF3_INV_TORSION]
                i_v, i_w = coef[k, COEF3_INV_XY], coef[k, COEF3_INV_XZ]
                n_o, t_o = visco[e, c], visco[e, c + 1]
                v1_o, v2_o = visco[e, c + 2], visco[e, c + 3]
                w1_o, w2_o = visco[e, c + 4], visco[e, c + 5]
                n_n = a * n_o + gain * k_n * d_eps
                t_n = a * t_o + gain * k_t * d_phi
                v1_n = a * v1_o + gain * k_v * d_v1
                v2_n = a * v2_o + gain * k_v * d_v2
                w1_n = a * w1_o + gain * k_w * d_w1
                w2_n = a * w2_o + gain * k_w * d_w2
                visco[e, c], visco[e, c + 1] = n_n, t_n
                visco[e, c + 2], visco[e, c + 3] = v1_n, v2_n
                visco[e, c + 4], visco[e, c + 5] = w1_n, w2_n
                s_n += n_n
                s_t += t_n
                s_v1 += v1_n
                s_v2 += v2_n
                s_w1 += w1_n
                s_w2 += w2_n
                # (1/2)(s_old + s_new) dX - (s_new^2 - s_old^2) / (2 K), Gauss weights 1/2
                part += ((n_o + n_n) * (d_eps - (n_n - n_o) * i_n)
                         + (t_o + t_n) * (d_phi - (t_n - t_o) * i_t)
                         + 0.5 * ((v1_o + v1_n) * (d_v1 - (v1_n - v1_o) * i_v)
                                  + (v2_o + v2_n) * (d_v2 - (v2_n - v2_o) * i_v)
                                  + (w1_o + w1_n) * (d_w1 - (w1_n - w1_o) * i_w)
                                  + (w2_o + w2_n) * (d_w2 - (w2_n - w2_o) * i_w)))
            loss += 0.5 * row[E3_L] * part
        else:
            for k in range(n_arms):
                c = VISCO3_PER_ARM * k
                s_n += visco[e, c]
                s_t += visco[e, c + 1]
                s_v1 += visco[e, c + 2]
                s_v2 += visco[e, c + 3]
                s_w1 += visco[e, c + 4]
                s_w2 += visco[e, c + 5]
        _apply(row, n1, n2, s_n, s_t, s_v1, s_v2, s_w1, s_w2, fg)
    return loss


@njit(cache=True)
def prony3d_energy(elem, arms, visco):
    """The arms' stored (spring) energy: sum over elements and arms of L (N^2 / (2 E_k A) +
    T^2 / (2 G_k J) + (1/2) sum_g (M_v^2 / (2 E_k I_z) + M_w^2 / (2 E_k I_y)))."""
    total = 0.0
    for e in range(visco.shape[0]):
        part = 0.0
        for k in range(arms.shape[0]):
            c = VISCO3_PER_ARM * k
            part += (0.5 * visco[e, c] ** 2 / arms[k, ARM3_AXIAL]
                     + 0.5 * visco[e, c + 1] ** 2 / arms[k, ARM3_TORSION]
                     + 0.25 * (visco[e, c + 2] ** 2 + visco[e, c + 3] ** 2)
                     / arms[k, ARM3_BENDING_XY]
                     + 0.25 * (visco[e, c + 4] ** 2 + visco[e, c + 5] ** 2)
                     / arms[k, ARM3_BENDING_XZ])
        total += elem[e, E3_L] * part
    return total


@njit(cache=True)
def prony3d_energy_by_mechanism(elem, arms, visco, normal, out):
    """out[STRAIN3_*] += the arms' stored energy split as
    core.beam3d.strain_energy_by_mechanism splits the elastic part: axial, torsion, bending
    in the plane whose unit normal is ``normal`` (any length > 0) and out of it (the arm's
    moment m = M_v e_y + M_w e_z and its spring's curvature c = M_v / (E_k I_z) e_y + M_w /
    (E_k I_y) e_z projected on b = e_x x n / |e_x x n| and o = e_x x b: 1/2 (m.b)(c.b) and
    1/2 (m.o)(c.o), summing to the arm's bending energy exactly). The four parts sum to
    ``prony3d_energy``."""
    nn = math.sqrt(normal[0] * normal[0] + normal[1] * normal[1] + normal[2] * normal[2])
    g0, g1, g2 = normal[0] / nn, normal[1] / nn, normal[2] / nn
    for e in range(visco.shape[0]):
        row = elem[e]
        ny = row[E3_R10] * g0 + row[E3_R11] * g1 + row[E3_R12] * g2
        nz = row[E3_R20] * g0 + row[E3_R21] * g1 + row[E3_R22] * g2
        p2 = ny * ny + nz * nz
        whole = p2 <= _NORMAL_AXIS_SIN2
        byy = 1.0 if whole else nz * nz / p2
        bzz = 1.0 if whole else ny * ny / p2
        byz = 0.0 if whole else -ny * nz / p2
        axial = torsion = inside = outside = 0.0
        for k in range(arms.shape[0]):
            c = VISCO3_PER_ARM * k
            axial += 0.5 * visco[e, c] ** 2 / arms[k, ARM3_AXIAL]
            torsion += 0.5 * visco[e, c + 1] ** 2 / arms[k, ARM3_TORSION]
            iv = 1.0 / arms[k, ARM3_BENDING_XY]
            iw = 1.0 / arms[k, ARM3_BENDING_XZ]
            for g in range(2):  # Gauss weight 1/2 each
                mv, mw = visco[e, c + 2 + g], visco[e, c + 4 + g]
                total = 0.25 * (mv * mv * iv + mw * mw * iw)
                part = 0.25 * (mv * mv * byy * iv + mw * mw * bzz * iw
                               + mv * mw * byz * (iv + iw))
                inside += total if whole else part
                outside += 0.0 if whole else total - part
        length = row[E3_L]
        out[STRAIN3_AXIAL] += length * axial
        out[STRAIN3_TORSION] += length * torsion
        out[STRAIN3_BENDING_IN_PLANE] += length * inside
        out[STRAIN3_BENDING_OUT_OF_PLANE] += length * outside
