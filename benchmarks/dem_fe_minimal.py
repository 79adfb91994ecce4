"""dem-fe's Verlet step against a minimal numba loop of the same equations (issue 25 item 5).

    .venv/bin/python benchmarks/dem_fe_minimal.py [--steps 20000] [--rounds 7]

As benchmarks/chain1d_baselines.py's ``minimal_numba`` does for chain1d: the smallest
hand-written velocity-Verlet loop of dem-fe's equations on the paper's curved chain
(Delta = 40.5 mm, 113 g, settled, as benchmarks/bench_dem_step.py), recording only the
sensor force. The same contact equations, by the same helpers of granchain/core (Hertz +
Tsuji ``hertz_normal``, Mindlin-Coulomb ``mindlin_coulomb``, the bead-guide closest point
on the deformed Hermite centre line ``closest_point`` warm-started from the last step, the
point load's spread onto the element, the beams' ``internal_force``), the same scheme (the
forces at the predicted end-of-step velocities, the tangential springs advanced with the
half-step ones), lumped guide mass; every bead-guide pair looked at every step, and again
with the kernel's skip of far-open pairs (its bound on how fast a gap can close). Left
out, what the kernel adds to the equations: the energy account, the damping and friction
powers and their split by contact type, the largest overlaps and the sensor peak over
every step, the stability guard, the normal-law, sensor-cap, Rayleigh, Prony, top-slider
and top-plate branches (none on this scene: the loop refuses a model that has them). The
loops give the kernel's sensor force (checked first, to 1e-9 of its peak; measured: bit
for bit); then CPU time per step (``time.process_time``) in rounds of the three, the
order rotating from round to round: the machine is shared and noisy.
"""

from __future__ import annotations

import argparse
import copy
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granchain.config import apply_overrides, build_config  # noqa: E402
from granchain.core.beam import element_local_dofs, internal_force  # noqa: E402
from granchain.core.contact import hertz_normal, mindlin_coulomb  # noqa: E402
from granchain.core.dem2d import integrate_dem2d  # noqa: E402
from granchain.core.guide_contact import (  # noqa: E402
    closest_point,
    curve_position,
    curve_velocity,
    spread_point_load,
)
from granchain.core.structs import (  # noqa: E402
    BEAD_INVERSE_INERTIA,
    BEAD_INVERSE_MASS,
    BEAD_MASS,
    BEAD_RADIUS,
    FLAG_BEAM,
    FLAG_FRICTION,
    FLAG_INCREMENTAL,
    FLAG_LUMPED,
    FLAG_RAYLEIGH,
    FLAG_VISCOELASTIC,
    GUIDE_FRICTION,
    GUIDE_HERTZ,
    GUIDE_LONGEST_ELEMENT,
    GUIDE_MINDLIN,
    GUIDE_RADIUS,
    GUIDE_TANGENTIAL_DAMPING,
    GUIDE_TSUJI,
    GUIDE_TUBE_COS,
    SEARCH_REVISIT,
    SEARCH_TRAVEL,
    SEARCH_XI,
    TANGENTIAL_SPRING,
    TANGENTIAL_STIFFNESS,
    TANGENTIAL_XI,
    Dem2dVerletRun,
    dem2d_histories,
)
from granchain.models import dem, settle  # noqa: E402


@njit(cache=True, inline="always")
def _contact(i, delta, ddot, nx, ny, rvx, rvy, spin, hvx, hvy, half_spin, dt, radius,
             a, gamma, k_t, gamma_t, mu, incremental, tan, k, fb, tb):
    """One closed contact of bead i: Hertz + Tsuji, Mindlin-Coulomb; its force on i added
    to fb, tb; returns (f_n, f_x, f_y, f_t)."""
    fn, _fel = hertz_normal(delta, ddot, a, gamma)
    ft = 0.0
    if mu > 0.0:
        xidot = -rvx * ny + rvy * nx - spin
        step = (-hvx * ny + hvy * nx - half_spin) * dt
        ft, xi, spring, k_spring, _sl, _st, _d = mindlin_coulomb(
            tan[k, TANGENTIAL_XI], xidot, step, delta, k_t, gamma_t, mu, fn, incremental,
            tan[k, TANGENTIAL_SPRING], tan[k, TANGENTIAL_STIFFNESS])
        tan[k, TANGENTIAL_XI] = xi
        tan[k, TANGENTIAL_SPRING] = spring
        tan[k, TANGENTIAL_STIFFNESS] = k_spring
    fx = fn * nx - ft * ny
    fy = fn * ny + ft * nx
    fb[i, 0] += fx
    fb[i, 1] += fy
    tb[i] -= radius * ft
    return fn, fx, fy, ft


@njit(cache=True)
def _forces(pos, vel, omg, st, u, gv, vel_h, omg_h, gv_h, dt, beads, pairs, gp, striker_mass,
            gravity, incremental, elem_nodes, elem, guide_elems, tan_bb, tan_bg, bg_elem,
            bg_xi, fb, tb, fg, q, qv, skip, revisit, travel):
    """Every force at (pos, vel, omg, st, u, gv); springs advanced with the half-step
    (vel_h, omg_h, gv_h) over dt. With ``skip`` (and dt > 0), the kernel's skip of open
    bead-guide pairs that cannot have closed yet (``revisit``, the travel ``travel[0]``).
    Returns (the striker's vertical force, the sensor's)."""
    nb = pos.shape[0]
    for i in range(nb):
        fb[i, 0] = 0.0
        fb[i, 1] = -beads[i, BEAD_MASS] * gravity
        tb[i] = 0.0
    for a in range(fg.shape[0]):
        fg[a] = 0.0
    f_striker = -striker_mass * gravity
    r0 = beads[0, BEAD_RADIUS]
    delta = r0 - (st[0] - pos[0, 1])  # striker face on bead 0: n = (0, -1)
    if delta > 0.0:
        closing = vel[0, 1] - st[1]
        _fn, _fx, fy, _ft = _contact(
            0, delta, closing, 0.0, -1.0, vel[0, 0], closing, r0 * omg[0], vel_h[0, 0], 0.0,
            r0 * omg_h[0], dt, r0, pairs[0, 0], pairs[0, 1], pairs[0, 2], pairs[0, 3],
            pairs[0, 4], incremental, tan_bb, 0, fb, tb)
        f_striker -= fy
    else:
        tan_bb[0, :] = 0.0
    for c in range(1, nb):  # bead c - 1 on bead c
        i = c - 1
        dx = pos[i, 0] - pos[c, 0]
        dy = pos[i, 1] - pos[c, 1]
        d = math.sqrt(dx * dx + dy * dy)
        ri = beads[i, BEAD_RADIUS]
        rj = beads[c, BEAD_RADIUS]
        delta = (ri + rj) - d
        if delta > 0.0:
            nx = dx / d
            ny = dy / d
            rvx = vel[i, 0] - vel[c, 0]
            rvy = vel[i, 1] - vel[c, 1]
            if ri == rj:  # R_i w_i + R_j w_j factored, as the kernel does
                spin = ri * (omg[i] + omg[c])
                half_spin = ri * (omg_h[i] + omg_h[c])
            else:
                spin = ri * omg[i] + rj * omg[c]
                half_spin = ri * omg_h[i] + rj * omg_h[c]
            _fn, fx, fy, ft = _contact(
                i, delta, -(rvx * nx + rvy * ny), nx, ny, rvx, rvy, spin,
                vel_h[i, 0] - vel_h[c, 0], vel_h[i, 1] - vel_h[c, 1], half_spin, dt, ri,
                pairs[c, 0], pairs[c, 1], pairs[c, 2], pairs[c, 3], pairs[c, 4],
                incremental, tan_bb, c, fb, tb)
            fb[c, 0] -= fx
            fb[c, 1] -= fy
            tb[c] -= rj * ft
        else:
            tan_bb[c, :] = 0.0
    i = nb - 1  # the last bead on the fixed sensor face: n = (0, 1)
    rn = beads[i, BEAD_RADIUS]
    delta = rn - pos[i, 1]
    f_sensor = 0.0
    if delta > 0.0:
        f_sensor, _fx, _fy, _ft = _contact(
            i, delta, -vel[i, 1], 0.0, 1.0, vel[i, 0], vel[i, 1], rn * omg[i], vel_h[i, 0],
            vel_h[i, 1], rn * omg_h[i], dt, rn, pairs[nb, 0], pairs[nb, 1], pairs[nb, 2],
            pairs[nb, 3], pairs[nb, 4], incremental, tan_bb, nb, fb, tb)
    else:
        tan_bb[nb, :] = 0.0
    ng = guide_elems.shape[0]
    rg = gp[0, GUIDE_RADIUS]
    tube_cos = gp[0, GUIDE_TUBE_COS]
    guide_lever = rg * tube_cos
    skip = skip and dt > 0.0
    if skip:  # as the kernel: twice a bound on any bead's and guide point's speed, times dt
        vmax = 0.0
        for i in range(nb):
            vmax = max(vmax, abs(vel[i, 0]) + abs(vel[i, 1]))
        vg = 0.0
        wg = 0.0
        for a in range(gv.shape[0] // 3):
            vg = max(vg, abs(gv[3 * a]) + abs(gv[3 * a + 1]))
            wg = max(wg, abs(gv[3 * a + 2]))
        vmax += vg + 0.3 * gp[0, GUIDE_LONGEST_ELEMENT] * wg
        travel[0] += 2.0 * vmax * dt
    for i in range(nb):  # every bead on every guide
        reach = (beads[i, BEAD_RADIUS] + rg) * tube_cos
        bead_lever = beads[i, BEAD_RADIUS] * tube_cos
        for g in range(ng):
            k = i * ng + g
            if skip and travel[0] < revisit[k]:
                continue
            e, xi = closest_point(bg_elem[i, g], bg_xi[k], guide_elems[g, 0],
                                  guide_elems[g, 1], pos[i, 0], pos[i, 1], u, True,
                                  elem_nodes, elem, q)
            bg_elem[i, g] = e
            bg_xi[k] = xi
            cx, cy = curve_position(e, xi, elem, q)
            dx = pos[i, 0] - cx
            dy = pos[i, 1] - cy
            d = math.sqrt(dx * dx + dy * dy)
            delta = reach - d
            if delta <= 0.0:
                tan_bg[k, :] = 0.0
                revisit[k] = travel[0] - delta
                continue
            revisit[k] = -1.0
            element_local_dofs(e, gv, elem_nodes, elem, qv)
            cvx, cvy, rate = curve_velocity(e, xi, elem, qv)
            element_local_dofs(e, gv_h, elem_nodes, elem, qv)
            hvx, hvy, hrate = curve_velocity(e, xi, elem, qv)
            nx = dx / d
            ny = dy / d
            rvx = vel[i, 0] - cvx
            rvy = vel[i, 1] - cvy
            _fn, fx, fy, ft = _contact(
                i, delta, -(rvx * nx + rvy * ny), nx, ny, rvx, rvy,
                bead_lever * omg[i] + guide_lever * rate, vel_h[i, 0] - hvx,
                vel_h[i, 1] - hvy, bead_lever * omg_h[i] + guide_lever * hrate, dt, bead_lever,
                gp[i, GUIDE_HERTZ], gp[i, GUIDE_TSUJI], gp[i, GUIDE_MINDLIN],
                gp[i, GUIDE_TANGENTIAL_DAMPING], gp[i, GUIDE_FRICTION], incremental, tan_bg, k,
                fb, tb)
            m = -guide_lever * ft if gp[i, GUIDE_FRICTION] > 0.0 else 0.0
            spread_point_load(e, xi, -fx, -fy, m, elem_nodes, elem, fg)
    internal_force(u, elem_nodes, elem, fg)
    return f_striker, f_sensor


@njit(cache=True)
def minimal_dem_fe(pos, vel, omg, st, u, gv, beads, pairs, gp, striker_mass, gravity,
                   incremental, elem_nodes, elem, guide_elems, minv, tan_bb, tan_bg, bg_elem,
                   bg_xi, dt, n_steps, every, out, skip, revisit, travel):
    """``n_steps`` velocity-Verlet steps of dt from the given state (advanced in place);
    the sensor force into ``out`` every ``every`` steps, from step 0; ``skip``: the
    kernel's skip of far-open bead-guide pairs (its state ``revisit``, ``travel``)."""
    nb = pos.shape[0]
    nd = u.shape[0]
    fb = np.zeros((nb, 2))
    tb = np.zeros(nb)
    fg = np.zeros(nd)
    q = np.zeros(6)
    qv = np.zeros(6)
    vp = np.zeros((nb, 2))
    wp = np.zeros(nb)
    gvp = np.zeros(nd)
    stp = np.zeros(2)
    half = 0.5 * dt
    inv_ms = 1.0 / striker_mass
    fs, out[0] = _forces(pos, vel, omg, st, u, gv, vel, omg, gv, 0.0, beads, pairs, gp,
                         striker_mass, gravity, incremental, elem_nodes, elem, guide_elems,
                         tan_bb, tan_bg, bg_elem, bg_xi, fb, tb, fg, q, qv, skip, revisit,
                         travel)
    for step in range(1, n_steps + 1):
        for i in range(nb):  # kick, drift, predict the end-of-step velocities
            ax = fb[i, 0] * beads[i, BEAD_INVERSE_MASS]
            ay = fb[i, 1] * beads[i, BEAD_INVERSE_MASS]
            al = tb[i] * beads[i, BEAD_INVERSE_INERTIA]
            vel[i, 0] += half * ax
            vel[i, 1] += half * ay
            omg[i] += half * al
            pos[i, 0] += dt * vel[i, 0]
            pos[i, 1] += dt * vel[i, 1]
            vp[i, 0] = vel[i, 0] + half * ax
            vp[i, 1] = vel[i, 1] + half * ay
            wp[i] = omg[i] + half * al
        sa = fs * inv_ms
        st[1] += half * sa
        st[0] += dt * st[1]
        stp[0] = st[0]
        stp[1] = st[1] + half * sa
        for a in range(nd):
            ga = minv[a] * fg[a]
            gv[a] += half * ga
            u[a] += dt * gv[a]
            gvp[a] = gv[a] + half * ga
        fs, f_sensor = _forces(pos, vp, wp, stp, u, gvp, vel, omg, gv, dt, beads, pairs, gp,
                               striker_mass, gravity, incremental, elem_nodes, elem,
                               guide_elems, tan_bb, tan_bg, bg_elem, bg_xi, fb, tb, fg, q, qv,
                               skip, revisit, travel)
        for i in range(nb):  # the second kick
            vel[i, 0] += half * (fb[i, 0] * beads[i, BEAD_INVERSE_MASS])
            vel[i, 1] += half * (fb[i, 1] * beads[i, BEAD_INVERSE_MASS])
            omg[i] += half * (tb[i] * beads[i, BEAD_INVERSE_INERTIA])
        st[1] += half * (fs * inv_ms)
        for a in range(nd):
            gv[a] += half * (minv[a] * fg[a])
        if step % every == 0:
            out[step // every] = f_sensor
    return out


def paper_start(mass: str = "113 g"):
    """(scene, dem setup, settled start state, dt) of the paper's curved chain at 40.5 mm,
    as benchmarks/bench_dem_step.py builds it."""
    scene = build_config(apply_overrides({"offsets": [0.0405]},
                                         [f"striker.masses=[{mass}]"])).scenes[0]
    s = dem.setup(scene, "dem-fe")
    start = dem.initial_state(s)
    settle.settle(scene, s, start)
    start.striker[:] = (start.pos[0, 1] + scene.beads.radius, -scene.striker.impact_velocity)
    return scene, s, start, dem.stable_dt(scene, s)


def run_minimal(model, start, dt: float, n: int, every: int, skip: bool = False):
    """(CPU time s, the sensor force every ``every`` steps, the end state) of ``n`` steps of
    the minimal loop from a copy of ``start`` (a Dem2dState), as a hand-written loop takes
    its arrays one by one."""
    x = copy.deepcopy(start)
    out = np.zeros(n // every + 1)
    b, g, search = model.bodies, model.guides, x.guide_search
    arrays = (x.pos, x.vel, x.spin, x.striker, x.guide_dof, x.guide_vel, b.beads,
              model.contacts.pairs, model.contacts.guide, b.striker_mass, b.gravity,
              bool(model.flags[FLAG_INCREMENTAL]), g.elem_nodes, g.elem, g.guide_elems,
              g.inverse_mass_diagonal, x.tan_pairs, x.tan_guides, x.guide_element,
              search[:-1, SEARCH_XI].copy(), dt, n, every, out, skip,
              search[:-1, SEARCH_REVISIT].copy(), search[-1:, SEARCH_TRAVEL].copy())
    t0 = time.process_time()
    minimal_dem_fe(*arrays)
    return time.process_time() - t0, out, x


def check_model(model) -> None:
    """The minimal loop holds only this scene's physics: refuse the rest."""
    f = model.flags
    g, b = model.guides, model.bodies
    if (not f[FLAG_BEAM] or not f[FLAG_FRICTION] or not f[FLAG_LUMPED] or f[FLAG_RAYLEIGH]
            or f[FLAG_VISCOELASTIC] or g.top_plate.shape[0] or g.top_slider.shape[0]
            or b.sensor_cap_mass > 0.0 or b.gravity_lateral != 0.0 or b.precompression != 0.0
            or g.damping.any()):
        raise ValueError("dem_fe_minimal: a scene with physics the minimal loop leaves out")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--every", type=int, default=100, help="steps between samples")
    args = parser.parse_args()
    scene, s, start, dt = paper_start()
    model = s.model
    check_model(model)
    n, every = args.steps, args.every

    def kernel() -> tuple[float, np.ndarray]:
        x = copy.deepcopy(start)
        out = dem2d_histories(n // every + 1, n // 1000 + 1, s.monitor, start.pos.shape[0] + 1)
        run = Dem2dVerletRun(dt, n, every, 1000, 1.0, 1e300)
        t0 = time.process_time()
        integrate_dem2d(model, x, run, out)
        return time.process_time() - t0, out.contact_force[:, -1]

    def minimal(skip: bool = False) -> tuple[float, np.ndarray]:
        return run_minimal(model, start, dt, n, every, skip)[:2]

    kernel(), minimal(), minimal(True)  # compile or load both
    ours = kernel()[1]
    peak = np.abs(ours).max()
    print(f"the paper's curved chain (40.5 mm, 113 g, settled), dem-fe, dt = {dt:.4g} s, "
          f"{n} steps, a sample every {every}; the sensor force of the minimal loop against "
          f"the kernel's, over its peak ({peak:.3f} N):")
    for skip in (False, True):
        diff = np.abs(ours - minimal(skip)[1]).max() / peak
        print(f"  {'with' if skip else 'without'} the skip of far-open pairs: {diff:.1e}")
        if not diff <= 1e-9:
            raise SystemExit("the minimal loop is not the kernel's equations: no timing")
    names = ("kernel", "minimal, every pair", "minimal, the kernel's skip")
    calls = (lambda: kernel()[0], lambda: minimal()[0], lambda: minimal(True)[0])
    times: list[list[float]] = [[], [], []]
    for p in range(args.rounds):  # the order rotates from round to round
        for j in np.roll(np.arange(3), p):
            times[j].append(calls[j]() / n * 1e9)
    load = " ".join(Path("/proc/loadavg").read_text().split()[:3])
    print(f"\nCPU time per step (ns), {args.rounds} rounds, the order rotating "
          f"(load average {load}):\n")
    print("| round | " + " | ".join(f"{m} (ns/step)" for m in names)
          + " | kernel / every pair | kernel / with the skip |")
    print("|---|---|---|---|---|---|")
    rows = list(zip(*times, strict=True))
    for p, (a, b, c) in enumerate(rows):
        print(f"| {p + 1} | {a:.0f} | {b:.0f} | {c:.0f} | {a / b:.3f} | {a / c:.3f} |")
    med = [statistics.median(t) for t in times]
    r1 = statistics.median(a / b for a, b, _ in rows)
    r2 = statistics.median(a / c for a, _, c in rows)
    print(f"| median | {med[0]:.0f} | {med[1]:.0f} | {med[2]:.0f} | **{r1:.3f}** | "
          f"**{r2:.3f}** |")


if __name__ == "__main__":
    main()
