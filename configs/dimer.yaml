# A straight dimer chain: 20 beads alternating 9.53 mm and 4.76 mm steel spheres (a two-bead
# periodic cell, docs/model.md section 17), each mass from the density, in rigid guides; the
# paper's striker masses 14.1 g - 56.5 g from 1 cm. Runs in about a minute on chain1d.
name: dimer
offsets: [0 mm]
striker:
  masses: [14.1 g, 28.2 g, 56.5 g]
  diameter: 19.1 mm
  drop_height: 1 cm
  material: steel_440c
beads:
  count: 20
  radius: {repeat: [9.53 mm, 4.76 mm]}
  material: steel_440c  # mass: not given, rho (4/3) pi R^3 per bead (28.3 g, 3.5 g)
sensor:
  material: steel_440c
contact:
  alpha_n: {bead_bead: 0.01, bead_guide: 0.01}
  friction: {bead_bead: 0.099, bead_guide: 0.04}
solver:
  model: auto
  t_end: auto
