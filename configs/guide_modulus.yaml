# The guide modulus as an axis (issue 16): the paper's experiment (configs/paper.yaml, every
# other value as there) with the PTFE guides' Young's modulus swept over a decade, 0.15 to
# 1.5 GPa in 5 values evenly spaced in log (0.15, 0.267, 0.474, 0.844, 1.5 GPa; the paper's
# 0.46 GPa lies between the middle two), at three offsets and for a light, a middle and the
# heaviest striker: 3 x 3 x 5 = 45 runs (15 straight chain1d runs, one per modulus, each the
# straight partner of its curved runs in the energy ratio; 30 dem-fe runs), about a minute on
# two workers. The modulus stands for the guides' stiffness in both roles it has: the tubes'
# bending (the guide's first mode moves as sqrt(E)) and the bead-on-tube Hertz contact.
# Run: granchain sweep configs/guide_modulus.yaml; report against the modulus with
# granchain report results/guide_modulus.h5 --x materials.ptfe.youngs_modulus.
name: guide_modulus
offsets: [0 mm, 24.1 mm, 40.5 mm]
striker:
  masses: [14.1 g, 113 g, 678 g]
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
  # ptfe's youngs_modulus is the matrix axis below (the axis wins; 0.46 GPa without it)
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
matrix:
  # logspace: n values from lo to hi evenly spaced in log (the values, not exponents)
  materials.ptfe.youngs_modulus: {logspace: [0.15 GPa, 1.5 GPa, 5]}
