# The space-time diagram of docs/results.md (issue 24 item 3): configs/paper.yaml's heaviest
# striker (678 g) on the straight chain (Delta = 0, chain1d) and at the largest offset
# (Delta = 40.5 mm, dem-fe); every level stores every contact's force (contact_forces,
# contacts 0..21). Every value but the name is the paper's (configs/paper.yaml).
# Run: granchain sweep configs/space_time.yaml; granchain report results/space_time.h5
# (its space_time figure), or granchain plot results/space_time.h5 RUN RUN --space-time.
name: space_time
offsets: [0 mm, 40.5 mm]
striker:
  masses: [678 g]
  diameter: 19.1 mm
  drop_height: 1 cm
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
  shape: sine
  elements: auto
  rigid: false
  mass_matrix: lumped
  rayleigh_alpha: 0
  rayleigh_beta: 0
  bottom_fixed: [axial, lateral, rotation]
  top_fixed: [lateral]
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
