"""Resolved scenes: one fully specified run, in SI, plus the contact coefficients derived from it.

A Scene is immutable and hashable into a stable ``run_id``. Every model level
reads the coefficients below, so each contact law constant has one home.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
from dataclasses import dataclass

# Bumped whenever a default numerical choice that no config key records changes (the
# dt: auto rule, a tolerance), so a store never mixes runs of two numerics under one id.
NUMERICS_VERSION = 4  # 4: a loading Mindlin spring steps with the midpoint stiffness, and its
# energy account books the work the beads felt (3: Verlet advances the tangential springs with
# the half-step velocity; 2: dem levels' dt: auto at 1/200 of the contact period, was 1/400)
# Settings that shape a sweep but not the result of any one run.
NOT_HASHED = (("solver", "max_steps"), ("analysis", "replicas"),
              ("analysis", "replica_perturbation"))


@dataclass(frozen=True)
class Material:
    name: str
    youngs_modulus: float  # Pa
    poisson_ratio: float
    density: float  # kg/m^3

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


@dataclass(frozen=True)
class Beads:
    count: int
    radius: float  # m
    mass: float  # kg
    material: Material

    @property
    def moment_of_inertia(self) -> float:
        return 0.4 * self.mass * self.radius**2


@dataclass(frozen=True)
class Striker:
    mass: float  # kg
    diameter: float  # m
    drop_height: float  # m
    impact_velocity: float  # m/s, resolved (sqrt(2 g h) unless given)
    material: Material

    @property
    def length(self) -> float:
        """Length of the steel cylinder of this mass (MODEL.md section 1)."""
        return self.mass / (self.material.density * math.pi * (0.5 * self.diameter) ** 2)


def auto_guide_elements(bead_count: int) -> int:
    """``guides.elements: auto``: 3 (N - 1), at least 4: three elements per bead diameter of
    chain height (H = 2 R (N - 1)), so the mesh follows the chain (60 for the paper's 21).

    At 60 elements per guide Ψ̄ and ∫F dt of the paper's heaviest striker are within 4e-4
    of a 4x finer mesh (40 elements: 1.7e-3, over the 0.1 % target; docs/accuracy.md); a
    fixed count on a 2,000-bead chain would give metre-long elements.
    """
    return max(4, 3 * (bead_count - 1))


@dataclass(frozen=True)
class Guides:
    material: Material
    radius: float  # m, outer radius of the tube
    wall: float  # m, tube wall thickness; 0 = solid circular section
    elements: int  # per guide (config ``auto``: auto_guide_elements)
    shape: str  # sine | arc | clamped
    clearance: float  # m, radial gap between bead and guide at rest
    rigid: bool
    mass_matrix: str  # lumped | consistent
    rayleigh_alpha: float  # 1/s, mass-proportional damping
    rayleigh_beta: float  # s, stiffness-proportional damping
    bottom_fixed: tuple[str, ...]  # subset of ("axial", "lateral", "rotation")
    top_fixed: tuple[str, ...]

    @property
    def area(self) -> float:
        r_in = self.radius - self.wall if self.wall > 0 else 0.0
        return math.pi * (self.radius**2 - r_in**2)

    @property
    def second_moment(self) -> float:
        r_in = self.radius - self.wall if self.wall > 0 else 0.0
        return 0.25 * math.pi * (self.radius**4 - r_in**4)


@dataclass(frozen=True)
class Contact:
    alpha_n: float
    alpha_t_ratio: float
    mu_steel_steel: float
    mu_steel_guide: float
    sphere_cylinder_lambda: float
    tangential: str  # total (paper: K(delta_n) * total delta_t) | incremental

    @property
    def alpha_t(self) -> float:
        return self.alpha_t_ratio * self.alpha_n


@dataclass(frozen=True)
class Solver:
    model: str  # auto | chain1d | dem2d | dem-fe
    integrator: str  # verlet | dopri5
    dt: float | None  # s; None = auto
    dt_safety: float  # fraction of the stiffest contact's time scale used by dt: auto
    t_end: float | None  # s; None = auto
    sample_rate: float  # Hz
    settle: bool
    rtol: float
    atol: float
    energy_tolerance: float  # stability guard: allowed energy growth, fraction of the input
    max_wall_time: float | None  # s
    slow_sample_rate: float = 20e3  # Hz: guide deflection and energies (dem2d, dem-fe)
    guide_periods: float = 1.0  # dem-fe, t_end auto: first-bending periods covered (0: forces)
    max_steps: int = 500_000_000  # a run needing more steps fails before it starts


@dataclass(frozen=True)
class Analysis:
    window: float  # s
    arrival_at: float  # s, where the arrival sits inside the window
    arrival_fraction: float  # arrival = first time F exceeds this fraction of its peak
    preload: str  # keep | subtract: the settled chain's static force F(0) in the derived values
    # Extra runs per scene, each with the impact velocity perturbed by k * replica_perturbation
    # (relative), k = 1..replicas: the spread of a derived quantity over them measures its
    # intrinsic sensitivity (docs/accuracy.md). They shape the matrix, not a run's result.
    replicas: int = 0
    replica_perturbation: float = 1e-9


@dataclass(frozen=True)
class Scene:
    name: str
    offset: float  # m, Delta; 0 = straight chain
    beads: Beads
    striker: Striker
    sensor: Material
    guides: Guides
    contact: Contact
    gravity: float  # m/s^2
    solver: Solver
    analysis: Analysis
    replica: int = 0  # 0: the scene as configured; k > 0: its k-th perturbed replica
    replica_of: str = ""  # run_id of the unperturbed scene (replicas only; not hashed)

    @property
    def is_straight(self) -> bool:
        return self.offset == 0.0

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    @functools.cached_property
    def run_id(self) -> str:
        """Stable hash of everything that changes the result (the config's name does not).

        Cached: a Scene is immutable, and hashing its JSON costs as much as a short run."""
        d = self.to_dict()
        # what does not change a run's result stays out of the hash
        for key in ("name", "replica_of"):
            d.pop(key)
        if d["replica"] == 0:
            d.pop("replica")
        for section, key in NOT_HASHED:
            d[section].pop(key)
        d["numerics"] = NUMERICS_VERSION
        blob = json.dumps(d, sort_keys=True, separators=(",", ":"), default=repr)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def replace(self, **changes) -> Scene:
        return dataclasses.replace(self, **changes)


# --- contact coefficients (MODEL.md sections 2 and 3) -------------------------------------


def effective_modulus(a: Material, b: Material) -> float:
    """E_ij = [(1 - nu_i^2)/E_i + (1 - nu_j^2)/E_j]^-1."""
    return 1.0 / (
        (1 - a.poisson_ratio**2) / a.youngs_modulus + (1 - b.poisson_ratio**2) / b.youngs_modulus
    )


def effective_shear_modulus(a: Material, b: Material) -> float:
    """G_ij = [(2 - nu_i)/G_i + (2 - nu_j)/G_j]^-1."""
    return 1.0 / (
        (2 - a.poisson_ratio) / a.shear_modulus + (2 - b.poisson_ratio) / b.shear_modulus
    )


def effective_radius(r_i: float, r_j: float) -> float:
    """R_ij = R_i R_j / (R_i + R_j); math.inf is a flat face."""
    if math.isinf(r_i):
        return r_j
    if math.isinf(r_j):
        return r_i
    return r_i * r_j / (r_i + r_j)


def reduced_mass(m_i: float, m_j: float) -> float:
    """m_ij = m_i m_j / (m_i + m_j); math.inf is a fixed body."""
    if math.isinf(m_i):
        return m_j
    if math.isinf(m_j):
        return m_i
    return m_i * m_j / (m_i + m_j)


def hertz_coefficient(r_eff: float, e_eff: float) -> float:
    """A = (4/3) sqrt(R_ij) E_ij, so that f_n = A delta^(3/2)."""
    return 4.0 / 3.0 * math.sqrt(r_eff) * e_eff


def mindlin_coefficient(r_eff: float, g_eff: float) -> float:
    """K_ij / sqrt(delta_n) = 8 sqrt(R_ij) G_ij."""
    return 8.0 * math.sqrt(r_eff) * g_eff


def tsuji_coefficient(alpha: float, m_eff: float, a_coef: float) -> float:
    """gamma / delta^(1/4) = alpha sqrt(m_ij A) (convention: reduced mass m_ij, MODEL.md §8)."""
    return alpha * math.sqrt(m_eff * a_coef)


def bead_bead_hertz(scene: Scene) -> float:
    b = scene.beads
    return hertz_coefficient(effective_radius(b.radius, b.radius),
                             effective_modulus(b.material, b.material))


def bead_striker_hertz(scene: Scene) -> float:
    return hertz_coefficient(scene.beads.radius,
                             effective_modulus(scene.beads.material, scene.striker.material))


def bead_sensor_hertz(scene: Scene) -> float:
    """A_w: the last-bead / sensor coefficient used by the transmitted energy."""
    return hertz_coefficient(scene.beads.radius,
                             effective_modulus(scene.beads.material, scene.sensor))


def bead_guide_hertz(scene: Scene) -> float:
    """B = (4/3) sqrt(lambda R) E' for the sphere-on-cylinder contact."""
    lam = scene.contact.sphere_cylinder_lambda
    return hertz_coefficient(lam * scene.beads.radius,
                             effective_modulus(scene.beads.material, scene.guides.material))


def bead_bead_mindlin(scene: Scene) -> float:
    """K / sqrt(delta) = 8 sqrt(R_ij) G_ij for two beads."""
    b = scene.beads
    return mindlin_coefficient(effective_radius(b.radius, b.radius),
                               effective_shear_modulus(b.material, b.material))


def bead_flat_mindlin(scene: Scene, flat: Material) -> float:
    """K / sqrt(delta) for a bead on a flat face (striker or sensor): R_ij = R."""
    return mindlin_coefficient(scene.beads.radius,
                               effective_shear_modulus(scene.beads.material, flat))


def bead_guide_mindlin(scene: Scene) -> float:
    """K / sqrt(delta) = 8 sqrt(lambda R) G' for the sphere-on-cylinder contact."""
    lam = scene.contact.sphere_cylinder_lambda
    return mindlin_coefficient(lam * scene.beads.radius,
                               effective_shear_modulus(scene.beads.material,
                                                       scene.guides.material))


def impact_energy(scene: Scene) -> float:
    return 0.5 * scene.striker.mass * scene.striker.impact_velocity**2


def hertz_contact_time(m_eff: float, r_eff: float, e_eff: float, v: float) -> float:
    """Two-body Hertz contact duration t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5) (MODEL.md §8)."""
    return 2.87 * (m_eff**2 / (r_eff * e_eff**2 * v)) ** 0.2


def nesterenko_speed(scene: Scene, peak_force: float) -> float:
    """Long-wave solitary-wave speed V_s of a wave with peak contact force F_m (MODEL.md §8)."""
    m = scene.beads.material
    a = 2 * scene.beads.radius
    rho = scene.beads.mass / (4.0 / 3.0 * math.pi * scene.beads.radius**3)
    return 0.6802 * (
        4 * m.youngs_modulus**2 * peak_force / (a**2 * rho**3 * (1 - m.poisson_ratio**2) ** 2)
    ) ** (1.0 / 6.0)
