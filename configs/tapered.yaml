# A straight tapered chain: 20 steel spheres, bead 1 (at the striker) 9.53 mm, each next one
# 0.95 times the one before (bead 20: 3.6 mm), each mass from the density, in rigid guides
# (docs/model.md section 17): a tapered chain spreads the impulse over a train of pulses
# and lowers the wall's peak force. The paper's striker masses 14.1 g - 56.5 g from 1 cm.
name: tapered
offsets: [0 mm]
striker:
  masses: [14.1 g, 28.2 g, 56.5 g]
  diameter: 19.1 mm
  drop_height: 1 cm
  material: steel_440c
beads:
  count: 20
  radius: {taper: 0.95, first: 9.53 mm}
  material: steel_440c
sensor:
  material: steel_440c
solver:
  model: auto
  t_end: auto
