"""Euler-Bernoulli frame elements: statics and dynamics against beam theory (MODEL.md section 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granchain.core.beam import build_frame, hermite, internal_force, strain_energy

E, R_G, RHO = 0.46e9, 6.35e-3, 4302.0
AREA = math.pi * R_G**2
INERTIA = 0.25 * math.pi * R_G**4


def line(length: float, elements: int, angle: float = 0.0, bow: float = 0.0):
    """Nodes and tangent angles of a straight (or gently bowed) line at ``angle``."""
    s = np.linspace(0.0, length, elements + 1)
    off = bow * np.sin(np.pi * s / length)
    slope = bow * np.pi / length * np.cos(np.pi * s / length)
    c, sn = math.cos(angle), math.sin(angle)
    nodes = np.column_stack([c * s - sn * off, sn * s + c * off])
    return nodes, angle + np.arctan(slope)


def solve_static(frame, load):
    f = frame.free
    u = np.zeros(frame.n_dof)
    u[f] = np.linalg.solve(frame.stiffness[np.ix_(f, f)], load[f])
    return u


@pytest.mark.parametrize("angle", [0.0, 0.3, math.pi / 2])
@pytest.mark.parametrize("lumped", [True, False])
def test_cantilever_tip_load_matches_beam_theory(angle, lumped):
    length, n, p = 0.4, 10, 0.1
    frame = build_frame([line(length, n, angle)], E, AREA, INERTIA, RHO, lumped=lumped,
                        fixed=[(0, 0), (0, 1), (0, 2)])
    load = np.zeros(frame.n_dof)
    load[3 * n + 1] = p  # lateral (nodal frame) at the tip
    u = solve_static(frame, load)
    assert u[3 * n + 1] == pytest.approx(p * length**3 / (3 * E * INERTIA), rel=1e-9)
    assert u[3 * n + 2] == pytest.approx(p * length**2 / (2 * E * INERTIA), rel=1e-9)
    # the element-by-element kernels agree with the assembled matrix
    f = np.zeros(frame.n_dof)
    internal_force(u, frame.ke, frame.elem_nodes, f)
    assert np.allclose(-f, frame.stiffness @ u, atol=1e-12)
    assert strain_energy(u, frame.ke, frame.elem_nodes) == pytest.approx(0.5 * u @ load)


def test_simply_supported_midspan_load():
    length, n, p = 0.4, 8, 0.2
    frame = build_frame([line(length, n)], E, AREA, INERTIA, RHO,
                        fixed=[(0, 0), (0, 1), (n, 1)])
    load = np.zeros(frame.n_dof)
    load[3 * (n // 2) + 1] = -p
    u = solve_static(frame, load)
    assert -u[3 * (n // 2) + 1] == pytest.approx(p * length**3 / (48 * E * INERTIA), rel=1e-9)


@pytest.mark.parametrize("lumped", [True, False])
def test_cantilever_first_frequency(lumped):
    length, n = 0.4, 40
    frame = build_frame([line(length, n, 0.7)], E, AREA, INERTIA, RHO, lumped=lumped,
                        fixed=[(0, 0), (0, 1), (0, 2)])
    w, _ = frame.eigen(1)
    exact = 1.875104069**2 / length**2 * math.sqrt(E * INERTIA / (RHO * AREA))
    assert w[0] == pytest.approx(exact, rel=1e-2)


def test_clamped_guided_first_frequency():
    """Default guide ends: bottom clamped; top held sideways, free axially and in rotation."""
    length, n = 0.4, 40
    frame = build_frame([line(length, n, math.pi / 2)], E, AREA, INERTIA, RHO,
                        fixed=[(0, 0), (0, 1), (0, 2), (n, 1)])
    w, _ = frame.eigen(1)
    exact = 3.926602312**2 / length**2 * math.sqrt(E * INERTIA / (RHO * AREA))
    assert w[0] == pytest.approx(exact, rel=1e-2)


def test_lumped_mass_and_rigid_body_modes():
    length, n = 0.4, 12
    frame = build_frame([line(length, n, 0.4, bow=0.02)], E, AREA, INERTIA, RHO)
    m = frame.mass
    assert np.allclose(m, np.diag(np.diag(m)))  # HRZ: diagonal
    # a global translation costs no strain and carries the whole mass
    phi = frame.node_angle
    for dx, dy in ((1.0, 0.0), (0.0, 1.0)):
        u = np.zeros(frame.n_dof)
        u[0::3] = dx * np.cos(phi) + dy * np.sin(phi)  # nodal frames: axial, lateral
        u[1::3] = -dx * np.sin(phi) + dy * np.cos(phi)
        assert np.abs(frame.stiffness @ u).max() < 1e-9 * np.abs(frame.stiffness).max()
        total = RHO * AREA * np.hypot(*np.diff(frame.nodes, axis=0).T).sum()
        assert u @ m @ u == pytest.approx(total)


def test_hermite_shape_functions():
    for xi in np.linspace(0.0, 1.0, 11):
        h1, h2, h3, h4, d1, d2, d3, d4 = hermite(xi)
        assert h1 + h3 == pytest.approx(1.0)
        assert d1 + d3 == pytest.approx(0.0, abs=1e-12)
        assert h2 + h3 + h4 == pytest.approx(xi)  # linear field x = xi is interpolated exactly
    assert hermite(0.0)[:4] == (1.0, 0.0, 0.0, 0.0)
    assert hermite(1.0)[:4] == (0.0, 0.0, 1.0, 0.0)


def test_curved_reference_has_no_facets():
    """The Hermite reference line of a meshed arc stays on the arc (chords would sag ~ L^2/8rho)."""
    from granchain.core.dem2d import _curve_position

    rho_c, n = 0.36, 40
    ang = np.linspace(-0.5, 0.5, n + 1)
    nodes = np.column_stack([rho_c * np.cos(ang), rho_c * np.sin(ang)])
    frame = build_frame([(nodes, ang + math.pi / 2)], E, AREA, INERTIA, RHO)
    q = np.zeros(6)
    worst = 0.0
    for e in range(n):
        for xi in np.linspace(0, 1, 9):
            x, y = _curve_position(e, xi, frame.elem, q)
            worst = max(worst, abs(math.hypot(x, y) - rho_c))
    chord_sag = (rho_c * 1.0 / n) ** 2 / (8 * rho_c)
    assert worst < 1e-4 * chord_sag
