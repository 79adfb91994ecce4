"""The 3-D pair contact (core.contact3d, docs/model.md section 15.3): the same law as
core.dem2d's pair contact in the bending plane, objective in 3-D, its spring kept in the
tangent plane, the Coulomb cap and its sliding work, and what the incremental spring
conserves. Unit-free scenes (R ~ 1, A = 1). Every test: issue 26 item 1."""

from __future__ import annotations

import math

import numpy as np

from granchain.core import dem2d
from granchain.core.by_contact import SPLIT_BEAD_BEAD, SPLIT_BEAD_SENSOR
from granchain.core.contact import hertz_normal
from granchain.core.contact3d import (
    H3_SPRING,
    H3_STIFFNESS,
    H3_XI,
    HISTORY3_COLUMNS,
    pair_contact3d,
    sphere_face3d,
    sphere_sphere3d,
    spring_energy3d,
    turn_into_plane,
)
from granchain.core.structs import (
    LOSS_SLIDING,
    LOSS_STIFFNESS,
    POWER_ALL_ENTRIES,
    POWER_NORMAL,
    POWER_TANGENTIAL,
    TANGENTIAL_COLUMNS,
    TANGENTIAL_SPRING,
    TANGENTIAL_STIFFNESS,
    TANGENTIAL_XI,
)

A_COEF = 1.0  # Hertz coefficient A (f_n = A delta^1.5)
GAMMA_N = 0.05  # Tsuji coefficient
K_T = 1.0  # Mindlin coefficient (K = k_t sqrt(delta))
GAMMA_T = 0.005  # tangential dashpot coefficient
MU = 0.3
ZERO = (0.0, 0.0, 0.0)


def _t(a) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


def _scene(t: float, ri: float, rj: float) -> dict[str, np.ndarray]:
    """A pair in the plane z = 0 that loads, sticks, slides, reverses and unloads over
    t in [0, 1]: the overlap rises and falls, the normal turns, both beads move and spin
    (the spins roll i round j, plus a slip that goes back and forth)."""
    d0 = 0.01
    delta, ddelta = d0 * (0.1 + math.sin(math.pi * t)), d0 * math.pi * math.cos(math.pi * t)
    theta, dtheta = 0.3 + 0.4 * t, 0.4
    d, dd = ri + rj - delta, -ddelta
    e = np.array([math.cos(theta), math.sin(theta), 0.0])
    de = dtheta * np.array([-math.sin(theta), math.cos(theta), 0.0])
    xj = np.array([0.02 * t, -0.01 * t, 0.0])
    vj = np.array([0.02, -0.01, 0.0])
    wj = -0.01 + 0.02 * t
    wi = (d * dtheta - rj * wj + 0.05 * math.cos(2 * math.pi * t)) / ri
    return {"xi": xj + d * e, "xj": xj, "vi": vj + dd * e + d * de, "vj": vj,
            "wi": np.array([0.0, 0.0, wi]), "wj": np.array([0.0, 0.0, wj])}


def _face_scene(t: float, ri: float, rj: float) -> dict[str, np.ndarray]:
    """Bead i on the sensor's face y = 0 (the same overlap), drifting and spinning."""
    d0 = 0.01
    delta, ddelta = d0 * (0.1 + math.sin(math.pi * t)), d0 * math.pi * math.cos(math.pi * t)
    return {"xi": np.array([0.01 * t, ri - delta, 0.0]), "xj": np.zeros(3),
            "vi": np.array([0.01, -ddelta, 0.0]), "vj": np.zeros(3),
            "wi": np.array([0.0, 0.0, 0.06 * math.cos(2 * math.pi * t) / ri]),
            "wj": np.zeros(3)}


def _run_2d(n_steps: int, ri: float, rj: float, incremental: bool, face: bool, scene=_scene):
    """core.dem2d's pair contact (bead-bead, or the sensor's: face at y = 0 below bead i)
    called as dem2d_forces calls it, on the scene at t_{n+1} with the spring advanced by the
    half-step velocities."""
    dt = 1.0 / n_steps
    tan = np.zeros((1, TANGENTIAL_COLUMNS))
    rows = []
    for n in range(n_steps):
        s, h = scene((n + 1) * dt, ri, rj), scene((n + 0.5) * dt, ri, rj)
        fb, tb, pw = np.zeros((2, 2)), np.zeros(2), np.zeros(POWER_ALL_ENTRIES)
        split = SPLIT_BEAD_SENSOR if face else SPLIT_BEAD_BEAD
        if face:
            delta = ri - s["xi"][1]  # the sensor face at rest at y = 0
            nx, ny, rvx, rvy = 0.0, 1.0, s["vi"][0], s["vi"][1]
            hvx, hvy = h["vi"][0], h["vi"][1]
            spin, half_spin = ri * s["wi"][2], ri * h["wi"][2]
        else:
            dx, dy = s["xi"][0] - s["xj"][0], s["xi"][1] - s["xj"][1]
            dist = math.sqrt(dx * dx + dy * dy)
            delta = (ri + rj) - dist
            nx, ny = dx / dist, dy / dist
            rvx, rvy = s["vi"][0] - s["vj"][0], s["vi"][1] - s["vj"][1]
            hvx, hvy = h["vi"][0] - h["vj"][0], h["vi"][1] - h["vj"][1]
            spin = ri * s["wi"][2] + rj * s["wj"][2]
            half_spin = ri * h["wi"][2] + rj * h["wj"][2]
        assert delta > 0.0
        ddot = dem2d._closing_rate(rvx, rvy, nx, ny)
        fn, fel = hertz_normal(delta, ddot, A_COEF, GAMMA_N)
        fn, fx, fy, ft = dem2d._pair_contact(
            0, delta, ddot, fn, fel, nx, ny, rvx, rvy, spin, hvx, hvy, half_spin, dt, ri, K_T,
            GAMMA_T, MU, True, incremental, tan, 0, fb, tb, pw, split)
        tb[1] -= rj * ft  # the caller's reaction on j (dem2d_forces)
        t2 = np.array([-ny, nx, 0.0])
        rows.append({
            "force": np.array([fx, fy, 0.0]), "f_t": ft * t2,
            "torque_i": np.array([0.0, 0.0, tb[0]]),
            "torque_j": np.array([0.0, 0.0, 0.0 if face else tb[1]]),
            "spring": tan[0, TANGENTIAL_SPRING] * t2, "xi": tan[0, TANGENTIAL_XI] * t2,
            "k": tan[0, TANGENTIAL_STIFFNESS], "fn": fn,
            "normal_power": pw[POWER_NORMAL], "damp_power": -pw[POWER_TANGENTIAL],
            "sliding": pw[LOSS_SLIDING], "stiffness": pw[LOSS_STIFFNESS]})
    return rows


def _row3(res, hist) -> dict[str, np.ndarray | float]:
    return {"fn": res[1], "force": np.array(res[2]), "f_t": np.array(res[3]),
            "torque_i": np.array(res[4]), "torque_j": np.array(res[5]),
            "normal_power": res[6], "damp_power": res[7], "sliding": res[8],
            "stiffness": res[9], "spring": hist[H3_SPRING:H3_SPRING + 3].copy(),
            "xi": hist[H3_XI:H3_XI + 3].copy(), "k": hist[H3_STIFFNESS]}


def _run_3d(n_steps: int, ri: float, rj: float, incremental: bool, face: bool, scene=_scene,
            rotation: np.ndarray | None = None, mu: float = MU, gamma_t: float = GAMMA_T):
    """core.contact3d on the same steps (the scene rotated by ``rotation`` if given)."""
    dt = 1.0 / n_steps
    q = np.eye(3) if rotation is None else rotation
    hist = np.zeros(HISTORY3_COLUMNS)
    rows = []
    for n in range(n_steps):
        s, h = scene((n + 1) * dt, ri, rj), scene((n + 0.5) * dt, ri, rj)
        s = {key: q @ v for key, v in s.items()}
        h = {key: q @ v for key, v in h.items()}
        if face:
            res = sphere_face3d(_t(s["xi"]), _t(s["vi"]), _t(s["wi"]), _t(h["vi"]),
                                _t(h["wi"]), ri, ZERO, _t(q @ [0.0, 1.0, 0.0]), ZERO, ZERO,
                                A_COEF, GAMMA_N, K_T, gamma_t, mu, True, incremental, dt,
                                hist)
        else:
            res = sphere_sphere3d(_t(s["xi"]), _t(s["xj"]), _t(s["vi"]), _t(s["vj"]),
                                  _t(s["wi"]), _t(s["wj"]), _t(h["vi"]), _t(h["vj"]),
                                  _t(h["wi"]), _t(h["wj"]), ri, rj, A_COEF, GAMMA_N, K_T,
                                  gamma_t, mu, True, incremental, dt, hist)
        assert res[0] > 0.0
        rows.append(_row3(res, hist))
    return rows


def _worst(rows_a, rows_b, transform=None) -> dict[str, float]:
    """The largest difference of each quantity over the run, relative to its largest size."""
    out = {}
    for key in rows_a[0]:
        a = np.array([r[key] for r in rows_a])
        b = np.array([r[key] for r in rows_b])
        if transform is not None and a.ndim == 2:
            a = a @ transform.T
        scale = np.max(np.abs(a))
        out[key] = float(np.max(np.abs(a - b)) / scale) if scale > 0 else float(np.max(b))
    return out


def test_the_bending_plane_restriction_is_the_2d_pair_contact():
    """issue 26 item 1: in the plane z = 0 with spins along z, the 3-D law gives core.dem2d's
    normal and tangential forces, torques on both bodies, spring, displacement, stiffness,
    powers to 1e-12 relative and the losses to 1e-10, through loading, sticking, sliding,
    reversal and unloading: bead-bead (equal radii, incremental; unequal, total) and
    bead-sensor. The losses are differences of nearly equal energies, where the round-off
    of a different order of operations grows (2.9e-12 measured while the 3-D kernels had
    FMA contraction, since removed; the rest 1e-13)."""
    n_steps = 400
    for ri, rj, incremental, face in ((1.0, 1.0, True, False), (1.0, 0.8, False, False),
                                      (1.0, 0.0, True, True)):
        scene = _face_scene if face else _scene
        rows2 = _run_2d(n_steps, ri, rj, incremental, face, scene)
        rows3 = _run_3d(n_steps, ri, rj, incremental, face, scene)
        worst = _worst(rows2, rows3)
        losses = {key: worst.pop(key) for key in ("sliding", "stiffness")}
        assert max(worst.values()) < 1e-12, (ri, rj, incremental, face, worst)
        assert max(losses.values()) < 1e-10, (ri, rj, incremental, face, losses)
        # every phase of the law was exercised
        k = np.array([r["k"] for r in rows2])
        sliding = np.array([r["sliding"] for r in rows2]) != 0.0
        assert np.any(np.diff(k) > 0) and np.any(np.diff(k) < 0)
        assert 20 < np.count_nonzero(sliding) < n_steps - 20
        # and the dashpot held to the cap while the spring sticks (|F_s + f_d| > mu f_n)
        assert sum(abs(np.linalg.norm(r["f_t"]) - MU * r["fn"]) < 1e-15 * r["fn"]
                   and r["sliding"] == 0.0 for r in rows2) > 10
        signs = np.sign([r["spring"] @ [-1.0, 1.0, 0.0] for r in rows2 if r["k"] > 0])
        assert np.any(signs > 0) and np.any(signs < 0)  # the spring reversed


def _skew_scene(t: float, ri: float, rj: float) -> dict[str, np.ndarray]:
    """A pair off every plane: the normal turns about a skew axis, the spins are 3-D."""
    base = _scene(t, ri, rj)
    lift = np.array([0.0, 0.0, 0.004 * math.sin(3.0 * t)])
    dlift = np.array([0.0, 0.0, 0.012 * math.cos(3.0 * t)])
    return {"xi": base["xi"] + lift, "xj": base["xj"], "vi": base["vi"] + dlift,
            "vj": base["vj"],
            "wi": base["wi"] + np.array([0.02 * math.cos(5 * t), -0.03, 0.0]),
            "wj": base["wj"] + np.array([0.01, 0.015 * math.sin(4 * t), 0.0])}


def test_the_rotated_scene_gives_the_rotated_forces_torques_and_springs():
    """issue 26 item 1 (objectivity): a 3-D two-sphere scene and the same scene turned by a
    fixed random rotation Q give Q f, Q torques, Q F_s, Q xi and the same f_n, K and
    powers to 1e-12 relative (measured 2e-13), the same sliding and stiffness losses to
    1e-10 (measured 6e-12), over loading, sticking, sliding and unloading; both forms."""
    rng = np.random.default_rng(26)
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    for incremental in (True, False):
        plain = _run_3d(300, 1.0, 0.8, incremental, False, scene=_skew_scene)
        turned = _run_3d(300, 1.0, 0.8, incremental, False, scene=_skew_scene, rotation=q)
        worst = _worst(plain, turned, transform=q)
        # the losses are differences of nearly equal energies: the round-off of the turned
        # inputs (~1e-16 of d, ~2e-13 of the smallest overlap) grows in them (5.6e-12 measured)
        losses = {key: worst.pop(key) for key in ("sliding", "stiffness")}
        assert max(worst.values()) < 1e-12, worst
        assert max(losses.values()) < 1e-10, losses
        assert np.count_nonzero([r["sliding"] != 0.0 for r in plain]) > 20
        assert max(abs(r["spring"][2]) for r in plain) > 1e-3 * max(
            np.linalg.norm(r["spring"]) for r in plain)  # genuinely out of the plane


def test_the_power_of_the_contact_forces_is_minus_fn_ddot_plus_ft_dot_the_slip_rate():
    """issue 26 item 1 (the torques' sign in 3-D, docs/model.md section 2.4): the power of
    the forces and torques on both spheres, f.(v_i - v_j) + tau_i.w_i + tau_j.w_j, equals
    -f_n delta' + f_t.u_t, with u_t the contact points' relative velocity computed here
    from v + w x r_c (r_c = -R_i n, +R_j n), to 1e-12, at every step of the 3-D scene;
    f_t lies in the tangent plane. An open pair clears its history and returns zeros; a
    frictionless one has f_t = 0 and keeps its history."""
    ri, rj, n_steps = 1.0, 0.8, 300
    dt = 1.0 / n_steps
    hist = np.zeros(HISTORY3_COLUMNS)
    for n in range(n_steps):
        s, h = _skew_scene((n + 1) * dt, ri, rj), _skew_scene((n + 0.5) * dt, ri, rj)
        res = sphere_sphere3d(_t(s["xi"]), _t(s["xj"]), _t(s["vi"]), _t(s["vj"]),
                              _t(s["wi"]), _t(s["wj"]), _t(h["vi"]), _t(h["vj"]),
                              _t(h["wi"]), _t(h["wj"]), ri, rj, A_COEF, GAMMA_N, K_T,
                              GAMMA_T, MU, True, True, dt, hist)
        force, f_t, tau_i, tau_j = (np.array(v) for v in res[2:6])
        nrm = (s["xi"] - s["xj"]) / np.linalg.norm(s["xi"] - s["xj"])
        slip = (s["vi"] + np.cross(s["wi"], -ri * nrm)) - (s["vj"] + np.cross(s["wj"], rj * nrm))
        u_t = slip - (slip @ nrm) * nrm
        ddot = -(s["vi"] - s["vj"]) @ nrm
        power = force @ (s["vi"] - s["vj"]) + tau_i @ s["wi"] + tau_j @ s["wj"]
        scale = abs(res[1] * ddot) + np.linalg.norm(f_t) * np.linalg.norm(u_t)
        assert abs(power - (-res[1] * ddot + f_t @ u_t)) <= 1e-12 * scale
        assert abs(f_t @ nrm) <= 1e-12 * np.linalg.norm(f_t)
    # an open pair (or a sphere off its face) forgets its history, as dem2d's clear_history
    assert np.any(hist != 0.0)
    res = sphere_sphere3d((0.0, 2.5, 0.0), ZERO, ZERO, ZERO, ZERO, ZERO, ZERO, ZERO, ZERO,
                          ZERO, ri, rj, A_COEF, GAMMA_N, K_T, GAMMA_T, MU, True, True, dt, hist)
    assert res[0] < 0.0 and res[1:] == (0.0, ZERO, ZERO, ZERO, ZERO, 0.0, 0.0, 0.0, 0.0)
    assert not np.any(hist)
    hist[:] = 1.0
    res = sphere_face3d((0.0, 1.5, 0.0), ZERO, ZERO, ZERO, ZERO, ri, ZERO, (0.0, 1.0, 0.0),
                        ZERO, ZERO, A_COEF, GAMMA_N, K_T, GAMMA_T, MU, True, True, dt, hist)
    assert res[0] < 0.0 and not np.any(hist)
    # a frictionless contact: f_t = 0, the force f_n n, the history kept as it was
    hist[:] = np.arange(HISTORY3_COLUMNS) + 1.0
    for friction, mu in ((False, MU), (True, 0.0)):
        res = sphere_sphere3d((0.0, 1.75, 0.0), ZERO, (0.1, -0.2, 0.0), ZERO, (0.0, 0.0, 3.0),
                              ZERO, ZERO, ZERO, ZERO, ZERO, ri, rj, A_COEF, GAMMA_N, K_T,
                              GAMMA_T, mu, friction, True, dt, hist)
        assert res[3] == ZERO and res[2] == (0.0, res[1], 0.0) and res[7:] == (0.0, 0.0, 0.0)
        assert np.array_equal(hist, np.arange(HISTORY3_COLUMNS) + 1.0)


def _held(delta: float, n: np.ndarray, u_t: np.ndarray, dt: float, hist: np.ndarray,
          gamma_t: float, mu: float, r: float = 1.0):
    """``pair_contact3d`` on a pair at the exact overlap ``delta`` with normal ``n`` whose
    contact point slides at ``u_t`` (in the plane) by bead i's spin alone: R w_i = u_t x n
    gives -w x n = u_t. The same velocities for the forces and the spring; no normal motion
    (f_n = A delta^1.5 exactly, as hertz_normal computes it)."""
    fn, fel = hertz_normal(delta, 0.0, A_COEF, GAMMA_N)
    w = _t(np.cross(u_t, n))
    return fn, pair_contact3d(delta, 0.0, fn, fel, _t(n), ZERO, w, ZERO, w, dt, r, r, K_T,
                              gamma_t, mu, True, True, hist)


def test_the_spring_stays_in_the_tangent_plane_and_keeps_its_length_while_rolling():
    """issue 26 item 1: bead i rolls without slip once round bead j (the normal turning
    about a skew axis a, the contact point at rest: u_t = 0), carrying a spring with parts
    along a and along the roll. Every step the spring's normal part is <= 1e-12 of its
    length and its length is kept to 1e-12; the turn rule's closed form: the rolling part
    over the part along a shrinks by cos(dtheta) per step (the projection; dtheta the
    normal's turn per step), so after one turn in 720 steps the ratio is 0.973 of its start
    value: the projection's first-order drift towards the roll's axis."""
    r, delta = 1.0, 0.01
    d = 2.0 * r - delta
    a = np.array([0.2, -0.4, 0.7])
    a /= np.linalg.norm(a)
    n0 = np.cross(a, [1.0, 0.0, 0.0])
    n0 /= np.linalg.norm(n0)
    omega, n_steps = 2.0 * math.pi, 720
    dt = 1.0 / n_steps

    def normal(t: float) -> np.ndarray:  # n0 turned about a by omega t (Rodrigues, a . n0 = 0)
        return math.cos(omega * t) * n0 + math.sin(omega * t) * np.cross(a, n0)

    k = K_T * math.sqrt(delta)
    hist = np.zeros(HISTORY3_COLUMNS)
    s_a, s_t = 2e-4, 3e-4  # the spring's parts along a and along the roll (a x n)
    spring = s_a * a + s_t * np.cross(a, n0)
    hist[H3_SPRING:H3_SPRING + 3] = spring
    hist[H3_XI:H3_XI + 3] = -spring / k
    hist[H3_STIFFNESS] = k
    length0 = np.linalg.norm(spring)
    fn, fel = hertz_normal(delta, 0.0, A_COEF, 0.0)
    for n in range(n_steps):
        nn = normal((n + 1) * dt)
        # rolling: v_i = d omega a x n, R w_i = d omega a (so dv - w x n = 0)
        dv = _t(d * omega * np.cross(a, nn))
        w = _t(d * omega * a)
        res = pair_contact3d(delta, 0.0, fn, fel, _t(nn), dv, w, dv, w, dt, r, r, K_T, 0.0,
                             1.0, True, True, hist)
        assert res[6] == 0.0  # never capped
        s = hist[H3_SPRING:H3_SPRING + 3]
        size = np.linalg.norm(s)
        assert abs(s @ nn) <= 1e-12 * size
        assert abs(size - length0) <= 1e-12 * length0
        assert hist[H3_STIFFNESS] == k
    s = hist[H3_SPRING:H3_SPRING + 3]
    nn = normal(1.0)
    ratio = (s @ np.cross(a, nn)) / (s @ a)
    expected = (s_t / s_a) * math.cos(omega * dt) ** n_steps
    assert abs(ratio - expected) <= 1e-10 * abs(expected)
    assert abs(expected / (s_t / s_a) - 0.9729) < 1e-4
    # the turn rule itself: exact in the plane of the turn; a vector along n is dropped
    t0, t1 = np.cross(a, n0), np.cross(a, normal(0.1))
    assert np.allclose(turn_into_plane(_t(3.0 * t0), _t(normal(0.1))), 3.0 * t1, rtol=0,
                       atol=1e-15)
    assert turn_into_plane(_t(n0), _t(n0)) == ZERO


def test_the_coulomb_cap_holds_and_a_steady_slide_dissipates_mu_fn_times_the_slip():
    """issue 26 item 1: a pair held at a fixed overlap whose contact point slides at a
    constant speed, first straight, then along a direction turning in the tangent plane,
    the dashpot on. Every step |f_t| <= mu f_n (1e-12), |f_t| = mu f_n while sliding; over
    the steady straight slide the booked sliding work equals mu f_n times the slip distance
    (closed form, 1e-12) and f_t opposes the slip."""
    delta = 0.01
    nrm = np.array([0.3, 0.5, -0.8])
    nrm /= np.linalg.norm(nrm)
    e1 = np.cross(nrm, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(nrm, e1)
    speed, n_steps = 0.02, 600
    dt = 1.0 / n_steps
    hist = np.zeros(HISTORY3_COLUMNS)
    steady_loss, steady_slip, capped_steps, damped_steps = 0.0, 0.0, 0, 0
    was_capped = False
    for n in range(n_steps):
        t = (n + 1) * dt
        turn = 0.0 if t < 0.5 else 2.0 * (t - 0.5)  # radians: straight, then turning
        slip_dir = math.cos(turn) * e1 + math.sin(turn) * e2
        fn, res = _held(delta, nrm, speed * slip_dir, dt, hist, GAMMA_T, MU)
        cap = MU * fn
        f_t = np.array(res[1])
        size = np.linalg.norm(f_t)
        assert size <= cap * (1.0 + 1e-12)
        assert abs(f_t @ nrm) <= 1e-12 * cap
        capped = res[6] != 0.0
        damped_steps += res[5] != 0.0
        if capped:
            capped_steps += 1
            assert abs(size - cap) <= 1e-12 * cap
        if capped and was_capped and turn == 0.0:  # steady: capped at both ends of the step
            steady_loss += res[6]
            steady_slip += speed * dt
            assert np.allclose(f_t / size, -e1, rtol=0, atol=1e-12)
        was_capped = capped
    assert capped_steps > n_steps // 2 and damped_steps > 10
    assert steady_slip > 0.3 * speed
    assert abs(steady_loss - cap * steady_slip) <= 1e-12 * cap * steady_slip


def test_a_closed_tangential_loop_returns_the_spring_to_zero_without_loss():
    """issue 26 item 1: no dashpot, no slip, fixed overlap: the contact point runs once round
    a closed loop in the tangent plane. The incremental spring (a linear spring at fixed K)
    returns to zero to round-off, stores (1/2) K |xi|^2 on the way, and the booked loss is
    zero (the trapezoid is exact for it). Under pure normal unloading at fixed xi it keeps
    F_s / K (the Mindlin-Deresiewicz rule) and reloading keeps F_s (dF_s = -K dxi = 0):
    either way the stored energy |F_s|^2 / (2 K) only falls, and the fall is booked as
    stiffness loss, so a normal motion never creates tangential energy."""
    delta = 0.01
    nrm = np.array([-0.6, 0.2, 0.5])
    nrm /= np.linalg.norm(nrm)
    e1 = np.cross(nrm, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(nrm, e1)
    speed, n_steps = 0.05, 400
    dt = 1.0 / n_steps
    k = K_T * math.sqrt(delta)
    hist = np.zeros(HISTORY3_COLUMNS)
    loss, biggest = 0.0, 0.0
    for n in range(n_steps):
        phase = 2.0 * math.pi * (n + 0.5) * dt  # the half-step rate advances the spring
        u = speed * (math.cos(phase) * e1 + math.sin(phase) * e2)
        _fn, res = _held(delta, nrm, u, dt, hist, 0.0, 10.0)
        assert res[6] == 0.0
        loss += res[7]
        xi = hist[H3_XI:H3_XI + 3]
        energy = spring_energy3d(hist, True)
        biggest = max(biggest, energy)
        assert abs(energy - 0.5 * k * xi @ xi) <= 1e-12 * biggest
    assert biggest > 0.0
    assert np.linalg.norm(hist[H3_SPRING:H3_SPRING + 3]) <= 1e-12 * math.sqrt(2 * k * biggest)
    assert abs(loss) <= 1e-12 * biggest
    # pure normal unloading at fixed xi: F_s / K kept, the energy dropped booked as loss
    hist[H3_SPRING:H3_SPRING + 3] = -k * 0.004 * e1
    ratio0 = hist[H3_SPRING:H3_SPRING + 3] / hist[H3_STIFFNESS]
    e_start = spring_energy3d(hist, True)
    booked = 0.0
    for n in range(50):
        _fn, res = _held(delta * (1.0 - 0.01 * (n + 1)), nrm, np.zeros(3), dt, hist, 0.0, 1.0)
        booked += res[7]
    kept = hist[H3_SPRING:H3_SPRING + 3] / hist[H3_STIFFNESS]
    assert np.linalg.norm(kept - ratio0) <= 1e-12 * np.linalg.norm(ratio0)
    assert booked > 0.0
    assert abs(booked - (e_start - spring_energy3d(hist, True))) <= 1e-12 * e_start
    spring_low = hist[H3_SPRING:H3_SPRING + 3].copy()
    e_low = spring_energy3d(hist, True)
    booked = 0.0
    for n in range(50):
        _fn, res = _held(delta * (0.5 + 0.01 * (n + 1)), nrm, np.zeros(3), dt, hist, 0.0, 1.0)
        assert res[7] >= 0.0
        booked += res[7]
    assert np.linalg.norm(hist[H3_SPRING:H3_SPRING + 3] - spring_low) <= 1e-15 * np.linalg.norm(
        spring_low)
    assert abs(booked - (e_low - spring_energy3d(hist, True))) <= 1e-12 * e_low
