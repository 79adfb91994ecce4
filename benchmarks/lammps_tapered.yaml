# The chain of benchmarks/lammps_tapered.py (make bench-lammps), compared with LAMMPS: 12
# steel spheres, bead 1 (at the striker) 9.53 mm, each next one 0.9 times the one before,
# each mass from 440C's density, the paper's lightest striker (a flat face) at the paper's
# v0 = sqrt(2 g h), h = 1 cm, on a fixed flat sensor. LAMMPS's side has no gravity, so here
# g = 0 (no settle: every contact just touches at t = 0) and the impact speed is given.
# Pure Hertz; the script sets contact.alpha_n = 0.01 for the damped case, and solver.dt and
# sample_rate for its dt/2 and dt/4 runs.
name: lammps_tapered
offsets: [0 mm]
gravity: 0 m/s^2
striker:
  masses: [14.1 g]
  impact_velocity: 0.442944691807002 m/s
  material: steel_440c
beads:
  count: 12
  radius: {taper: 0.9, first: 9.53 mm}
  material: steel_440c
sensor:
  material: steel_440c
materials:
  steel_440c: {youngs_modulus: 200 GPa, poisson_ratio: 0.28, density: 7800 kg/m^3}
contact:
  alpha_n: 0
solver:
  model: chain1d
  integrator: verlet
  settle: false
  dt: 10 ns          # LAMMPS's timestep
  sample_rate: 10 MHz  # a sample every 10 steps, as LAMMPS's fix print
  t_end: 1.2 ms      # the wave has crossed the chain and its first wall peak has passed
