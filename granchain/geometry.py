"""Chain shapes, guide centre lines and the initial placement (docs/model.md section 4).

Coordinates: x horizontal (the chain bows towards +x), y up, the sensor face at y = 0.
The chain's centre line is x(s) for the curve parameter s measured from the bottom bead's
centre (world y = R + s) to the top bead's centre (s = H):

* ``sine``:    x = Delta sin(pi s / H)
* ``arc``:     the circular arc through both end centres with sagitta Delta
* ``clamped``: x = (Delta / 2) (1 - cos(2 pi s / H))  (vertical ends)

Bead centres sit on the curve with consecutive centres exactly 2R apart (chord); H is
the root of "the N-th centre lands at s = H" (H = 2R(N-1) for a straight chain).

Guides (our choice, documented in docs/model.md): the offset curves of the chain's centre
line at distance R + R_G + clearance ((R + R_G) cos(theta) + clearance for tubes at +-theta
out of the bending plane, ``guide_reach``) on both sides, each spanning from the sensor face
plane (y = 0) to the plane of the top of the top bead (y = 2R + H, where the striker face
touches at t = 0), meshed with elements of equal arc length. Guide 0 is the left (-x)
guide, guide 1 the right (+x) one; nodes run from bottom to top.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, minimize

Curve = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # s -> (x, dx/ds)


def centre_line(shape: str, offset: float, height: float) -> Curve:
    """x(s) and x'(s) of the chain's centre line (valid a little beyond [0, H])."""
    d, h = offset, height
    if d == 0.0:
        return lambda s: (np.zeros_like(np.asarray(s, float)), np.zeros_like(np.asarray(s, float)))
    if shape == "sine":
        k = math.pi / h
        return lambda s: (d * np.sin(k * np.asarray(s)), d * k * np.cos(k * np.asarray(s)))
    if shape == "clamped":
        k = 2 * math.pi / h
        return lambda s: (0.5 * d * (1 - np.cos(k * np.asarray(s))),
                          0.5 * d * k * np.sin(k * np.asarray(s)))
    if shape == "arc":
        rho = (0.25 * h * h + d * d) / (2 * d)

        def arc(s):
            z = np.asarray(s, float) - 0.5 * h
            root = np.sqrt(np.maximum(rho * rho - z * z, 1e-30))
            return root - (rho - d), -z / root

        return arc
    raise ValueError(f"unknown chain shape {shape!r} (sine | arc | clamped)")


def max_curvature(shape: str, offset: float, height: float) -> float:
    """The centre line's largest curvature (1/m): where its offset curves (the guides, at
    R + R_G) would fold over themselves once it exceeds 1 / (R + R_G)."""
    d, h = offset, height
    if d == 0.0:
        return 0.0
    if shape == "sine":  # at mid-height, where the slope is 0
        return d * math.pi**2 / h**2
    if shape == "clamped":  # at the ends and at mid-height
        return 2 * d * math.pi**2 / h**2
    if shape == "arc":
        return 2 * d / (0.25 * h * h + d * d)
    raise ValueError(f"unknown chain shape {shape!r} (sine | arc | clamped)")


def fold_excess(shape: str, offset: float, count: int, radius: float, reach: float) -> float:
    """max curvature x ``reach`` - 1 of the chain's centre line: >= 0 where its offset curve
    at ``reach`` (the inner guide's axis) folds over itself."""
    h = chain_height(shape, offset, count, radius)
    return max_curvature(shape, offset, h) * reach - 1.0


SURELY_UNFOLDED_LENGTH = 100.0  # m: chains longer than this always get the march


def surely_unfolded(shape: str, offset: float, count: int, radius: Radii,
                    reach: float) -> bool:
    """Whether the centre line is sure not to fold at ``reach`` (``fold_excess`` < 0)
    without marching the beads: a sine or clamped line's slope is at most pi d / H, so the
    chords' sum L <= H sqrt(1 + (pi d / H)^2) gives H >= sqrt(L^2 - (pi d)^2), and the
    curvature, which falls with H, is at most its value there. False where that bound says
    nothing (an arc, whose end slopes it does not bound; a chain of more than
    SURELY_UNFOLDED_LENGTH, marched as before, whose march may fail)."""
    if shape not in ("sine", "clamped") or offset == 0.0 or count < 2:
        return False
    length = straight_height(count, radius)
    if not length <= SURELY_UNFOLDED_LENGTH or not length > math.pi * offset:
        return False
    lowest = math.sqrt(length * length - (math.pi * offset) ** 2)
    return max_curvature(shape, offset, lowest) * reach < 1.0


def folding_offset(shape: str, above: float, count: int, radius: float, reach: float) -> float:
    """The offset (below ``above``, where the guides fold) at which the centre line's largest
    curvature reaches 1 / ``reach``: the largest offset whose guides stay simple curves."""
    return brentq(lambda d: fold_excess(shape, d, count, radius, reach), 1e-9 * above, above,
                  xtol=1e-12 * above)


def guide_reach(radius: float, guide_radius: float, clearance: float,
                tube_cos: float = 1.0) -> float:
    """In-plane distance from the chain's centre line to the guide line (docs/model.md
    section 14): the tubes' axes sit (R + R_G) cos(theta) from it, plus the clearance."""
    if tube_cos == 1.0:
        return radius + guide_radius + clearance
    return (radius + guide_radius) * tube_cos + clearance


Radii = float | tuple[float, ...]  # one bead radius, or beads 1..N's from the striker end


def _spacing(count: int, radius: Radii) -> float | tuple[float, ...]:
    """The chords between consecutive centres from the bottom (bead N) up: 2R for equal
    beads (one float), else R_N + R_N-1, ..., R_2 + R_1."""
    if not isinstance(radius, tuple):
        return 2 * radius
    up = radius[::-1]
    return tuple(up[k] + up[k + 1] for k in range(count - 1))


def _bottom(radius: Radii) -> float:
    """The radius of the bead on the sensor face (bead N)."""
    return radius[-1] if isinstance(radius, tuple) else radius


def _largest(radius: Radii) -> float:
    return max(radius) if isinstance(radius, tuple) else radius


def _march(curve: Curve, count: int, spacing: float | tuple[float, ...]) -> np.ndarray:
    """Parameters s_k of ``count`` points on the curve with chord ``spacing`` (one, or each
    chord's from the first point), from s = 0."""
    chords = spacing if isinstance(spacing, tuple) else None
    length = math.fsum(chords) if chords is not None else spacing * count
    if float(np.max(np.abs(curve(np.linspace(0.0, length, 7))[1]))) == 0.0:  # straight
        if chords is None:
            return spacing * np.arange(count)
        return np.concatenate([[0.0], np.cumsum(chords)])
    s = [0.0]
    for k in range(count - 1):
        spacing_k = chords[k] if chords is not None else spacing
        s0 = s[-1]
        x0 = float(curve(s0)[0])

        def gap(t, s0=s0, x0=x0, spacing_k=spacing_k):
            return math.hypot(float(curve(t)[0]) - x0, t - s0) - spacing_k

        # the chord reaches `spacing` by t = s0 + spacing; the margin keeps f(b) > 0 where
        # s0 + spacing - s0 rounds below spacing (long, nearly straight chains), widened where
        # s0 is so much longer than this chord that 1e-9 of it is below s0's rounding (a
        # steep taper's short top chords on kilometres of chain below them)
        b = s0 + spacing_k * (1 + 1e-9)
        if gap(b) <= 0.0:
            b = s0 + spacing_k + 4 * math.ulp(s0)
        s.append(brentq(gap, s0 + 1e-12 * spacing_k, b, xtol=1e-15, rtol=1e-15))
    return np.array(s)


def straight_height(count: int, radius: Radii) -> float:
    """The height between end centres of the straight chain: its chords' sum."""
    spacing = _spacing(count, radius)
    return math.fsum(spacing) if isinstance(spacing, tuple) else 2 * radius * (count - 1)


def chain_height(shape: str, offset: float, count: int, radius: Radii) -> float:
    """H: the height between end centres so that consecutive centres are R_i + R_i+1 (2R)
    apart."""
    spacing = _spacing(count, radius)
    straight = straight_height(count, radius)
    if offset == 0.0 or count < 2:
        return straight

    def miss(h):
        return _march(centre_line(shape, offset, h), count, spacing)[-1] - h

    if miss(straight) >= 0.0:  # an offset too small to shorten the chain in floating point
        return straight
    lo = 0.95 * straight  # widen the bracket only as far as needed (an arc needs s < rho)
    while miss(lo) <= 0.0 and lo > 0.3 * straight:
        lo *= 0.95
    return brentq(miss, lo, straight, xtol=1e-14, rtol=1e-14)


@dataclass
class ChainGeometry:
    height: float  # H, between the end bead centres
    top: float  # y of the top of the top bead (striker face at t = 0)
    beads: np.ndarray  # (N, 2) centres, top bead first
    guides: list[tuple[np.ndarray, np.ndarray]]  # (nodes (n, 2), tangent angles) left, right
    monitor: int  # node index (within the right guide) nearest mid-height


def _offset_point(curve: Curve, s: float, dist: float, radius: float) -> tuple[float, float]:
    x, xp = curve(s)
    norm = math.hypot(float(xp), 1.0)
    return float(x) + dist / norm, radius + s - dist * float(xp) / norm


def _offset_points(curve: Curve, s: np.ndarray, dist: float, radius: float) -> np.ndarray:
    """(len(s), 2): ``_offset_point`` at each of ``s``, the floats it gives, with the curve
    evaluated on the whole array (numpy's sin and cos give an array's elements as they give
    each one alone) and math.hypot, which numpy's hypot does not match bit for bit, kept
    per point."""
    x, xp = curve(s)
    x = np.asarray(x, float)
    xp = np.asarray(xp, float)
    norm = np.array([math.hypot(v, 1.0) for v in xp.tolist()])
    return np.column_stack([x + dist / norm, radius + s - dist * xp / norm])


def build_geometry(shape: str, offset: float, count: int, radius: Radii, guide_radius: float,
                   clearance: float, elements: int, tube_cos: float = 1.0) -> ChainGeometry:
    """The placed chain (bead N's centre R_N above the sensor face, each next one R_i +
    R_i+1 further along the centre line) and its guides, whose lines lie at the largest
    bead's reach (a smaller bead has the difference as clearance)."""
    h = chain_height(shape, offset, count, radius)
    curve = centre_line(shape, offset, h)
    s = _march(curve, count, _spacing(count, radius))
    x = np.asarray(curve(s)[0], float)
    bottom = _bottom(radius)  # the curve's s = 0 at bead N's centre
    beads = np.column_stack([x, bottom + s])[::-1].copy()
    top = h + 2 * radius if not isinstance(radius, tuple) else h + radius[0] + radius[-1]
    guides = []
    monitor = 0
    for side in (-1.0, 1.0):
        span = guide_reach(_largest(radius), guide_radius, clearance, tube_cos)
        dist = side * span

        def world_y(t, dist=dist):
            return _offset_point(curve, t, dist, bottom)[1]

        reach = _largest(radius)
        s_lo = brentq(lambda t: world_y(t), -reach - 2 * span, h, xtol=1e-15)
        s_hi = brentq(lambda t: world_y(t) - top, 0.0, h + reach + 2 * span, xtol=1e-15)
        dense = np.linspace(s_lo, s_hi, 40 * elements + 1)
        pts = _offset_points(curve, dense, dist, bottom)
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        # equal arc length stations, refined on the exact offset curve
        stations = np.interp(np.linspace(0, arc[-1], elements + 1), arc, dense)
        nodes = _offset_points(curve, stations, dist, bottom)
        slope = np.asarray(curve(stations)[1], float)
        angles = np.arctan2(1.0, slope)
        guides.append((nodes, angles))
        if side > 0:
            monitor = int(np.argmin(np.abs(nodes[:, 1] - 0.5 * top)))
    return ChainGeometry(height=h, top=top, beads=beads, guides=guides, monitor=monitor)


def scene_geometry(scene) -> ChainGeometry:
    g = scene.guides
    return build_geometry(g.shape, scene.offset, scene.beads.count, scene.beads.radius,
                          g.radius, g.clearance, g.elements, g.tube_cos)



def _across(curve: Curve, bottom: float, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of ``points`` (m, 2) from the centre line along its normal (+x side
    positive, as ``_offset_point`` offsets) and that unit normal (m, 2): the closest point's
    parameter by Newton on (p - c(s)) . c'(s) = 0 from s = y - bottom."""
    x, y = points[:, 0], points[:, 1] - bottom
    s = y.copy()
    for _ in range(8):
        f, fp = (np.asarray(a, float) for a in curve(s))
        fpp = (np.asarray(curve(s + 1e-7)[1], float) - np.asarray(curve(s - 1e-7)[1], float)) / 2e-7
        g = (x - f) * fp + (y - s)
        dg = (x - f) * fpp - fp * fp - 1.0
        s = s - g / dg
    f, fp = (np.asarray(a, float) for a in curve(s))
    norm = np.hypot(fp, 1.0)
    normal = np.column_stack([1.0 / norm, -fp / norm])
    return (x - f) * normal[:, 0] + (y - s) * normal[:, 1], normal


# the rows of RestingChain: bead k's contact with bead k + 1, bead k on the sensor face's
# plane, bead k against the +x guide line, against the -x one, on the centre line (no
# clearance: the side is the force's sign)
REST_PAIR, REST_FACE, REST_PLUS, REST_MINUS, REST_CENTRED = range(5)


@dataclass
class RestingChain:
    """``resting_placement``: the rigid beads' rest state and its contacts."""

    centres: np.ndarray  # (N, 2), top bead first
    kind: np.ndarray  # (m,) REST_* of each constraint row
    bead: np.ndarray  # (m,) its bead (REST_PAIR: the upper of the two)
    force: np.ndarray  # (m,) its contact force, N (>= 0; signed for REST_CENTRED)
    jacobian: np.ndarray  # (m, 2N): d(gap of the row) / d(centres), gaps in m


def resting_placement(shape: str, offset: float, count: int, radius: Radii,
                      guide_radius: float, clearance: float, height: float,
                      weights: np.ndarray, tube_cos: float = 1.0,
                      gaps: np.ndarray | None = None,
                      lateral: np.ndarray | None = None) -> RestingChain:
    """The chain's rigid-contact rest state in its undeformed guides, centres (N, 2) top bead
    first: the least gravity potential sum w_i y_i (``weights``: each bead's, N) of rigid
    beads that neither overlap each other, the sensor face's plane nor the guide lines
    (SLSQP), with each contact's force (its Lagrange multiplier). The settle's
    first guess for a curved chain of unequal beads (models.settle): a bead with clearance
    placed on the centre line has no lateral stiffness until it touches a guide, and where
    it comes to rest (on the convex side, or across the channel near an end) is a global
    question that Newton on the stiff contacts cannot answer by small steps.

    The SLSQP start: each bead with clearance against the convex side's guide (a compressed
    chain bulges: -sign x'' where the bead sits), bead N on the face, each next one touching
    the one below.

    ``gaps``: each bead's in-plane distance from the centre line at which it touches a
    guide line (N, m), where the holder's own (the 3-D four-tube holder's, geometry3d's
    ``plane_gaps``, which is not this projection for a bead smaller than the largest);
    None: the bending-plane model's, the guide line at the largest bead's reach less each
    bead's own (``guide_reach`` with ``tube_cos``). ``lateral``: each bead's load across
    the chain towards -x (N; a tilted chain's m g sin of the tilt), its potential
    sum l_i x_i; None: none."""
    radii = np.array(radius if isinstance(radius, tuple) else (radius,) * count, float)
    curve = centre_line(shape, offset, height)
    if gaps is None:
        span = guide_reach(_largest(radius), guide_radius, clearance, tube_cos)
        gaps = span - np.array([guide_reach(r, guide_radius, 0.0, tube_cos) for r in radii])
    else:
        gaps = np.asarray(gaps, float)
    bottom = float(radii[-1])
    ds = 1e-6 * height

    def track(i: int, t: float) -> tuple[float, float]:
        at = min(max(t, 2.0 * ds), height - 2.0 * ds)  # an end of zero curvature: inside
        bend = float(curve(at + ds)[1]) - float(curve(at - ds)[1])
        side = -math.copysign(1.0, bend) if bend != 0.0 else 0.0
        return _offset_point(curve, t, side * float(gaps[i]), bottom)

    start = np.zeros((count, 2))
    t = brentq(lambda u: track(count - 1, u)[1] - bottom, -height, height, xtol=1e-15)
    start[-1] = track(count - 1, t)
    for i in range(count - 2, -1, -1):
        below, chord = start[i + 1], radii[i] + radii[i + 1]

        def miss(u, i=i, below=below, chord=chord):
            x, y = track(i, u)
            return math.hypot(x - below[0], y - below[1]) - chord

        t = brentq(miss, t, t + 2.0 * chord, xtol=1e-15)
        start[i] = track(i, t)
    scale = float(radii.max())  # unknowns in largest radii, the potential in chain weights
    across_load = np.zeros(count) if lateral is None else np.asarray(lateral, float)
    total = float(np.sum(weights)) + float(np.sum(np.abs(across_load)))
    w = np.asarray(weights, float) / total
    chords = radii[:-1] + radii[1:]
    pairs = np.arange(count - 1)

    tight = gaps <= 1e-12 * scale  # no clearance: on the centre line (one equality, since
    loose = ~tight  # two opposed inequalities are degenerate for SLSQP)
    b = np.arange(count)

    def cons(z):
        p = z.reshape(count, 2) * scale
        d = np.diff(p, axis=0)
        across, _ = _across(curve, bottom, p)
        return np.concatenate([(np.hypot(*d.T) - chords) / scale, (p[:, 1] - radii) / scale,
                               ((gaps - across) / scale)[loose],
                               ((gaps + across) / scale)[loose]])

    def jac(z):
        p = z.reshape(count, 2) * scale
        d = np.diff(p, axis=0)
        u = d / np.hypot(*d.T)[:, None]
        j = np.zeros((2 * count - 1, 2 * count))
        j[pairs, 2 * pairs + 2], j[pairs, 2 * pairs + 3] = u[:, 0], u[:, 1]
        j[pairs, 2 * pairs], j[pairs, 2 * pairs + 1] = -u[:, 0], -u[:, 1]
        j[count - 1 + b, 2 * b + 1] = 1.0  # every bead above the sensor face's plane
        return np.vstack([j, -_normal_rows(p)[loose], _normal_rows(p)[loose]])

    def _normal_rows(p):
        _, normal = _across(curve, bottom, p)
        rows = np.zeros((count, 2 * count))
        rows[b, 2 * b], rows[b, 2 * b + 1] = normal[:, 0], normal[:, 1]
        return rows

    def centred(z):
        return _across(curve, bottom, z.reshape(count, 2) * scale)[0][tight] / scale

    def centred_jac(z):
        return _normal_rows(z.reshape(count, 2) * scale)[tight]

    constraints = [{"type": "ineq", "fun": cons, "jac": jac}]
    if tight.any():  # (SLSQP orders the multipliers: equalities first)
        constraints.insert(0, {"type": "eq", "fun": centred, "jac": centred_jac})
    kind = np.concatenate([np.full(count - 1, REST_PAIR), np.full(count, REST_FACE),
                           np.full(loose.sum(), REST_PLUS), np.full(loose.sum(), REST_MINUS)])
    bead = np.concatenate([pairs, b, b[loose], b[loose]])
    kind = np.concatenate([np.full(tight.sum(), REST_CENTRED), kind])
    bead = np.concatenate([b[tight], bead])

    objective = np.zeros(2 * count)
    objective[1::2] = w
    objective[0::2] = across_load / total
    z0 = start.ravel() / scale
    got = minimize(lambda z: float(objective @ (z - z0)), z0, jac=lambda z: objective,
                   constraints=constraints, method="SLSQP",
                   options={"maxiter": 1000, "ftol": 1e-14})
    # SLSQP may end on a line-search failure at the optimum's rounding: kept when feasible
    # (to 1e-9 radii, far below the contacts' static overlaps) and lower, or where SLSQP
    # found the start itself the optimum (a KKT point: its multipliers are the forces; a
    # curved dimer's start, its small beads on the convex side, often is)
    if not (cons(got.x).min() > -1e-9 and np.abs(centred(got.x)).max(initial=0.0) < 1e-9
            and (float(objective @ (got.x - z0)) < 0.0 or got.success)):  # the start, its
        # forces unknown
        return RestingChain(start, kind[:0], bead[:0], np.zeros(0), np.zeros((0, 2 * count)))
    rows = [centred_jac(got.x)] if tight.any() else []
    jacobian = np.vstack([*rows, jac(got.x)])
    force = np.asarray(got.multipliers, float) * total
    return RestingChain(got.x.reshape(count, 2) * scale, kind, bead, force, jacobian)
