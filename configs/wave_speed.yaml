# The solitary wave's speed against its amplitude (issue 24 item 2; docs/results.md): a long
# straight chain of 80 of the paper's steel beads, without gravity (no preload: Nesterenko's
# uncompressed chain) and without damping, struck by a 14.1 g striker (half a bead's mass:
# one compact solitary wave) at seven impact speeds from 0.03 to 0.5 m/s, evenly spaced in
# log: leading-pulse amplitudes from 6.8 N to 199 N, a factor 29, every contact elastic
# (yield_onset_ratio at most 0.94; faster strikers pass the onset of yield of 440C). Each
# run's wave_speed_m_s and wave_amplitude_N (the leading pulse fitted over contacts 5-75)
# against Nesterenko's V_s: the report's wave_speed figure. chain1d, 7 runs, a few seconds.
# Run: granchain sweep configs/wave_speed.yaml; granchain report results/wave_speed.h5.
name: wave_speed
offsets: [0 mm]
striker:
  masses: [14.1 g]
  diameter: 19.1 mm
  impact_velocity: 0.443 m/s   # the matrix axis below wins
  material: steel_440c
beads:
  count: 80
  radius: 9.53 mm
  mass: 28.2 g
  material: steel_440c
sensor:
  material: steel_440c
materials:
  steel_440c: {youngs_modulus: 200 GPa, poisson_ratio: 0.28, density: 7800 kg/m^3}
contact:
  alpha_n: 0
gravity: 0 m/s^2
solver:
  model: chain1d
  integrator: verlet
  dt: auto
  t_end: auto
  sample_rate: 1 MHz
matrix:
  striker.impact_velocity: {logspace: [0.03 m/s, 0.5 m/s, 7]}
