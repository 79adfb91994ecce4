"""Resolved scenes: one fully specified run, in SI, plus the contact coefficients derived from it.

A Scene is immutable and hashable into a stable ``run_id``. Every model level
reads the coefficients below, so each contact law constant has one home.

Each field of a scene section that a user can set declares its config key here, once, with
``setting(kind, default, ...)``: its kind, default, check, choices and neutral value.
granchain.config derives its schema from these declarations and builds the sections from the
resolved config without per-key code; the run id leaves out every key at its neutral value
(``canonical``), so a key added at its neutral value changes no id.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import re
import typing
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from granchain.assembly import (
    LAW_HERTZ_A,
    Assembly,
    assemble,
    bead_bead_hertz,
    chain_path,
    yield_pressure,
)
from granchain.contact_laws import LAWS
from granchain.errors import Unresolvable
from granchain.geometry import build_geometry
from granchain.models import registry
from granchain.models.registry import INTEGRATORS, Level, needs
from granchain.roles import CONTACT_ROLES, RoleValues, of_role, role_value
from granchain.units import DIMENSIONS, to_si

# Bumped whenever a default numerical choice that no config key records changes (the
# dt: auto rule, a tolerance, a key's default), so a store never mixes runs of two numerics
# under one id.
NUMERICS_VERSION = 5  # 5: Verlet's steps after the force record up to solver.slow_dt_factor
# (5) x dt (4: a loading Mindlin spring steps with the midpoint stiffness, and its
# energy account books the work the beads felt (3: Verlet advances the tangential springs with
# the half-step velocity; 2: dem levels' dt: auto at 1/200 of the contact period, was 1/400)
# The form of the run id (``canonical``). 2: the resolved scene without the keys at their
# neutral value; 1: every field of the scene.
RUN_ID_VERSION = 2


# --- settings: the config keys, declared on the fields they set ------------------------------

Check = Callable[[Any], str | None]  # returns what was expected when the value fails


def positive(v: float) -> str | None:
    return None if v > 0 else "a positive value"


def nonnegative(v: float) -> str | None:
    return None if v >= 0 else "a value >= 0"


def poisson(v: float) -> str | None:
    return None if -1.0 < v < 0.5 else "a Poisson ratio in (-1, 0.5)"


def unit_interval(v: float) -> str | None:
    return None if 0.0 < v < 1.0 else "a fraction in (0, 1)"


def right_angle_fraction(v: float) -> str | None:
    return None if 0.0 <= v < 0.5 * math.pi else "an angle in [0, 90 deg)"


def incline(v: float) -> str | None:
    return None if 0.0 <= v <= 0.5 * math.pi * (1 + 1e-12) else "an angle in [0, 90 deg]"


def at_least(n: int, what: str) -> Check:
    return lambda v: None if v >= n else what


# contact.sphere_cylinder_lambda: lambda R is the radius of the sphere whose law on a flat
# stands for the bead on the outside of a tube (docs/model.md section 3). A convex tube is
# never flatter than a flat: lambda is 1 on a flat, 0.72 on a tube of the bead's radius,
# 0.38 of a tenth of it (core.elliptic_hertz.equivalent_radius); above 1 it describes no
# sphere on a tube.
def sphere_cylinder_factor(v: float) -> str | None:
    return None if 0.0 < v <= 1.0 else "a factor in (0, 1] (1: a flat guide)"


# solver.max_overlap_ratio: past delta / R_eff = 1 the contact radius sqrt(R_eff delta)
# reaches R_eff itself and the parabolic gap Hertz assumes is half the sphere's true one:
# the guard no longer guards anything (docs/validity.md section 1).
MAX_OVERLAP_RATIO_LIMIT = 1.0


def overlap_ratio(v: float) -> str | None:
    if 0.0 < v <= MAX_OVERLAP_RATIO_LIMIT:
        return None
    return (f"a fraction of the effective radius in (0, {MAX_OVERLAP_RATIO_LIMIT:g}] (at "
            f"{MAX_OVERLAP_RATIO_LIMIT:g} the contact radius reaches the effective radius: no "
            "Hertz contact is left; the default 0.05 keeps small strain)")


NAME_MAX_LENGTH = 100
_FILE_STEM = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")


def file_stem(v: str) -> str | None:
    """``name`` names the store (results/<name>.h5): a plain file stem, nothing that leaves
    results/ (../, an absolute path) nor a newline in a file name."""
    if len(v) <= NAME_MAX_LENGTH and _FILE_STEM.fullmatch(v):
        return None
    return (f"a plain file stem (letters, digits, '.', '_' and '-', not starting with '.', "
            f"at most {NAME_MAX_LENGTH} characters)")


class _Unset:
    def __repr__(self) -> str:
        return "<no neutral value>"


NO_NEUTRAL: Any = _Unset()  # a key always in the run id (a matrix axis, a material property)
_SAME_AS_DEFAULT: Any = _Unset()

DOFS = ("axial", "lateral", "rotation")


@dataclass(frozen=True)
class Field:
    """One config key: how it is read, checked and defaulted, and how the run id treats it."""

    kind: str  # a units.DIMENSIONS kind, or int | str | bool | choice | dofs | material |
    # prony (a list of [modulus, time] pairs) | frequency_band ([f_lo, f_hi]) | probes (a
    # list of wall | {contact: k} | {bead: k}, read into Probe) | lengths (a non-empty list
    # of lengths, read into a tuple of metres)
    default: Any = None  # the config's value when the key is not given (raw: SI, "auto")
    check: Check | None = None
    # a zero-argument function where the choices come from a registry, read when asked
    choices: tuple[str, ...] | Callable[[], tuple[str, ...]] = ()
    many: bool = False  # a list: expands the run matrix
    auto: bool = False  # the string "auto" is allowed (resolved to None)
    resolve: Callable[[Scene], Any] | None = None  # auto resolved at load; else by the models
    optional: bool = False  # null is allowed
    key: str = ""  # the dotted config key under the section, when not the field's name
    # The value that reproduces granchain as it was before the key existed, frozen when the
    # key is introduced (for the keys of run id version 2: their default then); a scene at
    # it leaves the key out of its run id. Without one, the key is always in the id: a matrix
    # key unless given (its value in one scene), a material (its name and properties), a key
    # without a default.
    neutral: Any = _SAME_AS_DEFAULT
    hashed: bool = True  # False: shapes a sweep, not the result of any one run
    # (low, high), quantities as strings with their unit ("1 g", "10 kg"): the range a
    # sensible value of the key lies in. A value outside it is accepted with a warning
    # (Scene.warnings), the likely slip being a bare number read in SI; None: no range.
    plausible: tuple[str, str] | None = None
    # contact roles the key may be given per (a mapping role -> value, CONTACT_ROLES); the
    # field then holds one float when every role has the same value, else a RoleValues
    roles: tuple[str, ...] = ()
    # a per-bead key (docs/config.md): one value, a list of beads.count values (beads 1..N
    # from the striker end) or a pattern {repeat: [...]} / {taper: q, first: R}; the field
    # holds one value when every bead's agrees (so it shares the scalar's run id), else a
    # tuple of every bead's
    per_bead: bool = False

    def __post_init__(self) -> None:
        if self.neutral is _SAME_AS_DEFAULT:
            none = self.many or self.kind == "material" or (
                self.default is None and not self.optional)
            object.__setattr__(self, "neutral", NO_NEUTRAL if none else self.default)

    def resolved_neutral(self, scene: Scene) -> Any:
        """The neutral value as ``scene`` would hold it: SI, and ``auto`` resolved where the
        config resolves it (None where the models do, as for solver.dt)."""
        value = self.neutral
        if self.auto and value == "auto":
            if self.resolve is None:
                return None
            try:
                return self.resolve(scene)
            except Unresolvable:
                return NO_NEUTRAL
        if self.kind in DIMENSIONS and isinstance(value, (int, float, str)):
            return to_si(value, self.kind)
        return value


def setting(kind: str, default: Any = None, **options: Any) -> Any:
    """A scene field that a config key sets (``options``: the rest of ``Field``)."""
    return dataclasses.field(metadata={"setting": Field(kind, default, **options)})


def unhashed(default: Any) -> Any:
    """A scene field that is not a config key and stays out of the run id."""
    return dataclasses.field(default=default, metadata={"hashed": False})


def neutral_at(default: Any) -> Any:
    """A scene field that is not a config key and enters the run id unless at ``default``."""
    return dataclasses.field(default=default, metadata={"neutral": default})


def _model_choices() -> tuple[str, ...]:
    return ("auto", *registry.LEVELS)


def _integrator_choices() -> tuple[str, ...]:
    return tuple(INTEGRATORS)


def free_fall_speed(scene: Scene) -> float:
    """``striker.impact_velocity: auto``: sqrt(2 g h)."""
    if scene.gravity_along <= 0:
        raise Unresolvable("a speed (auto = sqrt(2 g h) needs gravity > 0 along the chain)")
    return math.sqrt(2 * scene.gravity_along * scene.striker.drop_height)


def _cos_sin(angle: float) -> tuple[float, float]:
    """(cos, sin) of an angle in [0, 90 deg], exact at both ends (90 deg read from a config
    is pi/2 to rounding, whose cosine is 6e-17, not 0)."""
    if angle == 0.0:
        return 1.0, 0.0
    if abs(angle - 0.5 * math.pi) <= 1e-12:
        return 0.0, 1.0
    return math.cos(angle), math.sin(angle)


def auto_guide_elements(bead_count: int) -> int:
    """``guides.elements: auto``: 3 (N - 1), at least 4: three elements per bead diameter of
    chain height (H = 2 R (N - 1)), so the mesh follows the chain (60 for the paper's 21).

    At 60 elements per guide Ψ̄ and ∫F dt of the paper's heaviest striker are within 4e-4
    of a 4x finer mesh (40 elements: 1.7e-3, over the 0.1 % target; docs/accuracy.md); a
    fixed count on a 2,000-bead chain would give metre-long elements.
    """
    return max(4, 3 * (bead_count - 1))


TOP_SLIDE_STIFFNESS_FACTOR = 100.0  # guides.top_slide_stiffness: auto, of the axial stiffness


def auto_slide_stiffness(scene: Any) -> float:
    """``guides.top_slide_stiffness: auto``: TOP_SLIDE_STIFFNESS_FACTOR times the axial
    stiffness n E A / L of a straight guide as long as the chain (L = 2 R N): the stuck
    slider is then a fixed end to 1 %."""
    g = scene.guides
    length = scene.beads.stack_length
    return (TOP_SLIDE_STIFFNESS_FACTOR * g.tubes_per_side * g.material.youngs_modulus * g.area
            / length)


PAPER_STRIKER_MASSES_G = (14.1, 21.2, 28.2, 35.3, 42.3, 49.4, 56.5, 113, 226, 339, 452, 565, 678)


# --- scene sections --------------------------------------------------------------------------


@dataclass(frozen=True)
class Material:
    name: str  # its key under ``materials``
    youngs_modulus: float = setting("pressure", check=positive,
                                    plausible=("100 kPa", "1.5 TPa"))  # Pa
    poisson_ratio: float = setting("dimensionless", check=poisson)
    density: float = setting("density", check=positive,
                             plausible=("100 kg/m^3", "25000 kg/m^3"))  # kg/m^3

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    # Pa, for the yield warnings only (docs/validity.md); null: unknown, no warning
    yield_strength: float | None = setting("pressure", None, check=positive, optional=True,
                                           hashed=False)
    # viscoelasticity (docs/model.md section 14; granchain.viscoelastic): Maxwell arms
    # [[E_k, tau_k], ...] (then youngs_modulus is the relaxed modulus E_inf), or a constant
    # loss factor over loss_band fitted to arms (then youngs_modulus is the storage modulus at
    # reference_frequency); neither: elastic, exactly as before these keys
    prony: tuple[tuple[float, float], ...] | None = setting("prony", None, optional=True)
    loss_factor: float | None = setting("dimensionless", None, check=positive, optional=True)
    loss_band: tuple[float, float] | None = setting("frequency_band", None, optional=True)
    reference_frequency: float = setting("frequency", 10.0, check=positive,
                                         plausible=("1 mHz", "1 MHz"))  # Hz

    @property
    def viscoelastic(self) -> bool:
        return bool(self.prony) or self.loss_factor is not None


@dataclass(frozen=True)
class BeadsOutOfPlane:
    """The bead centres' initial displacement out of the bending plane, ``amplitude`` x
    sin(mode pi s / H) along the chain (geometry3d.out_of_plane_profile), added to the
    settled chain at t = 0 (dem3d-fe only; docs/model.md section 15.11); off at 0."""

    amplitude: float = setting("length", 0.0, plausible=("-1 mm", "1 mm"))  # m
    mode: int = setting("int", 1, check=at_least(1, "at least 1 half-wave along the chain"))

    @property
    def on(self) -> bool:
        return self.amplitude != 0.0


@dataclass(frozen=True)
class Beads:
    count: int = setting("int", 21, check=at_least(1, "at least 1 bead"))
    # each: one value, or a tuple of beads 1..N's (per_bead; granchain.assembly reads them)
    radius: float | tuple[float, ...] = setting("length", 9.53e-3, check=positive,
                                                plausible=("0.1 mm", "10 cm"),
                                                per_bead=True)  # m
    mass: float | tuple[float, ...] = setting("mass", 28.2e-3, check=positive,
                                              plausible=("10 mg", "10 kg"), per_bead=True)  # kg
    material: Material | tuple[Material, ...] = setting("material", "steel_440c",
                                                        per_bead=True)
    out_of_plane: BeadsOutOfPlane

    @property
    def uniform(self) -> bool:
        """One radius, mass and material for every bead (the paper's chain)."""
        return not any(isinstance(v, tuple) for v in (self.radius, self.mass, self.material))

    @property
    def largest_radius(self) -> float:
        """m: the largest bead's (the guides' lines lie at its reach)."""
        return max(self.radius) if isinstance(self.radius, tuple) else self.radius

    @property
    def materials(self) -> tuple[Material, ...]:
        """The beads' distinct materials, in bead order."""
        m = self.material
        return tuple(dict.fromkeys(m)) if isinstance(m, tuple) else (m,)

    @property
    def stack_length(self) -> float:
        """m: the beads stacked touching, 2 R N (2 sum R_i)."""
        r = self.radius
        return 2.0 * math.fsum(r) if isinstance(r, tuple) else 2.0 * r * self.count

    @property
    def shape(self) -> BeadShape:
        return BeadShape(self.count, self.radius)


@dataclass(frozen=True)
class BeadShape:
    """What the guides' build (models.dem._guides: the chain's geometry, the frame, a top
    slider's stiffness) reads of the beads: their count and radii, not their masses or
    materials, so that a study's row changing only those shares the build
    (sweep.cache_group). Anything else of the beads read there fails loudly."""

    count: int
    radius: float | tuple[float, ...]
    largest_radius = Beads.largest_radius
    stack_length = Beads.stack_length


OUT_OF_PLANE = ("fixed", "free")  # guides.out_of_plane
STRIKER_SHAPES = ("flat", "sphere")  # striker.shape
FAR_ENDS = ("wall", "free")  # far_end: the sensor face below the last bead, or nothing


@dataclass(frozen=True)
class Striker:
    mass: float = setting("mass", [m * 1e-3 for m in PAPER_STRIKER_MASSES_G], check=positive,
                          many=True, key="masses", plausible=("1 g", "10 kg"))  # kg
    diameter: float = setting("length", 19.1e-3, check=positive,
                              plausible=("1 mm", "20 cm"))  # m
    drop_height: float = setting("length", 1e-2, check=positive,
                                 plausible=("0.1 mm", "10 m"))  # m
    impact_velocity: float = setting("speed", "auto", check=positive, auto=True,
                                     resolve=free_fall_speed,
                                     plausible=("1 mm/s", "100 m/s"))  # m/s
    material: Material = setting("material", "steel_440c")
    # N: a steady force held on bead 1 along the chain towards the far end through the whole
    # run (docs/model.md section 23); 0: none
    precompression: float = setting("force", 0.0, check=nonnegative,
                                    plausible=("0 N", "10 kN"))
    # flat: the cylinder's flat face on bead 1; sphere: a ball of striker.radius (its mass
    # stays striker.masses), a two-sphere Hertz contact (docs/model.md, "The spherical
    # striker")
    shape: str = setting("choice", "flat", choices=STRIKER_SHAPES)
    radius: float | None = setting("length", None, check=positive, optional=True,
                                   plausible=("0.5 mm", "10 cm"))  # m; sphere only

    @property
    def contact_radius(self) -> float:
        """m, the striker's radius of curvature at bead 1: inf for the flat face."""
        return float(self.radius) if self.shape == "sphere" else math.inf

    @property
    def length(self) -> float:
        """Length of the steel cylinder of this mass (docs/model.md section 1)."""
        return self.mass / (self.material.density * math.pi * (0.5 * self.diameter) ** 2)


@dataclass(frozen=True)
class TopPlate:
    """The rigid plate both guides' top ends are clamped to (dem3d-fe: the four tubes'),
    held by the linkage's springs (docs/model.md sections 16.1 and 15.13); off while
    ``mass`` is null."""

    mass: float | None = setting("mass", None, check=positive, optional=True,
                                 plausible=("1 g", "100 kg"))  # kg
    # kg m^2, about the out-of-plane axis through the midpoint of the guides' top ends
    inertia: float | None = setting("moment_of_inertia", None, check=positive, optional=True,
                                    plausible=("1e-7 kg*m^2", "10 kg*m^2"))
    lateral_stiffness: float = setting("stiffness", 0.0, check=nonnegative,
                                       plausible=("0 N/m", "1e10 N/m"))  # N/m
    rotational_stiffness: float = setting("rotational_stiffness", 0.0, check=nonnegative,
                                          plausible=("0 N*m", "1e9 N*m"))  # N m / rad
    # dem3d-fe only (docs/model.md section 15.13): the plate's inertia about the global x
    # (tilt) and y (twist, the chain axis) axes through its centre, null: .inertia's; the
    # springs on its out-of-plane translation z, its tilt and its twist
    tilt_inertia: float | None = setting("moment_of_inertia", None, check=positive,
                                         optional=True, plausible=("1e-7 kg*m^2", "10 kg*m^2"))
    twist_inertia: float | None = setting("moment_of_inertia", None, check=positive,
                                          optional=True, plausible=("1e-7 kg*m^2", "10 kg*m^2"))
    out_of_plane_stiffness: float = setting("stiffness", 0.0, check=nonnegative,
                                            plausible=("0 N/m", "1e10 N/m"))  # N/m
    tilt_stiffness: float = setting("rotational_stiffness", 0.0, check=nonnegative,
                                    plausible=("0 N*m", "1e9 N*m"))  # N m / rad
    twist_stiffness: float = setting("rotational_stiffness", 0.0, check=nonnegative,
                                     plausible=("0 N*m", "1e9 N*m"))  # N m / rad

    @property
    def on(self) -> bool:
        return self.mass is not None


@dataclass(frozen=True)
class Ties:
    """Ties between the two tubes of each side (spacers or sleeves; dem3d-fe with
    guides.out_of_plane: free only; docs/model.md section 15.15): ``count`` ties per side at
    the tube nodes nearest the heights j / (count + 1) of the tube, j = 1..count, or one at
    the node nearest each of ``positions`` (m along the tube from its bottom end), each a
    linear 3-D spring of ``stiffness`` on the two nodes' relative translation; off at 0
    without positions."""

    count: int = setting("int", 0, check=at_least(0, "at least 0 (0: no ties)"))
    stiffness: float | None = setting("stiffness", None, check=positive, optional=True,
                                      plausible=("1 N/m", "1e12 N/m"))  # N/m, per tie
    # m along each tube from its bottom end (null: count's equal spacing)
    positions: tuple[float, ...] | None = setting("lengths", None, optional=True)

    @property
    def per_side(self) -> int:
        """The ties on each side: len(positions) where given, else count."""
        return len(self.positions) if self.positions is not None else self.count

    @property
    def on(self) -> bool:
        return self.per_side > 0


@dataclass(frozen=True)
class Guides:
    material: Material = setting("material", "ptfe")
    # m, outer radius of the tube
    radius: float = setting("length", 6.35e-3, check=positive, plausible=("0.1 mm", "10 cm"))
    # m, tube wall thickness; 0 = solid circular section
    wall: float = setting("length", 0.0, check=nonnegative, plausible=("0 m", "5 cm"))
    elements: int = setting("int", "auto", check=at_least(2, "at least 2"), auto=True,
                            resolve=lambda scene: auto_guide_elements(scene.beads.count))
    shape: str = setting("choice", "sine", choices=("sine", "arc", "clamped"))
    # m, radial gap between bead and guide at rest; negative (dem3d-fe only): an interference
    # that squeezes every bead between the tubes
    clearance: float = setting("length", 0.0, plausible=("-1 mm", "1 cm"))
    rigid: bool = setting("bool", False)
    mass_matrix: str = setting("choice", "lumped", choices=("lumped", "consistent"))
    # 1/s, mass-proportional damping
    rayleigh_alpha: float = setting("frequency", 0.0, check=nonnegative,
                                    plausible=("0 Hz", "100 kHz"))
    # s, stiffness-proportional damping
    rayleigh_beta: float = setting("time", 0.0, check=nonnegative, plausible=("0 s", "1 ms"))
    bottom_fixed: tuple[str, ...] = setting("dofs", DOFS)  # a subset of DOFS
    top_fixed: tuple[str, ...] = setting("dofs", ("lateral",))
    # the holder (docs/model.md section 15): tubes on each side of the bending plane, at
    # +-tube_angle (rad; "45 deg") between each tube's contact normal and the plane
    tubes_per_side: int = setting("int", 1, check=at_least(1, "at least 1 tube"))
    tube_angle: float = setting("dimensionless", 0.0, check=right_angle_fraction)
    top_plate: TopPlate
    # the tubes out of the bending plane (docs/model.md section 15.11): fixed, the
    # bending-plane model (on dem3d-fe every tube node held in its plane); free, each tube a
    # 3-D beam and the beads free to leave the plane (dem3d-fe)
    out_of_plane: str = setting("choice", "fixed", choices=OUT_OF_PLANE)
    # N: a Coulomb slider along the guide axis at each guide's top end (at the plate's
    # vertical DOF with a top plate) holds below this force and slides above it; null: off
    top_slide_force: float | None = setting("force", None, check=positive, optional=True,
                                            plausible=("1 mN", "10 kN"))
    # N/m: its stick spring, in series; None = auto (resolved by the model:
    # auto_slide_stiffness, TOP_SLIDE_STIFFNESS_FACTOR x the guide's axial stiffness)
    top_slide_stiffness: float | None = setting("stiffness", "auto", check=positive, auto=True,
                                                plausible=("1 N/m", "1e12 N/m"))
    # ties between a side's two tubes (dem3d-fe, free tubes; docs/model.md section 15.15)
    ties: Ties

    @property
    def tube_cos(self) -> float:
        """cos of the tube angle: 1 for the paper's one tube per side in the plane."""
        return math.cos(self.tube_angle) if self.tube_angle != 0.0 else 1.0

    @property
    def area(self) -> float:
        r_in = self.radius - self.wall if self.wall > 0 else 0.0
        return math.pi * (self.radius**2 - r_in**2)

    @property
    def second_moment(self) -> float:
        r_in = self.radius - self.wall if self.wall > 0 else 0.0
        return 0.25 * math.pi * (self.radius**4 - r_in**4)


# The roles of contact.friction, contact.alpha_n and contact.alpha_t_ratio: steel_steel for
# the bead-bead, striker and sensor contacts, steel_guide for the bead-guide contacts.
def unit_fraction(v: float) -> str | None:
    return None if 0.0 < v <= 1.0 else "a coefficient of restitution in (0, 1]"


@dataclass(frozen=True)
class Contact:
    # a number, or a map of CONTACT_ROLES (docs/model.md section 2.5)
    # e depends on alpha_n alone (docs/model.md section 2.5): 0.986 at 0.01, 0.6 at 0.4, 0.33
    # at 1 (lossier than steel or PTFE contacts), 0.01 at 10: any value >= 0 is a contact,
    # past 1 an unusual one (a warning)
    alpha_n: float | RoleValues = setting("dimensionless", 0.01, check=nonnegative,
                                          roles=CONTACT_ROLES, plausible=("0", "1"))
    # the tangential dashpot is capped with the spring at mu f_n (section 2.3), so any ratio
    # stays bounded; past 100 (ten times the paper's) an unusual one
    alpha_t_ratio: float | RoleValues = setting("dimensionless", 10.0, check=nonnegative,
                                                roles=CONTACT_ROLES, plausible=("0", "100"))
    # Coulomb coefficients: dry steel on steel 0.1-0.8, PTFE on steel 0.04-0.2; a larger mu
    # is a contact that seldom slides (a limit, not an error): a warning past 1
    mu_steel_steel: float = setting("dimensionless", 0.099, check=nonnegative,
                                    key="friction.steel_steel", plausible=("0", "1"))
    mu_steel_guide: float = setting("dimensionless", 0.04, check=nonnegative,
                                    key="friction.steel_guide", plausible=("0", "1"))
    # one value from the config; a tuple of one per bead only as a level builds it (dem3d-fe's
    # one-tube law, models.dem3d_setup.tube_lambda; read per bead by assembly.sphere_lambda).
    # Below 0.2 (a tube a hundredth of the bead's radius): a warning
    sphere_cylinder_lambda: float | tuple[float, ...] = setting(
        "dimensionless", 0.656, check=sphere_cylinder_factor, plausible=("0.2", "1"))
    # total (paper: K(delta_n) * total delta_t) | incremental
    tangential: str = setting("choice", "incremental", choices=("incremental", "total"))
    # the normal law of each role (contact_laws.LAWS; docs/model.md section 2.7)
    normal_law: str | RoleValues = setting("choice", "hertz", choices=tuple(LAWS),
                                           roles=CONTACT_ROLES)
    # Thornton's limiting contact pressure p_y (Pa); auto (None): C(nu) Y of the softer
    # material (``yield_pressure``). In the run id only for a Thornton role (``canonical``).
    yield_pressure: float | None | RoleValues = setting(
        "pressure", "auto", check=positive, auto=True, roles=CONTACT_ROLES,
        plausible=("1 MPa", "30 GPa"))
    # the coefficient of restitution instead of alpha_n (docs/model.md section 2.9): config
    # load converts it into alpha_n (config.convert_restitution), which the run id holds
    restitution: float | None | RoleValues = setting("dimensionless", None, check=unit_fraction,
                                                     optional=True, roles=CONTACT_ROLES,
                                                     hashed=False)

    def law(self, role: str) -> str:
        """The normal law of the contacts of ``role`` (a contact_laws.LAWS name)."""
        return str(role_value(self.normal_law, role))

    @property
    def laws_used(self) -> frozenset[str]:
        return frozenset(self.law(role) for role in CONTACT_ROLES)

    @property
    def alpha_t(self) -> float:
        """alpha_t of the steel_steel contacts (``damping`` gives each role's)."""
        return self.damping("steel_steel")[1]

    def damping(self, role: str) -> tuple[float, float]:
        """(alpha_n, alpha_t = alpha_t_ratio alpha_n) of the contacts of ``role``."""
        alpha_n = of_role(self.alpha_n, role)
        return alpha_n, of_role(self.alpha_t_ratio, role) * alpha_n


@dataclass(frozen=True)
class Solver:
    model: str = setting("choice", "auto", choices=_model_choices)  # auto | a registered level
    integrator: str = setting("choice", "verlet", choices=_integrator_choices)
    dt: float | None = setting("time", "auto", check=positive, auto=True,
                               plausible=("1 fs", "100 us"))  # s; None = auto
    # fraction of the stiffest contact's time scale used by dt: auto
    # (past Verlet's stability limit: refused, config._check_stable_step; past 30, above
    # converge's coarsest rung, 24: a warning)
    dt_safety: float = setting("dimensionless", 1.0, check=positive, plausible=("0.01", "30"))
    # Verlet on the dem levels: the step after the force record (the guides' slow phase) as a
    # multiple of dt, rounded down to a divisor of the slow-sample stride and held inside the
    # contacts' and the guides' limits (models.dem_plan.slow_multiple); 1: one step throughout
    # contacts' and the guides' limits cap it, so a large factor only asks for those limits:
    # past 100 (twice the paper's slow-sample stride, 50) a warning, likely a slip
    slow_dt_factor: int = setting("int", 5, check=at_least(1, "at least 1"),
                                  plausible=("1", "100"))
    t_end: float | None = setting("time", "auto", check=positive, auto=True,
                                  plausible=("10 us", "10 s"))  # s; None = auto
    # Hz; at least 20 samples across the shortest contact (config.minimum_sample_rate)
    sample_rate: float = setting("frequency", 1e6, check=positive,
                                 plausible=("10 kHz", "100 MHz"))
    settle: bool = setting("bool", True)
    rtol: float = setting("dimensionless", 1e-8, check=unit_interval)  # relative: below 1
    atol: float = setting("dimensionless", 1e-12, check=positive)
    # stability guard: allowed energy growth, fraction of the input
    energy_tolerance: float = setting("dimensionless", 0.05, check=positive)
    max_wall_time: float | None = setting("time", None, check=positive, optional=True,
                                          plausible=("10 ms", "30 day"))  # s
    # Hz: guide deflection and energies (dem2d, dem-fe)
    slow_sample_rate: float = setting("frequency", 20e3, check=positive,
                                      plausible=("10 Hz", "100 MHz"))
    # Hz: the state histories (bead positions, velocities, spins, every contact's forces,
    # dem-fe's guide displacements; docs/store.md), on t_state at every k-th force sample,
    # k = round(sample_rate / state_sample_rate); null: off (none stored)
    state_sample_rate: float | None = setting("frequency", None, check=positive, optional=True,
                                              plausible=("10 Hz", "100 MHz"))
    # dem-fe, t_end auto: first-bending periods covered (0: forces)
    guide_periods: float = setting("dimensionless", 1.0, check=nonnegative)
    # on: an explicit dt larger than the output interval or past the contact's Verlet
    # limit is refused (YAML reads on / off as true / false). A check at load, not physics:
    # out of the run id, so turning it off re-runs nothing.
    dt_check: bool = setting("bool", True, hashed=False)
    # B: the sweep's estimated history size (config.run_plan) is refused above it; a
    # guard, like max_steps, so raising it re-runs nothing
    max_output_size: float = setting("information", "1 GB", check=positive, hashed=False)
    # a run needing more steps is refused at config load (estimate) and by the model (exact)
    max_steps: int = setting("int", 500_000_000, check=at_least(1, "at least 1"), hashed=False)
    # a run whose largest contact overlap passes this fraction of the contact's effective
    # radius fails (docs/validity.md); unhashed: it decides a run's status, not its histories
    # Past 0.2 the parabolic gap is 5 % off at the contact's edge, (a/R)^2 / 4: runs outside
    # small strain could be stored as ok (a warning); past 1 refused (overlap_ratio)
    max_overlap_ratio: float = setting("dimensionless", 0.05, check=overlap_ratio, hashed=False,
                                       plausible=("0.001", "0.2"))


SIGNAL_CHOICES = ("contact", "transducer")  # analysis.signal


@dataclass(frozen=True)
class Analysis:
    window: float = setting("time", 1.2e-3, check=positive, plausible=("10 us", "1 s"))  # s
    # s, where the arrival sits inside the window
    arrival_at: float = setting("time", 0.45e-3, check=nonnegative, plausible=("0 s", "1 s"))
    # arrival = first time F exceeds this fraction of its peak
    arrival_fraction: float = setting("dimensionless", 0.05, check=unit_interval)
    # keep | subtract: the settled chain's static force F(0) in the derived values
    preload: str = setting("choice", "keep", choices=("keep", "subtract"))
    # Hz: a causal 2nd-order Butterworth low-pass on the transducer's signal, the upper
    # frequency of its electronics (docs/model.md section 6.5); null: none
    sensor_bandwidth: float | None = setting("frequency", None, check=positive, optional=True,
                                             plausible=("100 Hz", "100 MHz"))
    # which signal the derived values read: the contact force (sensor_force) or what the
    # transducer reads (sensor_signal, through sensor_bandwidth)
    signal: str = setting("choice", "contact", choices=SIGNAL_CHOICES)
    # Extra runs per scene, each with the impact velocity perturbed by k * replica_perturbation
    # (relative), k = 1..replicas: the spread of a derived quantity over them measures its
    # intrinsic sensitivity (docs/accuracy.md). They shape the matrix, not a run's result.
    replicas: int = setting("int", 0, check=at_least(0, "zero or more"), hashed=False)
    replica_perturbation: float = setting("dimensionless", 1e-9, check=positive, hashed=False)


PROBE_PLACES = ("wall", "contact", "bead")  # sensors: the places a force probe reads


@dataclass(frozen=True)
class Probe:
    """One entry of ``sensors:`` (docs/model.md, "Force probes"): ``wall``, today's sensor
    (the sensor_force history); ``contact`` k, the normal force between beads k and k + 1;
    ``bead`` k, inside bead k, the mean of its two contacts' normal forces. Beads are
    numbered 1..N from the striker end; ``index`` is 0 for the wall."""

    place: str
    index: int = 0

    @property
    def label(self) -> str:
        """``wall``, ``contact 3``, ``bead 4``: how tables name it."""
        return self.place if self.place == "wall" else f"{self.place} {self.index}"

    @property
    def config_value(self) -> str | dict[str, int]:
        """As ``sensors:`` writes it: ``wall``, ``{contact: k}``, ``{bead: k}``."""
        return self.place if self.place == "wall" else {self.place: self.index}


WALL_PROBE = Probe("wall")


@dataclass(frozen=True)
class Scene:
    # the config's (the store's file stem); not the physics
    name: str = setting("str", "granchain", check=file_stem, hashed=False)
    offset: float = setting("length", [0.0], check=nonnegative, many=True, key="offsets",
                            plausible=("0 m", "1 m"))  # m, Delta; 0 = straight chain
    gravity: float = setting("acceleration", 9.81, check=nonnegative,
                             plausible=("0 m/s^2", "100 m/s^2"))  # m/s^2
    # the chain's inclination in the bending plane from the vertical (rad; 0: vertical, the
    # striker on top; 90 deg: horizontal, docs/model.md section 22)
    gravity_angle: float = setting("dimensionless", 0.0, check=incline)
    beads: Beads
    striker: Striker
    sensor: Material = setting("material", "steel_440c", key="sensor.material")
    # the transducer behind the sensor face (docs/model.md section 2.6): a cap of mass
    # cap_mass on a spring of this stiffness to the fixed base; both null (the default): a
    # rigid, fixed face
    sensor_stiffness: float | None = setting("stiffness", None, check=positive, optional=True,
                                             key="sensor.stiffness",
                                             plausible=("1 kN/mm", "100 kN/um"))  # N/m
    sensor_cap_mass: float | None = setting("mass", None, check=positive, optional=True,
                                            key="sensor.cap_mass",
                                            plausible=("10 mg", "10 kg"))  # kg
    # force probes (Probe): where force histories are recorded besides the striker's;
    # [wall], the default, is today's sensor alone (no dataset added, every run id kept)
    sensors: tuple[Probe, ...] = setting("probes", ["wall"], neutral=(WALL_PROBE,))
    # wall: the sensor face below the last bead (today); free: nothing there, the last bead
    # has no contact beyond it (docs/model.md, "The free far end")
    far_end: str = setting("choice", "wall", choices=FAR_ENDS)
    guides: Guides
    contact: Contact
    solver: Solver
    analysis: Analysis
    # 0: the scene as configured; k > 0: its k-th perturbed replica
    replica: int = neutral_at(0)
    replica_of: str = unhashed("")  # run_id of the unperturbed scene (replicas only)
    # what the config found implausible in this scene (printed once, stored with the run)
    warnings: tuple[str, ...] = unhashed(())
    # a study's coordinates of this scene (granchain.study), out of the run id: the values
    # are already in the physics above. (dotted config key, SI value) of every matrix: /
    # matrix_zip: key it takes, in config order (offset and striker mass have their own
    # fields); of every key an uncertainty: section drew for it; and the uncertainty sample
    # index (-1 outside an ensemble)
    axes: tuple[tuple[str, Any], ...] = unhashed(())
    draws: tuple[tuple[str, Any], ...] = unhashed(())
    sample: int = unhashed(-1)

    @property
    def is_straight(self) -> bool:
        return self.offset == 0.0

    @property
    def free_end(self) -> bool:
        """No sensor face: the last bead has no contact beyond it (far_end: free)."""
        return self.far_end == "free"

    @property
    def sensor_spring(self) -> bool:
        """The sensor face is a cap on a spring (sensor.stiffness and sensor.cap_mass set)."""
        return self.sensor_stiffness is not None and self.sensor_cap_mass is not None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    @property
    def gravity_along(self) -> float:
        """m/s^2: gravity's component along the chain, towards the far end (g cos of the
        gravity angle; exactly g vertical and exactly 0 horizontal)."""
        return self.gravity * _cos_sin(self.gravity_angle)[0]

    @property
    def gravity_lateral(self) -> float:
        """m/s^2: gravity's component across the chain in the bending plane (g sin of the
        gravity angle; exactly 0 vertical), towards the lower guide (-x)."""
        return self.gravity * _cos_sin(self.gravity_angle)[1]

    @functools.cached_property
    def run_id(self) -> str:
        """Stable hash of the canonical form: everything that changes the result.

        Cached: a Scene is immutable, and hashing it costs as much as a short run."""
        blob = json.dumps(canonical(self), separators=(",", ":"), default=repr)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def derived(self, name: str, compute: Callable[[Scene], Any]) -> Any:
        """``compute(self)``, kept with the scene under ``name`` (a Scene is immutable): a
        value of its hashed fields alone, which a copy changing only unhashed fields keeps
        (``replace``) and a pickle leaves out (``__getstate__``)."""
        kept = self.__dict__
        if name not in kept:
            kept[name] = compute(self)
        return kept[name]

    def replace(self, **changes) -> Scene:
        """A copy with ``changes``; where they are all to unhashed fields (a study's axes,
        draws and sample, a replica's origin, the warnings), it is the same run: its run id
        and what ``derived`` kept come along instead of being computed again."""
        new = dataclasses.replace(self, **changes)
        if not any(is_hashed(_FIELDS[k]) for k in changes):
            new.__dict__.update({k: v for k, v in self.__dict__.items() if k not in _FIELDS})
        return new

    def __getstate__(self) -> dict[str, Any]:
        """The fields and the run id: what ``derived`` kept is recomputed where it is
        needed, not shipped to a worker with the scene."""
        return {k: v for k, v in self.__dict__.items() if k in _FIELDS or k == "run_id"}


# --- the declarations, walked ----------------------------------------------------------------


@functools.cache
def sections(cls: type) -> dict[str, type]:
    """Fields of ``cls`` that are scene sections (their type is a dataclass), by name."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)
            if "setting" not in f.metadata and dataclasses.is_dataclass(hints[f.name])}


def settings(cls: type | None = None, path: str = "",
             key: str = "") -> Iterator[tuple[str, str, Field]]:
    """(dotted field path, dotted config key, Field) of every setting of ``cls`` (default
    Scene) and of its sections, in declaration order. A section's config key is its name."""
    cls = Scene if cls is None else cls
    for f in dataclasses.fields(cls):
        spec = f.metadata.get("setting")
        if spec is not None:
            yield path + f.name, key + (spec.key or f.name), spec
        elif f.name in sections(cls):
            yield from settings(sections(cls)[f.name], f"{path}{f.name}.", f"{key}{f.name}.")


NOT_HASHED = tuple(path for path, _, spec in settings() if not spec.hashed)
_FIELDS = {f.name: f for f in dataclasses.fields(Scene)}


def canonical(scene: Scene) -> dict[str, Any]:
    """What the run id hashes: the resolved scene as dotted field paths -> SI values, sorted,
    without the fields that do not change a run's result (``hashed=False``), without the
    settings at their neutral value and without guides.ties.count where positions give it;
    ``RECORD_RULE_KEY`` where a heavy striker's loading
    term lengthens the record (issue 22); then the numerics and run id versions. So a key added
    at its neutral value keeps every id, and ``auto`` shares an id with what it resolves to."""
    out: dict[str, Any] = {}
    _flatten(scene, scene, "", out)
    if scene.guides.ties.positions is not None:  # count is len(positions) (config._check_ties)
        out.pop("guides.ties.count", None)
    _law_entries(scene, out)
    if _loading_lengthens_record(scene):
        out[RECORD_RULE_KEY] = RECORD_RULE
    out["numerics"] = NUMERICS_VERSION
    out["run_id_version"] = RUN_ID_VERSION
    return dict(sorted(out.items()))


def _law_entries(scene: Scene, out: dict[str, Any]) -> None:
    """contact.yield_pressure in the id only for the roles whose law needs it, as resolved
    (auto: from the materials, whose yield_strength is not hashed), so a Hertz run keeps
    its id whatever the key says."""
    for key in [k for k in out if k.startswith("contact.yield_pressure")]:
        del out[key]
    for role in CONTACT_ROLES:
        if LAWS[scene.contact.law(role)].needs_yield_pressure:
            out[f"contact.yield_pressure.{role}"] = yield_pressure(scene, role)


# The canonical form's entry for a scene whose record the striker's loading term lengthens
# (issue 22: t_end: auto holds a heavy striker's slow push, models.base.force_record_end;
# ``loading_lengthens_record`` below):
# present only then, so the scenes whose t_end it does not change keep their ids, and those
# it lengthens, with new histories, get new ones.
RECORD_RULE_KEY = "record_end"
RECORD_RULE = "striker_loading"


def _loading_lengthens_record(scene: Scene) -> bool:
    try:
        return loading_lengthens_record(scene)
    except (ArithmeticError, ValueError):  # no time scale: the config refuses the scene
        return False


def is_hashed(f: dataclasses.Field) -> bool:
    """Whether the scene field ``f`` enters the run id (a setting's ``hashed``; a plain
    field unless declared ``unhashed``)."""
    spec = f.metadata.get("setting")
    return spec.hashed if spec else f.metadata.get("hashed", True)


def _flatten(scene: Scene, obj: Any, prefix: str, out: dict[str, Any]) -> None:
    for f in dataclasses.fields(obj):
        path, value = prefix + f.name, getattr(obj, f.name)
        spec = f.metadata.get("setting")
        if not is_hashed(f):
            continue
        if dataclasses.is_dataclass(value):  # a section, or a material: each of its fields
            _flatten(scene, value, path + ".", out)
            continue
        if isinstance(value, tuple) and value and isinstance(value[0], Material):
            for k, item in enumerate(value):  # per-bead materials: each bead's fields
                _flatten(scene, item, f"{path}[{k}].", out)
            continue
        neutral = spec.resolved_neutral(scene) if spec else f.metadata.get("neutral",
                                                                           NO_NEUTRAL)
        if neutral is NO_NEUTRAL or value != neutral:
            out[path] = ([dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v
                          for v in value] if isinstance(value, tuple) else value)


# --- energies and wave speed (the contact coefficients: granchain.assembly) ----------------


def impact_energy(scene: Scene) -> float:
    return 0.5 * scene.striker.mass * scene.striker.impact_velocity**2


def nesterenko_speed(scene: Scene, peak_force: float, bead: int = 1) -> float:
    """Long-wave solitary-wave speed V_s of a wave with peak contact force F_m in a chain of
    bead ``bead``'s (1..N) radius, mass and material (docs/model.md §8)."""
    def of_bead(value: Any) -> Any:
        return value[bead - 1] if isinstance(value, tuple) else value

    m = of_bead(scene.beads.material)
    r = of_bead(scene.beads.radius)
    a = 2 * r
    rho = of_bead(scene.beads.mass) / (4.0 / 3.0 * math.pi * r**3)
    return 0.6802 * (
        4 * m.youngs_modulus**2 * peak_force / (a**2 * rho**3 * (1 - m.poisson_ratio**2) ** 2)
    ) ** (1.0 / 6.0)


# --- the level a scene runs at (the level table: granchain.models.registry) --------------------


def scene_needs(scene: Scene) -> frozenset[str]:
    """The capabilities (registry.CAPABILITIES) the scene's layout needs of its level."""
    return needs(scene.is_straight, scene.guides.rigid, scene.sensor_spring,
                 scene.guides.top_plate.on, leaves_plane(scene))


def leaves_plane(scene: Scene) -> bool:
    """Whether the scene needs the 3-D holder (dem3d-fe): tubes free out of the bending
    plane, an interference between beads and tubes, or beads placed out of the plane. (A
    stored scene read back from before these keys lacks them: in the plane.)"""
    g = scene.guides
    bend = getattr(scene.beads, "out_of_plane", None)
    return (getattr(g, "out_of_plane", "fixed") == "free" or g.clearance < 0.0
            or getattr(bend, "amplitude", 0.0) != 0.0)


def holds(level: Level, scene: Scene) -> bool:
    """Whether ``level`` models all of the scene's physics."""
    return scene_needs(scene) <= level.capabilities


def level_for(scene: Scene) -> Level:
    """The level ``scene`` runs at (solver.model auto: the cheapest that holds the scene)."""
    if scene.solver.model != "auto":
        return registry.LEVELS[scene.solver.model]
    return next(level for level in registry.LEVELS.values() if holds(level, scene))


def levels_holding(scene: Scene) -> list[Level]:
    """Every level that models all of the scene's physics, cheapest first: a level with a
    scope (Level.refusals: the 3-D holder) only where it models every key of the scene and
    runs its integrator."""
    return [level for level in registry.LEVELS.values() if holds(level, scene)
            and (level.scope is None or (not level.refusals(scene)
                                         and scene.solver.integrator in level.integrators))]


# --- time scales of a scene: the wave's transit, the striker's push (docs/model.md 5.3) --------


def striker_contact_force(scene: Scene) -> float:
    """Peak force of a lone striker-on-bead Hertz impact: a floor for the wave's amplitude."""
    x = assemble(scene)
    a, m_eff = float(x.params[0, LAW_HERTZ_A]), float(x.m_eff[0])
    v = scene.striker.impact_velocity
    delta = (1.25 * m_eff * v * v / a) ** 0.4
    return a * delta**1.5


def transit_time_estimate(scene: Scene) -> float:
    """Time for the wave to cross the chain, from the Nesterenko speed at a low amplitude
    (kept with the scene: the record's end, its rule and the plan each ask for it)."""
    return scene.derived("transit_time", _transit_time)


def _transit_time(scene: Scene) -> float:
    x = assemble(scene)
    force = 0.5 * striker_contact_force(scene)
    if x.uniform:
        return chain_path(x) / nesterenko_speed(scene, force)
    # bead by bead: each centre-to-centre gap at its beads' mean speed (docs/model.md,
    # heterogeneous geometry)
    speeds = [nesterenko_speed(scene, force, bead=k) for k in range(1, x.count + 1)]
    r = x.radius[1:].tolist()
    time = r[0] / speeds[0]
    for k in range(x.count - 1):
        time += (r[k] + r[k + 1]) / (0.5 * (speeds[k] + speeds[k + 1]))
    return time


def force_window_end(scene: Scene) -> float:
    """t by which the force analysis window has closed (with a 50 % margin on the transit)."""
    a = scene.analysis
    return 1.5 * transit_time_estimate(scene) + (a.window - a.arrival_at) + 1e-4


# t_c / 2 = HALF_CONTACT_FACTOR x delta_max / v for a mass on a Hertzian spring F = A d^(3/2):
# the integral of (1 - x^(5/2))^(-1/2) over [0, 1] (docs/model.md section 5.3)
HALF_CONTACT_FACTOR = 1.4716
# t_end: auto's loading term = this x the loading time estimate. Measured over strikers of
# 0.1-10 kg on chain1d, dem2d and dem-fe (5-40 beads, drop heights 1 mm - 1 m;
# benchmarks/bench_record_end.py): where the sensor peaks after the force window it peaks
# at most at 1.30 x the estimate (but a rattling 5-bead chain in soft guides; docs/model.md
# section 5.3); 1.5 also leaves every shipped scene to the force window (678 g: 1.54 ms,
# its window closes at 1.90 ms), so their run ids and histories stay as they were.
LOADING_MARGIN = 1.5


def guide_hertz(scene: Scene) -> float:
    """The Hertz coefficient of every bead / guide pair (N / m^1.5): one tube's, projected
    onto the plane where a side has several tubes (the assembly's row: n cos^(5/2) theta
    times it, contact_laws.NormalLaw.tube_holder)."""
    x = assemble(scene)
    return float(x.params[x.count + 1, LAW_HERTZ_A])


@functools.lru_cache(maxsize=64)
def _turning_angles(shape: str, offset: float, count: int, radius: float, guide_radius: float,
                    clearance: float, tube_cos: float) -> tuple[float, ...]:
    """rad: where the placed chain's line of centres turns: at each end bead between its
    chord and the axis (the striker's push, the sensor face's normal), at every other bead
    between its two chords (geometry.build_geometry's bead centres)."""
    beads = build_geometry(shape, offset, count, radius, guide_radius, clearance, 1,
                           tube_cos).beads
    chords = np.diff(beads, axis=0)
    u = chords / np.hypot(chords[:, 0], chords[:, 1])[:, None]
    inner = np.abs(np.arcsin(np.clip(u[:-1, 0] * u[1:, 1] - u[:-1, 1] * u[1:, 0], -1, 1)))
    ends = np.abs(np.arcsin(np.clip(u[[0, -1], 0], -1, 1)))
    return tuple(float(a) for a in (*ends, *inner))


def chain_spring_coefficient(scene: Scene) -> float:
    """A (N / m^1.5) of the whole chain as one Hertzian spring F = A d^(3/2) between the
    striker and the fixed sensor: under a slow push every contact carries the same F, so
    their approaches (F / A_i)^(2/3) add up, over the contacts of ``normal_contacts``
    (striker-bead, N - 1 bead-bead, bead-sensor). On rigid guides a curved chain also gives
    way sideways: where its line of centres turns by theta, the guide holds F theta, its
    contact (``guide_hertz`` B) yields (F theta / B)^(2/3), and the chain shortens by theta
    times that (virtual work), so A = (sum_i A_i^(-2/3) + sum_k theta_k^(5/3) B^(-2/3))^(-3/2)
    (docs/model.md section 5.3). Bending (FE) guides give way further and take the push
    themselves: the sensor's peak then comes with the wave, and the straight chain's A
    bounds the time (measured)."""
    x = assemble(scene)
    a = x.params[x.chain, LAW_HERTZ_A].tolist()
    n = scene.beads.count
    if x.uniform:
        a_bb = bead_bead_hertz(scene)
        compliance = (n - 1) * a_bb ** (-2.0 / 3.0) + a[0] ** (-2.0 / 3.0) + a[n] ** (-2.0 / 3.0)
    else:
        compliance = math.fsum(c ** (-2.0 / 3.0) for c in a)
    g = scene.guides
    if g.rigid and not scene.is_straight:
        angles = _turning_angles(g.shape, scene.offset, n, scene.beads.radius, g.radius,
                                 g.clearance, g.tube_cos)
        compliance += math.fsum(a ** (5.0 / 3.0) for a in angles) * guide_hertz(scene) ** (
            -2.0 / 3.0)
    return compliance**-1.5


def loading_time_estimate(scene: Scene) -> float:
    """s from the impact to the striker's deepest push into the chain, for a striker much
    heavier than a bead: half the Hertz contact time of the striker M at v on the chain's
    spring (``chain_spring_coefficient``), t_c / 2 = 1.4716 d_max / v with
    d_max = (5 M v^2 / (4 A))^(2/5); plus, with a sensor cap on its spring, a quarter period
    (pi / 2) sqrt(M / k) of M on that spring (springs in series load no faster than the sum
    of their times). A light striker's peak comes with the wave, long before this."""
    m, v = scene.striker.mass, scene.striker.impact_velocity
    delta = (1.25 * m * v * v / chain_spring_coefficient(scene)) ** 0.4
    t = HALF_CONTACT_FACTOR * delta / v
    if scene.sensor_spring:
        t += 0.5 * math.pi * math.sqrt(m / scene.sensor_stiffness)
    return t


def loading_end(scene: Scene) -> float:
    """t_end: auto's loading term: LOADING_MARGIN x ``loading_time_estimate``."""
    return LOADING_MARGIN * loading_time_estimate(scene)


def loading_lengthens_record(scene: Scene) -> bool:
    """Whether the loading term makes the scene's level record longer than the force window
    alone did (before issue 22): t_end: auto with the term past the window, or on a 2-D
    level an explicit t_end past the window (its force record ran to the window's end). The
    run id holds the rule exactly then (scene.canonical), so that a scene it does not
    lengthen keeps its id and its histories."""
    window = force_window_end(scene)
    if loading_end(scene) <= window:
        return False
    t_end = scene.solver.t_end
    if t_end is None:
        return True
    return "force_record_to_t_end" not in level_for(scene).capabilities and t_end > window


def from_dict(data: dict, cls: type | None = None) -> Any:
    """The Scene (or section ``cls``) of ``data``, a ``Scene.to_dict`` (a stored run's scene
    JSON): lists back to tuples, role maps to RoleValues, materials and sections built; a
    setting an older store lacks takes its neutral value (what granchain computed before the
    key existed), SI."""
    cls = Scene if cls is None else cls
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        spec = f.metadata.get("setting")
        if f.name not in data:
            if f.name in sections(cls):
                values[f.name] = from_dict({}, sections(cls)[f.name])
            elif spec is not None:
                value = spec.neutral if spec.neutral is not NO_NEUTRAL else spec.default
                if value == "auto":
                    value = None
                elif spec.kind in DIMENSIONS and isinstance(value, (int, float, str)):
                    value = to_si(value, spec.kind)
                values[f.name] = value
            continue  # a plain field: its default
        value = data[f.name]
        if f.name in sections(cls):
            value = from_dict(value, sections(cls)[f.name])
        elif spec is not None and spec.kind == "material":
            value = (tuple(from_dict(v, Material) for v in value) if isinstance(value, list)
                     else from_dict(value, Material))
        elif spec is not None and spec.kind == "probes":
            value = tuple(Probe(**v) if isinstance(v, dict) else v for v in value)
        elif spec is not None and spec.roles and isinstance(value, dict):
            value = RoleValues(**value)
        elif isinstance(value, list):
            value = _tuples(value)
        values[f.name] = value
    return cls(**values)


def _tuples(value: Any) -> Any:
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def assemble_stored(scene_dict: dict) -> Assembly:
    """The assembly of a stored run's scene (its scene JSON, as ``Scene.to_dict`` wrote it):
    derived values of old runs recomputed from what the store holds."""
    return assemble(from_dict(scene_dict))
