"""What the dem3d-fe level models, and what it refuses (docs/model.md section 15.11).

One list: the config refuses the rest at load (config._check_holder_3d, naming the key), and
models.dem3d_setup refuses it again before it builds anything. The normal laws it runs are
their twins' (contact_laws: the DEM3D kernel, and guide_kernels for the bead-tube role).
Imports no numba: the config asks it for every scene.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from granchain.scene import Scene

# what each refusal says is not built at this level yet
_NOT_YET = "dem3d-fe does not model it yet"


def refusals(scene: Scene) -> list[tuple[str, str, Any]]:
    """(key, what dem3d-fe expects, the value given) for every key of ``scene`` the 3-D
    holder does not model; empty: it models the scene."""
    g, b = scene.guides, scene.beads
    out: list[tuple[str, str, Any]] = []

    def refuse(bad: bool, key: str, expected: str, given: Any) -> None:
        if bad:
            out.append((key, f"{expected} on dem3d-fe ({_NOT_YET})", given))

    # per-bead radii are a tuple only where they differ (equal ones load as one value)
    refuse(isinstance(b.radius, tuple), "beads.radius", "one radius for every bead", b.radius)
    refuse(g.tubes_per_side != 2, "guides.tubes_per_side",
           "2 (the four tubes at the corners of a square with guides.tube_angle: 45 deg)",
           g.tubes_per_side)
    refuse(scene.free_end, "far_end", "wall", scene.far_end)
    return out


def interference_limit(scene: Scene) -> float:
    """m: the deepest interference (-guides.clearance) accepted, solver.max_overlap_ratio of
    a bead's R_eq on one tube (past it the squeezed contacts leave Hertz's validity before
    the impact)."""
    from granchain.core.elliptic_hertz import equivalent_radius, sphere_on_tube_curvatures

    r_eq = equivalent_radius(*sphere_on_tube_curvatures(scene.beads.largest_radius,
                                                        scene.guides.radius))
    return scene.solver.max_overlap_ratio * r_eq
