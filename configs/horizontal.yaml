# The paper's straight chain laid horizontal and precompressed (issue 24 item 5; docs/model.md
# sections 22 and 23; docs/results.md): 21 of the paper's steel beads between rigid rods,
# gravity_angle 90 deg (gravity across the chain: no preload from the beads' weight), a
# steady force held on bead 1 towards the sensor through the whole run (a spring-loaded
# plunger; 0, 10 and 40 N: 0, 36 and 145 bead weights), struck by five of the paper's
# strikers at the paper's impact speed (0.443 m/s, its 1 cm free fall, given as a speed: a
# horizontal striker does not fall). The sensor's static force is the precompression (the
# analysis's preload, Psi-bar's baseline); the precompression stiffens the chain (its linear
# sound speed, docs/model.md section 23), so the wave arrives earlier and, for the lighter
# strikers, spreads. chain1d, 15 runs, about a minute.
# Run: granchain sweep configs/horizontal.yaml; granchain report results/horizontal.h5.
name: horizontal
offsets: [0 mm]
gravity_angle: 90 deg
striker:
  masses: [14.1 g, 28.2 g, 56.5 g, 113 g, 226 g]
  diameter: 19.1 mm
  impact_velocity: 0.443 m/s
  precompression: 10 N   # the matrix axis below wins
  material: steel_440c
beads:
  count: 21
  radius: 9.53 mm
  mass: 28.2 g
  material: steel_440c
sensor:
  material: steel_440c
materials:
  steel_440c: {youngs_modulus: 200 GPa, poisson_ratio: 0.28, density: 7800 kg/m^3}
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
matrix:
  striker.precompression: [0 N, 10 N, 40 N]
