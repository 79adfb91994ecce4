# Sobol' sensitivity indices of the energy ratio and the maximum deflection at
# Delta = 40.5 mm for the light (14.1 g) and heavy (678 g) strikers, over the tolerances of
# configs/paper_scatter.yaml (D = 9 inputs). Saltelli's design (SALib), N = 64 base samples,
# first-order and total indices (no second order): N (D + 2) = 704 rows per scene, 2816
# rows, 2688 distinct runs (a straight scene ignores the offset's column), 1408 of them
# dem-fe (56 min on 2 loaded cores; the dry run estimates 25 min). `make sobol` runs it
# (resumable) and writes the indices to reports/paper_sobol (docs/uncertainty.md,
# docs/results.md). Saltelli's rows of N are the first rows of 2N, so doubling N reuses
# every run; N = 8 and N = 16 are prefixes of this design.
name: paper_sobol
offsets: [0 mm, 40.5 mm]          # the curved chain and its straight partner (the ratio)
striker:
  masses: [14.1 g, 678 g]          # the light and the heavy striker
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
  # every contact's force on every level (contact_forces): 1.31 GB of histories in all
  max_output_size: 2 GB
analysis:
  window: 1.2 ms
  arrival_at: 0.45 ms
sensitivity:
  method: sobol
  samples: 64                # Saltelli's N (a power of 2)
  second_order: false
uncertainty:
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
