# Reduced matrix for CI: light, bead-mass and heavy strikers on a straight chain.
name: smoke
offsets: [0 mm]
striker:
  masses: [14.1 g, 28.2 g, 678 g]
