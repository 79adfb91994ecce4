"""The assembly: a scene turned into per-body arrays and per-contact rows, the one source every
level, the settle, the time scales, the run plan and the validity checks read (YADE's split:
the interaction physics computed once from the two bodies' materials, the law applied per
step by the kernels).

Bodies: 0 is the striker (radius inf, a flat face; or a ball's), 1..N the beads from the striker
end. Contacts, in this row order: 0..N along the chain (0 striker / bead 1, c = 1..N-1 bead c
/ bead c + 1, N bead N / sensor), then N + 1..2N the bead-guide rows (bead k / either guide,
one tube's law projected over a side's tubes). Each row: its two bodies, type and role,
effective radius, moduli and mass, its normal law's id (the role's contact.normal_law) and
one parameter row: the law's own columns 0..LAW_PARAMS - 1 (contact_laws.PARAM_*, built by
the law's twin: Hertz A, Tsuji gamma_n, E*, R*, and a yielding law's p_y and its derived
constants), then the tangential columns LAW_MINDLIN, LAW_TANGENTIAL_DAMPING, LAW_FRICTION.
The kernels' law rows are its slices (models.base.chain_laws, guide_laws).

The contact coefficients of docs/model.md sections 2 and 3 live here (effective moduli,
radius and mass; Hertz, Mindlin and Tsuji coefficients; each role's yield pressure).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from granchain.analysis import yield_onset_factor
from granchain.contact_laws import LAW_PARAMS, LAWS, PARAM_HERTZ, PARAM_TSUJI
from granchain.core.history_table import CONTACT_TYPES  # noqa: F401  (re-exported: defined there once)
from granchain.errors import Unresolvable
from granchain.roles import of_role, role_value

# granchain.scene imports this module (its time scales read the assembly), so the scene's
# dataclasses are taken as they come here: Scene, its Material and Guides
Scene = Material = Guides = Any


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


def _in_series(x: float, y: float) -> float:
    """x y / (x + y), where math.inf (a flat face, a fixed body) leaves the other."""
    if math.isinf(x):
        return y
    if math.isinf(y):
        return x
    return x * y / (x + y)


def effective_radius(r_i: float, r_j: float) -> float:
    """R_ij = R_i R_j / (R_i + R_j); math.inf is a flat face."""
    return _in_series(r_i, r_j)


def reduced_mass(m_i: float, m_j: float) -> float:
    """m_ij = m_i m_j / (m_i + m_j); math.inf is a fixed body."""
    return _in_series(m_i, m_j)


def hertz_coefficient(r_eff: float, e_eff: float) -> float:
    """A = (4/3) sqrt(R_ij) E_ij, so that f_n = A delta^(3/2)."""
    return 4.0 / 3.0 * math.sqrt(r_eff) * e_eff


def mindlin_coefficient(r_eff: float, g_eff: float) -> float:
    """K_ij / sqrt(delta_n) = 8 sqrt(R_ij) G_ij."""
    return 8.0 * math.sqrt(r_eff) * g_eff


def tsuji_coefficient(alpha: float, m_eff: float, a_coef: float) -> float:
    """gamma / delta^(1/4) = alpha sqrt(m_ij A) (convention: reduced mass m_ij,
    docs/model.md §8)."""
    return alpha * math.sqrt(m_eff * a_coef)


def hertz_contact_time(m_eff: float, r_eff: float, e_eff: float, v: float) -> float:
    """Two-body Hertz contact duration t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5) (docs/model.md §8)."""
    return 2.87 * (m_eff**2 / (r_eff * e_eff**2 * v)) ** 0.2


def tube_holder_factors(guides: Guides) -> tuple[float, float, float]:
    """What the in-plane bead-guide law's tangential coefficients are, per tube's: n tubes
    per side at +-theta, each overlapped by the in-plane approach a times c = cos(theta),
    summed and projected on the plane (docs/model.md section 15). Factors of (Mindlin k_t,
    tangential dashpot, friction mu): n c^(1/2), n c^(1/4), 1 / c; all 1 for the paper's
    one tube per side in the plane. The normal law's columns are projected by its twin
    (contact_laws.NormalLaw.tube_holder: Hertz B x n c^(5/2), Tsuji gamma_n x n c^(9/4))."""
    n, c = guides.tubes_per_side, guides.tube_cos
    if n == 1 and c == 1.0:
        return 1.0, 1.0, 1.0
    return n * c**0.5, n * c**0.25, 1.0 / c


def _contact_frequency(scene: Scene, mass: float, radius: float, material: Material,
                       bead: int) -> float:
    """Hz: the frequency at which a viscoelastic guide's contact with bead ``bead`` (1..N;
    its mass, radius, material) takes its modulus, the inverse of the Hertz impact time of
    the bead on the guide (lambda R, the bead's lambda: ``sphere_lambda``) at the impact
    speed v0, with E' at the contact's own frequency: from the storage modulus at the
    reference frequency (or E_inf), iterated once (docs/model.md section 14)."""
    from granchain import viscoelastic  # it imports the scene's materials only

    guide = scene.guides.material
    r = sphere_lambda(scene, bead) * radius
    v = scene.striker.impact_velocity
    e = guide.youngs_modulus
    f = 0.0
    for _ in range(2):
        contact = dataclasses.replace(guide, youngs_modulus=e, prony=None, loss_factor=None)
        f = 1.0 / hertz_contact_time(mass, r, effective_modulus(material, contact), v)
        e = viscoelastic.modulus_at(guide, f)
    return f


def bead_guide_contact_frequency(scene: Scene, bead: int = 1) -> float:
    """Hz: ``_contact_frequency`` of bead ``bead`` (1..N) on the guides."""
    return _contact_frequency(scene, bead_value(scene.beads.mass, bead),
                              bead_value(scene.beads.radius, bead),
                              bead_value(scene.beads.material, bead), bead)


def _guide_material_for(scene: Scene, mass: float, radius: float,
                        material: Material, bead: int) -> Material:
    guide = scene.guides.material
    if not guide.viscoelastic:
        return guide
    from granchain import viscoelastic

    e = viscoelastic.modulus_at(guide, _contact_frequency(scene, mass, radius, material, bead))
    return dataclasses.replace(guide, youngs_modulus=e, prony=None, loss_factor=None,
                               loss_band=None)


def guide_contact_material(scene: Scene, bead: int = 1) -> Material:
    """The guides' material as bead ``bead``'s contact sees it: itself if elastic; a
    viscoelastic one's storage modulus at the contact frequency."""
    return _guide_material_for(scene, bead_value(scene.beads.mass, bead),
                               bead_value(scene.beads.radius, bead),
                               bead_value(scene.beads.material, bead), bead)


# --- yield (docs/validity.md section 3; Thornton's limiting pressure) ---------------------


def yield_onset(material: Any) -> float:
    """p0 at which a Hertz contact on ``material`` starts to yield (Pa): C(nu) Y
    (analysis.yield_onset_factor)."""
    return yield_onset_factor(material.poisson_ratio) * material.yield_strength


def role_materials(scene: Scene, role: str) -> tuple[Material, ...]:
    """The materials the contacts of ``role`` join: steel_steel the beads, the striker and
    the sensor face; steel_guide the beads and the guides (as contacted)."""
    beads = scene.beads.material
    beads = tuple(dict.fromkeys(beads)) if isinstance(beads, tuple) else (beads,)  # per bead
    if role == "steel_guide":
        return (*beads, *(guide_contact_material(scene, k)
                          for k in range(1, scene.beads.count + 1)))
    return (*beads, scene.striker.material, scene.sensor)


def yield_pressure(scene: Scene, role: str) -> float:
    """Pa: Thornton's limiting pressure of ``role``: contact.yield_pressure, or (auto) the
    onset of yield C(nu) Y of the softest of the role's materials (docs/validity.md
    section 3: 3.0 GPa for 440C)."""
    given = role_value(scene.contact.yield_pressure, role)
    if given is not None:
        return float(given)
    known = [m for m in role_materials(scene, role) if m.yield_strength is not None]
    if not known:
        names = ", ".join(m.name for m in role_materials(scene, role))
        raise Unresolvable(f"a pressure (auto needs a yield_strength of {names})")
    return min(yield_onset(m) for m in known)


# --- per-bead values -------------------------------------------------------------------------


def bead_value(value, bead: int):
    """Bead ``bead``'s (1..N) value of a per-bead key: the scalar, or the tuple's entry."""
    return value[bead - 1] if isinstance(value, tuple) else value


def bead_values(value, count: int) -> tuple:
    """Every bead's value of a per-bead key, beads 1..N."""
    return tuple(value) if isinstance(value, tuple) else (value,) * count


def sphere_lambda(scene: Scene, bead: int) -> float:
    """lambda of bead ``bead``'s (1..N) sphere-on-cylinder contact, R_eff = lambda R:
    contact.sphere_cylinder_lambda, the config's one value; a tuple of one per bead where a
    level builds it so (dem3d-fe's one-tube law: the exact R_eq / R of each bead's radius,
    models.dem3d_setup.tube_lambda)."""
    return bead_value(scene.contact.sphere_cylinder_lambda, bead)


# --- the assembly ----------------------------------------------------------------------------

# contact types (Assembly.kind) and roles (Assembly.role: the per-role contact keys)
STRIKER_BEAD, BEAD_BEAD, BEAD_SENSOR, BEAD_GUIDE = range(4)
ROLE_BEAD_BEAD, ROLE_BEAD_GUIDE = range(2)  # scene.CONTACT_ROLES, in order
SENSOR, GUIDE = -1, -2  # Assembly.body_j of a contact on the sensor face or a guide
# Assembly.law: the normal law's id (contact_laws: HERTZ, THORNTON, ...). Assembly.params
# columns: the law's parameter row (contact_laws.PARAM_*; LAW_HERTZ_A is Hertz A, B for a
# guide, LAW_TSUJI gamma_n / delta^(1/4)), then the tangential law's Mindlin k_t
# (K = k sqrt(delta)), dashpot gamma_t and Coulomb mu
LAW_HERTZ_A, LAW_TSUJI = PARAM_HERTZ, PARAM_TSUJI
LAW_MINDLIN, LAW_TANGENTIAL_DAMPING, LAW_FRICTION = range(LAW_PARAMS, LAW_PARAMS + 3)
# the columns a Hertz pair row hands the dem kernels, in their order: Hertz A, Tsuji gamma_n,
# Mindlin k_t, the tangential dashpot, mu (core.structs PAIR_*, core.structs3d LAW3_*)
HERTZ_PAIR_COLUMNS = [LAW_HERTZ_A, LAW_TSUJI, LAW_MINDLIN, LAW_TANGENTIAL_DAMPING, LAW_FRICTION]
LAW_COLUMNS = LAW_PARAMS + 3
NORMAL_LAW = slice(0, LAW_PARAMS)  # the law's own columns of Assembly.params


@dataclass(frozen=True, eq=False)
class Assembly:
    """Per-body arrays (index 0 the striker, 1..N the beads) and per-contact rows (see the
    module's docstring for the order)."""

    radius: np.ndarray  # m; the striker's inf (a flat face) or its sphere's radius
    mass: np.ndarray  # kg
    inertia: np.ndarray  # kg m^2 about the centre (the striker does not spin: 0)
    material: np.ndarray  # int, index into ``materials``
    materials: tuple[Material, ...]  # the striker's (0), the beads', the sensor's
    body_i: np.ndarray  # int
    body_j: np.ndarray  # int; SENSOR, GUIDE for the faces
    kind: np.ndarray  # int, STRIKER_BEAD ... BEAD_GUIDE
    role: np.ndarray  # int, ROLE_*
    r_eff: np.ndarray  # m (the guide's: lambda R, one tube's)
    e_eff: np.ndarray  # Pa (a viscoelastic guide's at its contact frequency)
    g_eff: np.ndarray  # Pa
    m_eff: np.ndarray  # kg, the Tsuji damping's (a bead on a guide or fixed face: its own)
    law: np.ndarray  # int, the role's normal law id (contact_laws)
    params: np.ndarray  # (contacts, LAW_COLUMNS): the law's row, then the tangential columns

    @property
    def count(self) -> int:
        return self.radius.shape[0] - 1

    @property
    def chain(self) -> slice:
        """The rows of the chain's contacts 0..N."""
        return slice(0, self.count + 1)

    @property
    def guide(self) -> slice:
        """The bead-guide rows, beads 1..N."""
        return slice(self.count + 1, 2 * self.count + 1)

    @property
    def uniform(self) -> bool:
        """Every bead alike (radius, mass, material): the paper's chain."""
        b = slice(1, None)
        return bool(np.all(self.radius[b] == self.radius[1])
                    and np.all(self.mass[b] == self.mass[1])
                    and np.all(self.material[b] == self.material[1]))

    def digest(self) -> str:
        """A hash of every static array (the settle's cache key: whatever changes a body or a
        law changes it)."""
        h = hashlib.sha256()
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                h.update(f.name.encode())
                h.update(np.ascontiguousarray(value).tobytes())
            else:
                h.update(repr(value).encode())
        return h.hexdigest()


def _material_index(materials: list[Material], m: Material) -> int:
    for k, known in enumerate(materials):
        if known == m:
            return k
    materials.append(m)
    return len(materials) - 1


def assemble(scene: Scene) -> Assembly:
    """The scene's assembly, kept with the scene (``Scene.derived``; a copy changing only
    unhashed fields keeps it) and across equal scenes (``_assemble``'s cache): a Scene is
    immutable, and its assembly is never written to."""
    return scene.derived("assembly", _assemble)


@functools.lru_cache(maxsize=128)
def _assemble(scene: Scene) -> Assembly:
    n = scene.beads.count
    c = scene.contact
    radii = [float(r) for r in bead_values(scene.beads.radius, n)]
    masses = [float(m) for m in bead_values(scene.beads.mass, n)]
    bead_materials = bead_values(scene.beads.material, n)
    materials: list[Material] = [scene.striker.material]
    radius = np.array([scene.striker.contact_radius, *radii])
    mass = np.array([scene.striker.mass, *masses])
    inertia = np.zeros(n + 1)
    for k in range(n):  # as Beads.moment_of_inertia
        inertia[k + 1] = 0.4 * masses[k] * radii[k] ** 2
    material = np.array([0] + [_material_index(materials, m) for m in bead_materials])
    _material_index(materials, scene.sensor)  # listed too: the per-type yield limits
    rows = 2 * n + 1
    body_i, body_j = np.zeros(rows, dtype=np.int64), np.zeros(rows, dtype=np.int64)
    kind, role = np.zeros(rows, dtype=np.int64), np.zeros(rows, dtype=np.int64)
    r_eff, e_eff, g_eff, m_eff = (np.zeros(rows) for _ in range(4))
    law = np.zeros(rows, dtype=np.int64)
    params = np.zeros((rows, LAW_COLUMNS))
    normal, p_y = _role_law(scene, "steel_steel")
    alpha, ratio = of_role(c.alpha_n, "steel_steel"), of_role(c.alpha_t_ratio, "steel_steel")
    # the sensor face: fixed (the bead's mass), or a cap of finite mass (the reduced mass)
    cap = scene.sensor_cap_mass if scene.sensor_spring else math.inf
    for row in range(n + 1):
        i, j = row, row + 1
        if row == 0:
            kind[row], a, b = STRIKER_BEAD, scene.striker.material, bead_materials[0]
            # the bead's own order (bead, flat) of the coefficients before the assembly
            a, b = b, a
            r, m = radii[0], reduced_mass(mass[0], masses[0])
            # a ball: two spheres (docs/model.md, "The spherical striker")
            if scene.striker.shape == "sphere":
                r = effective_radius(scene.striker.contact_radius, radii[0])
        elif row == n:
            kind[row], a, b = BEAD_SENSOR, bead_materials[n - 1], scene.sensor
            j = SENSOR
            r, m = radii[n - 1], reduced_mass(masses[n - 1], cap)
        else:
            kind[row], a, b = BEAD_BEAD, bead_materials[row - 1], bead_materials[row]
            r, m = effective_radius(radii[row - 1], radii[row]), reduced_mass(masses[row - 1],
                                                                               masses[row])
        body_i[row], body_j[row], role[row] = i, j, ROLE_BEAD_BEAD
        r_eff[row], e_eff[row] = r, effective_modulus(a, b)
        g_eff[row], m_eff[row] = effective_shear_modulus(a, b), m
        law[row] = normal.law_id
        params[row, NORMAL_LAW] = normal.params(r, float(e_eff[row]), m, alpha, p_y)
        gamma = params[row, LAW_TSUJI]
        params[row, LAW_MINDLIN:] = (mindlin_coefficient(r, g_eff[row]), ratio * gamma,
                                     c.mu_steel_steel)
    lam = c.sphere_cylinder_lambda
    normal, p_y = _role_law(scene, "steel_guide")
    alpha_g, ratio_g = of_role(c.alpha_n, "steel_guide"), of_role(c.alpha_t_ratio, "steel_guide")
    tubes, cos = scene.guides.tubes_per_side, scene.guides.tube_cos
    fkt, fgt, fmu = tube_holder_factors(scene.guides)
    for k in range(n):
        row = n + 1 + k
        guide = _guide_material_for(scene, masses[k], radii[k], bead_materials[k], k + 1)
        body_i[row], body_j[row], kind[row], role[row] = k + 1, GUIDE, BEAD_GUIDE, ROLE_BEAD_GUIDE
        r_eff[row] = bead_value(lam, k + 1) * radii[k]  # the bead's lambda (sphere_lambda)
        e_eff[row] = effective_modulus(bead_materials[k], guide)
        g_eff[row] = effective_shear_modulus(bead_materials[k], guide)
        m_eff[row] = masses[k]  # effective mass: the bead's (our choice)
        # one tube's law, then the holder's projection of the tubes onto the plane (the
        # law's twin: n = 1, theta = 0 leaves it)
        tube = normal.params(float(r_eff[row]), float(e_eff[row]), masses[k], alpha_g, p_y)
        law[row] = normal.law_id
        params[row, NORMAL_LAW] = normal.tube_holder(tube, tubes, cos)
        kt = mindlin_coefficient(r_eff[row], g_eff[row])
        gt = ratio_g * tube[PARAM_TSUJI]
        mu = c.mu_steel_guide
        if tubes > 1:  # the tangential laws of one tube, summed over the holder's
            kt, gt, mu = fkt * kt, fgt * gt, fmu * mu
        params[row, LAW_MINDLIN:] = (kt, gt, mu)
    for a in (radius, mass, inertia, material, body_i, body_j, kind, role, r_eff, e_eff, g_eff,
              m_eff, law, params):
        a.flags.writeable = False
    return Assembly(radius=radius, mass=mass, inertia=inertia, material=material,
                    materials=tuple(materials), body_i=body_i, body_j=body_j, kind=kind,
                    role=role, r_eff=r_eff, e_eff=e_eff, g_eff=g_eff, m_eff=m_eff,
                    law=law, params=params)


def _role_law(scene: Scene, role: str):
    """(the normal law's twin of ``role``, its yield pressure or None where it needs none)."""
    law = LAWS[scene.contact.law(role)]
    return law, (yield_pressure(scene, role) if law.needs_yield_pressure else None)


def chain_path(x: Assembly) -> float:
    """m from the striker's face to the last bead's centre: R_1 + the sum of R_i + R_i+1."""
    r = float(x.radius[1])
    if x.uniform:
        return 2 * r * (x.count - 1) + r
    beads = x.radius[1:]
    return r + math.fsum((beads[:-1] + beads[1:]).tolist())


def contact_positions(scene: Scene) -> np.ndarray:
    """m along the chain of each contact c = 0..N from contact 0 (the striker's face on bead
    1): contact c - 1 and c are bead c's two ends, a diameter 2 R_c apart."""
    radii = np.array(bead_values(scene.beads.radius, scene.beads.count), dtype=float)
    return np.concatenate(([0.0], np.cumsum(2.0 * radii)))


# --- the named contacts of a uniform chain (docs, tests, the derived values) -----------------


def bead_bead_hertz(scene: Scene) -> float:
    """A of beads 1 and 2 (of every pair in a uniform chain; of bead 1 on its twin if alone)."""
    b = scene.beads
    r, r2 = bead_value(b.radius, 1), bead_value(b.radius, min(2, b.count))
    m, m2 = bead_value(b.material, 1), bead_value(b.material, min(2, b.count))
    return hertz_coefficient(effective_radius(r, r2), effective_modulus(m, m2))


def bead_striker_hertz(scene: Scene) -> float:
    return float(assemble(scene).params[0, LAW_HERTZ_A])


def bead_sensor_hertz(scene: Scene) -> float:
    """A_w: the last-bead / sensor coefficient used by the transmitted energy."""
    x = assemble(scene)
    return float(x.params[x.count, LAW_HERTZ_A])


def bead_guide_hertz(scene: Scene) -> float:
    """B = (4/3) sqrt(lambda R) E' for bead 1's sphere-on-cylinder contact, one tube's."""
    x = assemble(scene)
    row = x.count + 1
    return hertz_coefficient(x.r_eff[row], x.e_eff[row])


def bead_bead_mindlin(scene: Scene) -> float:
    """K / sqrt(delta) = 8 sqrt(R_ij) G_ij for two beads (the first pair)."""
    b = scene.beads
    r, m = bead_value(b.radius, 1), bead_value(b.material, 1)
    r2, m2 = bead_value(b.radius, min(2, b.count)), bead_value(b.material, min(2, b.count))
    return mindlin_coefficient(effective_radius(r, r2), effective_shear_modulus(m, m2))


def bead_flat_mindlin(scene: Scene, flat: Material) -> float:
    """K / sqrt(delta) for bead 1 on a flat face (striker or sensor): R_ij = R."""
    return mindlin_coefficient(bead_value(scene.beads.radius, 1),
                               effective_shear_modulus(bead_value(scene.beads.material, 1),
                                                       flat))


def bead_guide_mindlin(scene: Scene) -> float:
    """K / sqrt(delta) = 8 sqrt(lambda R) G' for bead 1's sphere-on-cylinder contact."""
    x = assemble(scene)
    row = x.count + 1
    return mindlin_coefficient(x.r_eff[row], x.g_eff[row])
