# The paper's matrix (configs/paper.yaml: 4 offsets x 13 strikers) with plausible
# tolerances on the experiment's inputs: an ensemble of 8 scrambled Sobol' samples per scene
# (52 x 8 = 416 runs; the paper repeated each measurement five times). Sample k of every
# scene draws the same unit-cube row (common random numbers), so the energy ratio is formed
# per sample over the straight partner's sample k, then summarized (docs/uncertainty.md).
# About 30-60 min on 2 cores (312 dem-fe runs of 3-6 s each); resumable.
name: paper_scatter
offsets: [0 mm, 11.4 mm, 24.1 mm, 40.5 mm]
striker:
  masses: [14.1 g, 21.2 g, 28.2 g, 35.3 g, 42.3 g, 49.4 g, 56.5 g, 113 g, 226 g, 339 g,
           452 g, 565 g, 678 g]
  diameter: 19.1 mm
  drop_height: 1 cm          # v0 = sqrt(2 g h) = 0.443 m/s
  material: steel_440c
beads:
  count: 21
  radius: 9.53 mm
  mass: 28.2 g
  material: steel_440c
sensor:
  material: steel_440c
guides:
  material: ptfe
  radius: 6.35 mm
  shape: sine                # x(y) = Delta sin(pi y / H)
  elements: auto             # per guide: 3 (N - 1) = 60 (docs/accuracy.md)
  rigid: false
  mass_matrix: lumped
  rayleigh_alpha: 0          # the paper used no structural damping
  rayleigh_beta: 0
  bottom_fixed: [axial, lateral, rotation]   # clamped to the bottom plate
  top_fixed: [lateral]                       # top linkage: free along the guide and in rotation
materials:
  steel_440c: {youngs_modulus: 200 GPa, poisson_ratio: 0.28, density: 7800 kg/m^3}
  ptfe: {youngs_modulus: 0.46 GPa, poisson_ratio: 0.46, density: 4302 kg/m^3}
contact:
  alpha_n: 0.01
  alpha_t_ratio: 10
  friction: {steel_steel: 0.099, steel_guide: 0.04}
  sphere_cylinder_lambda: 0.656
gravity: 9.81 m/s^2
solver:
  model: auto
  integrator: verlet
  dt: auto
  t_end: auto
  sample_rate: 1 MHz
analysis:
  window: 1.2 ms
  arrival_at: 0.45 ms
uncertainty:
  samples: 8
  sampling: sobol
  seed: 16
  inputs:                      # tolerances and their sources: docs/uncertainty.md
    striker.drop_height: {normal: [nominal, 0.5 mm]}          # hand-set 1 cm release
    striker.masses: {normal: [nominal, 0.2 %]}                # 3 significant digits
    beads.radius: {normal: [nominal, 2.5 um]}                 # grade-25 precision balls
    beads.mass: {normal: [nominal, 0.1 %]}                    # 28.2 g, 3 significant digits
    materials.ptfe.youngs_modulus: {lognormal: [nominal, 10 %]}  # 0.4-0.6 GPa PTFE
    contact.friction.steel_guide: {uniform: [0.03, 0.06]}     # PTFE on steel
    contact.friction.steel_steel: {uniform: [0.08, 0.12]}     # hardened steel on steel
    contact.alpha_n: {lognormal: [nominal, 30 %]}             # the paper's fitted damping
    offsets: {normal: [nominal, 0.5 mm]}                      # guide holder placement
