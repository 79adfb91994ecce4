# The paper's chain struck by a steel ball (issue 24 item 5; docs/results.md): the 28.2 g
# striker as a sphere of the beads' 9.53 mm radius (one more bead, 7778 kg/m^3: steel),
# dropped from 1 cm onto the straight chain and the most curved one, against the paper's
# flat-faced 28.2 g cylinder. The ball's contact with bead 1 is a sphere-sphere Hertz
# contact, R* = R_s R_1 / (R_s + R_1) = R_1 / 2 (docs/model.md, "The spherical striker").
# 2 runs, chain1d and dem-fe, about 10 s. Run: granchain sweep configs/spherical_striker.yaml;
# granchain report results/spherical_striker.h5.
name: spherical_striker
offsets: [0 mm, 40.5 mm]
striker:
  masses: [28.2 g]
  shape: sphere
  radius: 9.53 mm            # a bead: 28.2 g / (4/3 pi R^3) = 7778 kg/m^3, steel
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
