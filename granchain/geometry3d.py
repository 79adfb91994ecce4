"""The four-tube holder's reference geometry in 3-D (docs/model.md section 15.4; issue 26
item 1): the dem3d-fe level's holder (models.dem3d_setup builds it); dem-fe keeps
geometry.py's bending-plane guides.

Coordinates as geometry.py: x horizontal (the chain bows towards +x), y up, the sensor face
at y = 0, and z out of the bending plane. The chain's centre line is geometry.centre_line's
x(s), world y = R_N + s, z = 0, with the right-handed frame

    t = (x', 1, 0) / sqrt(1 + x'^2),   b = e_z,   n = b x t = (-1, x', 0) / sqrt(1 + x'^2)

(n is the in-plane normal towards -x: the Frenet normal where the bow turns back, kept
continuous through inflections). Each tube's axis is the offset curve of the centre line at
distance d = R + R_G + clearance (R the largest bead's radius, as geometry.py) along the
unit offset direction

    e = -side cos(theta) n + sign sin(theta) b      (side -1 left / +1 right, sign +-1)

so its projection into the bending plane is the in-plane offset curve at d cos(theta), at
z = sign d sin(theta). tubes_per_side 1 is theta = 0 (today's two guides, z = 0);
tubes_per_side 2 puts a side's tubes at +-theta (45 deg: the corners of a square of
half-diagonal d). The in-plane curves, their span (sensor face to the top bead's top) and
their equal-arc-length mesh are geometry.build_geometry's own (called with the in-plane
reach), so tubes_per_side 1 reproduces today's guides exactly. A negative clearance is an
interference: every tube sits |clearance| closer to every bead.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from granchain import geometry
from granchain.core.beam3d import Section, Tube, build_curved_tube, direction_cosines

Mode = int | Callable[[np.ndarray], np.ndarray]  # k (sin(k pi u)) or shape(u), u = s / H


@dataclass(frozen=True)
class TubeLine:
    """One tube's reference axis, meshed like geometry.py's guides (nodes bottom to top).

    ``references[i]`` is the unit offset direction e at node i (across the tangent): the
    reference vector of core.beam3d.direction_cosines, so a node's frame ``frames[i]`` has
    rows (t, e, t x e) and the section's y axis points from the chain to the tube.
    """

    side: int  # -1: the left (-x) side, geometry's guide 0; +1: the right side, guide 1
    sign: int  # +1 above the bending plane (z > 0), -1 below, 0 in it (tubes_per_side 1)
    nodes: np.ndarray  # (n, 3)
    tangents: np.ndarray  # (n, 3) unit, along the tube, upwards
    references: np.ndarray  # (n, 3) unit offset directions e
    frames: np.ndarray  # (n, 3, 3) rows t, e, t x e (direction_cosines(t, e))

    def element_frames(self) -> np.ndarray:
        """(n_el, 3, 3) each straight element's axes: x along its chord, y the offset
        direction e built on the chord (-side cos(theta) (b x chord) + sign sin(theta) b,
        across it exactly), so a node's frame differs from its elements' only by a rotation
        about b (the curve's turning), as section 4.2's 2-D nodal frames."""
        chord = np.diff(self.nodes, axis=0)
        e0 = self.references[0]
        # e's split into n and b parts is constant along the tube: read it off node 0
        normal0 = np.cross([0.0, 0.0, 1.0], self.tangents[0])
        across, out = float(e0 @ normal0), float(e0[2])
        out_of_plane = np.array([0.0, 0.0, out])
        frames = []
        for c in chord:
            unit = c / np.linalg.norm(c)
            frames.append(direction_cosines(
                unit, across * np.cross([0.0, 0.0, 1.0], unit) + out_of_plane))
        return np.array(frames)


@dataclass(frozen=True)
class Holder3D:
    shape: str
    offset: float  # Delta
    height: float  # H, between the end bead centres
    top: float  # y of the top of the top bead (the top plate's plane)
    bottom: float  # world y of the curve's s = 0 (bead N's centre: its radius)
    reach: float  # d = R + R_G + clearance, bead centre line to every tube axis
    plane_reach: float  # the tubes' in-plane offset, d cos(theta) (geometry.guide_reach)
    tube_angle: float  # theta (rad)
    bead_s: np.ndarray  # (N,) curve parameters of the bead centres, top bead first
    beads: np.ndarray  # (N, 3) centres, top bead first (z: the out-of-plane profile)
    tubes: list[TubeLine]  # left (+theta, -theta), then right (+theta, -theta)

    def curve(self) -> geometry.Curve:
        return geometry.centre_line(self.shape, self.offset, self.height)

    def centre(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points (m, 3) of the chain's centre line at curve parameters ``s`` and their
        frames (m, 3, 3), rows t, n, b."""
        s = np.atleast_1d(np.asarray(s, float))
        x, xp = self.curve()(s)
        x, xp = np.broadcast_to(x, s.shape), np.broadcast_to(xp, s.shape)
        norm = np.hypot(xp, 1.0)
        zero = np.zeros_like(s)
        points = np.column_stack([x, self.bottom + s, zero])
        t = np.column_stack([xp / norm, 1.0 / norm, zero])
        n = np.column_stack([-1.0 / norm, xp / norm, zero])
        b = np.column_stack([zero, zero, np.ones_like(s)])
        return points, np.stack([t, n, b], axis=1)

    def tube_point(self, k: int, s: float) -> np.ndarray:
        """The exact reference axis of tube ``k`` at curve parameter ``s`` (the offset of
        the centre line's point s), the curve its nodes lie on."""
        tube = self.tubes[k]
        x, y = geometry._offset_point(self.curve(), s, tube.side * self.plane_reach,
                                      self.bottom)
        return np.array([x, y, _height(tube.sign, self.reach, self.tube_angle)])


def _height(sign: int, reach: float, angle: float) -> float:
    """z of a tube's axis: sign d sin(theta) (exactly 0.0 in the plane)."""
    return 0.0 if sign == 0 else sign * reach * math.sin(angle)


def _check(radius: float, guide_radius: float, clearance: float, tubes_per_side: int,
           angle: float) -> None:
    """One-line refusals naming the key, what was expected and what was given."""
    if tubes_per_side not in (1, 2):
        raise ValueError("guides.tubes_per_side: expected 1 or 2 on the 3-D holder (two tubes "
                         f"in the bending plane, or four at +-tube_angle), got {tubes_per_side}")
    if tubes_per_side == 1 and angle != 0.0:
        raise ValueError("guides.tube_angle: expected 0 with guides.tubes_per_side: 1 (one "
                         f"tube per side lies in the bending plane), got "
                         f"{math.degrees(angle):g} deg")
    if tubes_per_side == 2 and not 0.0 < angle < 0.5 * math.pi:
        raise ValueError("guides.tube_angle: expected an angle in (0, 90) deg with "
                         "guides.tubes_per_side: 2 (tubes at +-tube_angle out of the bending "
                         f"plane), got {math.degrees(angle):g} deg")
    if radius + guide_radius + clearance <= 0.0:
        raise ValueError(f"guides.clearance: expected above -(R + R_G) = "
                         f"{-(radius + guide_radius) * 1e3:g} mm (else a tube's axis crosses "
                         f"the chain's centre line), got {clearance * 1e3:g} mm")


def out_of_plane_profile(s: np.ndarray, height: float, amplitude: float,
                         mode: Mode = 1) -> np.ndarray:
    """z of the bead centres at curve parameters ``s``: amplitude shape(s / H), shape
    sin(k pi u) for an int k (1: the half-sine, zero at both end beads) or a callable."""
    u = np.asarray(s, float) / height
    if isinstance(mode, int):
        if mode < 1:
            raise ValueError(f"beads.out_of_plane mode: expected a half-wave count k >= 1 "
                             f"(sin(k pi s / H)), got {mode}")
        shape = np.sin(mode * math.pi * u)
    else:
        shape = np.asarray(mode(u), float)
    if not math.isfinite(amplitude):
        raise ValueError(f"beads.out_of_plane amplitude: expected a finite length, got "
                         f"{amplitude}")
    return amplitude * shape


def build_holder(shape: str, offset: float, count: int, radius: geometry.Radii,
                 guide_radius: float, clearance: float, elements: int,
                 tubes_per_side: int = 1, tube_angle: float = 0.0,
                 out_of_plane_amplitude: float = 0.0, out_of_plane_mode: Mode = 1
                 ) -> Holder3D:
    """The placed chain (geometry.build_geometry's bead centres, z = the optional
    out-of-plane profile) and its 2 tubes_per_side tube axes, each of ``elements`` elements
    of equal arc length from the sensor face plane to the top bead's top."""
    largest = geometry._largest(radius)
    _check(largest, guide_radius, clearance, tubes_per_side, tube_angle)
    cos = math.cos(tube_angle) if tube_angle != 0.0 else 1.0
    reach = largest + guide_radius + clearance
    # guide_reach((R + R_G), c cos, cos) = (R + R_G + c) cos: the in-plane projection of d;
    # at theta = 0 the very call dem-fe's geometry makes
    plane_clearance = clearance * cos if cos != 1.0 else clearance
    plane_reach = geometry.guide_reach(largest, guide_radius, plane_clearance, cos)
    h = geometry.chain_height(shape, offset, count, radius)
    if offset != 0.0 and geometry.max_curvature(shape, offset, h) * plane_reach >= 1.0:
        raise ValueError(f"offset: expected one whose {shape} centre line turns no tighter "
                         f"than 1 / {plane_reach * 1e3:.3g} mm (the tubes' in-plane reach: "
                         f"the inner tubes would fold over themselves), got "
                         f"{offset * 1e3:g} mm")
    flat = geometry.build_geometry(shape, offset, count, radius, guide_radius,
                                   plane_clearance, elements, cos)
    bottom = geometry._bottom(radius)
    curve = geometry.centre_line(shape, offset, h)
    s = geometry._march(curve, count, geometry._spacing(count, radius))[::-1].copy()
    z = out_of_plane_profile(s, h, out_of_plane_amplitude, out_of_plane_mode)
    beads = np.column_stack([flat.beads, z if out_of_plane_amplitude != 0.0
                             else np.zeros(count)])
    signs = (0,) if tubes_per_side == 1 else (1, -1)
    tubes = []
    for side, (nodes2, angles) in zip((-1, 1), flat.guides, strict=True):
        t = np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
        n = np.column_stack([-t[:, 1], t[:, 0], np.zeros_like(angles)])  # b x t
        for sign in signs:
            e = -side * cos * n
            if sign:
                e[:, 2] = sign * math.sin(tube_angle)
            height = _height(sign, reach, tube_angle)
            nodes = np.column_stack([nodes2, np.full(len(nodes2), height)])
            frames = np.array([direction_cosines(ti, ei) for ti, ei in zip(t, e, strict=True)])
            tubes.append(TubeLine(side=side, sign=sign, nodes=nodes, tangents=t,
                                  references=e, frames=frames))
    return Holder3D(shape=shape, offset=offset, height=h, top=flat.top, bottom=bottom,
                    reach=reach, plane_reach=plane_reach, tube_angle=tube_angle, bead_s=s,
                    beads=beads, tubes=tubes)


def plane_gaps(holder: Holder3D, radius: geometry.Radii, count: int,
               guide_radius: float) -> np.ndarray:
    """(N,) m: how far each bead's centre moves in the bending plane, across the centre
    line, before it touches a side's tubes (both at once: they sit at +-d sin(theta) out of
    the plane, d cos(theta) from the centre line in it): a_i = d cos(theta) -
    sqrt((R_i + R_G)^2 - d^2 sin^2(theta)), the rigid beads' in-plane clearance of this
    holder (geometry.resting_placement's ``gaps``). Not the bending-plane projection's
    d cos(theta) - (R_i + R_G) cos(theta) but for the largest bead at zero clearance (a
    smaller bead sinks between the two tubes: first order in its radial gap,
    d - R_i - R_G, times sin^2(theta) / cos(theta)). Raises ValueError where a bead would
    pass between a side's two tubes (R_i + R_G <= d sin(theta))."""
    radii = np.array(radius if isinstance(radius, tuple) else (radius,) * count, float)
    out = _height(1, holder.reach, holder.tube_angle)  # d sin(theta), 0.0 in the plane
    small = radii + guide_radius <= out
    if small.any():
        i = int(np.flatnonzero(small)[0])
        raise ValueError(f"beads.radius: expected every bead wider than the gap between a "
                         f"side's two tubes (R + R_G above d sin(theta) = {out * 1e3:.4g} mm), "
                         f"got bead {i + 1} of {radii[i] * 1e3:.4g} mm")
    return holder.plane_reach - np.sqrt((radii + guide_radius) ** 2 - out * out)


def tube_from_line(line: TubeLine, youngs_modulus: float, poisson_ratio: float,
                   section: Section, density: float, lumped: bool = True,
                   bottom_fixed: tuple[str, ...] = (), top_fixed: tuple[str, ...] = ()
                   ) -> Tube:
    """One of geometry3d's holder tubes as a curved tube: its nodes, nodal frames and
    element axes (TubeLine.element_frames: the nodes' frames turned about the bending
    plane's normal onto the chords)."""
    return build_curved_tube(line.nodes, line.frames, youngs_modulus, poisson_ratio,
                             section, density, lumped=lumped,
                             element_axes=line.element_frames(), bottom_fixed=bottom_fixed,
                             top_fixed=top_fixed)
