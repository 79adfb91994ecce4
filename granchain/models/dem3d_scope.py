"""What the dem3d-fe level models, and what it refuses (docs/model.md section 15.11).

One list: the config refuses the rest at load (config._check_holder_3d, naming the key), and
models.dem3d_setup refuses it again before it builds anything. The normal laws it runs are
their twins' (contact_laws: the DEM3D kernel, and guide_kernels for the bead-tube role).
Imports no numba: the config asks it for every scene.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from granchain.scene import Scene


def refusals(scene: Scene) -> list[tuple[str, str, Any]]:
    """(key, what dem3d-fe expects, the value given) for every key of ``scene`` the 3-D
    holder does not model; empty: it models the scene."""
    g = scene.guides
    out: list[tuple[str, str, Any]] = []

    def refuse(bad: bool, key: str, expected: str, given: Any, why: str) -> None:
        if bad:
            out.append((key, f"{expected} on dem3d-fe ({why})", given))

    # per-bead radii (a tuple where they differ) run on every scene: a curved chain that
    # settles starts from the rigid beads' rest state (models.dem3d_setup._rest_start)
    four = "2 (the four tubes at the corners of a square with guides.tube_angle: 45 deg)"
    refuse(g.tubes_per_side == 1, "guides.tubes_per_side", four, g.tubes_per_side,
           "one tube a side in the bending plane holds no bead out of it: a bead moved along "
           "z only opens its contacts")
    # dem-fe's n tubes a side are n / 2 pairs at the one +-tube_angle, summed in the plane;
    # the 3-D holder places each tube, and no key gives a second pair its own angle
    refuse(g.tubes_per_side > 2, "guides.tubes_per_side", four, g.tubes_per_side,
           "the 3-D holder places each tube, and a side's third tube would lie in one at "
           "+-guides.tube_angle: no key gives a second pair its own angle")
    escape = between_tubes(scene)
    if escape is not None:
        refuse(True, *escape, "the four-tube holder does not hold it")
    return out


def between_tubes(scene: Scene) -> tuple[str, str, Any] | None:
    """(key, what is expected, the value given) where a bead passes between a side's two
    tubes at +-guides.tube_angle, out of the holder, on every level that has them (dem-fe's
    guide line stands for the pair; dem3d-fe places both); None: every bead is held.

    A bead is held while R + R_G exceeds d sin(theta), d = R_max + R_G + c / cos(theta) the
    tube axes' distance from the chain's centre line (c the in-plane clearance): a smaller
    bead of per-bead radii, or every bead where c reaches (R + R_G)(1 / sin(theta) - 1)
    cos(theta) (4.65 mm at 45 deg, 42.5 um at 80 deg on the paper's bead and tube)."""
    g = scene.guides
    if g.tubes_per_side < 2:
        return None
    sin = math.sin(g.tube_angle)
    lift = (scene.beads.largest_radius + g.radius + g.clearance / g.tube_cos) * sin
    if isinstance(scene.beads.radius, tuple):
        if min(scene.beads.radius) + g.radius > lift:
            return None
        return ("beads.radius", f"every bead's radius above d sin(theta) - R_G = "
                f"{(lift - g.radius) * 1e3:.4g} mm (narrower, a bead passes between a side's "
                "two tubes, out of the holder)", scene.beads.radius)
    reach = scene.beads.radius + g.radius
    if reach > lift:
        return None
    widest = reach * (1.0 - sin) / sin * g.tube_cos
    return ("guides.clearance", f"a clearance below (R + R_G)(1 / sin(theta) - 1) cos(theta) = "
            f"{widest * 1e3:.4g} mm at guides.tube_angle {math.degrees(g.tube_angle):.4g} deg "
            "(wider, every bead passes between a side's two tubes, out of the holder)",
            g.clearance)


def interference_limit(scene: Scene) -> float:
    """m: the deepest interference (-guides.clearance) accepted, solver.max_overlap_ratio of
    a bead's R_eq on one tube (past it the squeezed contacts leave Hertz's validity before
    the impact). The largest bead's: the tubes lie at its reach (geometry3d), so with
    per-bead radii a bead of radius R_i sinks R_max - R_i less, and its own bound
    ratio R_eq(R_i) is lower than the largest's by less than that (dR_eq / dR < 1: at most
    0.77 for beads of 2 to 20 mm on the paper's 6.35 mm tube), so the largest bead's is the
    binding one (and so for beads.out_of_plane's amplitude, config._check_holder_3d)."""
    from granchain.core.elliptic_hertz import equivalent_radius, sphere_on_tube_curvatures

    r_eq = equivalent_radius(*sphere_on_tube_curvatures(scene.beads.largest_radius,
                                                        scene.guides.radius))
    return scene.solver.max_overlap_ratio * r_eq
