# configs/calibrated.yaml: written by benchmarks/validation_study.py --steps calibrate from
# configs/rig.yaml in two granchain calibrate stages (docs/validation.md, "c. The calibration"):
#   stage 1 (the straight chain's data): contact.alpha_n.steel_steel = 0.04632 ± 0.0069
#   stage 2 (below, from results/validation/rig-straight-fit.yaml = rig.yaml with stage 1's value):
# Calibrated by granchain 0.1.0 calibrate (2026-12-24 08:36 UTC) from results/validation/rig-straight-fit.yaml
# against tests/data/yang2012_measured.csv: bounded least squares (trf) on 12 residuals in standard
# uncertainties, finite-difference step 0.05 (relative); cost 166.2 -> 14.67, chi^2/dof 2.93.
# Fitted (standard errors from the Jacobian at the solution, not scaled):
#   guides.top_slide_force = 30.9277 N ± 5.1 N (bounds 1 N - 100 N)
#   materials.ptfe_viscoelastic.loss_factor = 0.05 ± 0.047 (bounds 0.05 - 0.15) at a bound
# Below: the original config with the fitted keys set.
# The full model of the rig of Yang, Dunatunga & Daraio (2012): the paper's model
# (configs/paper.yaml, whose values every key not named here keeps) plus the mechanisms of the
# real rig that the paper's model leaves out (docs/model.md sections 2.5, 2.6, 6.5, 14-16),
# each at its documented typical value. Nothing here is fitted to a measurement
# (docs/validation.md, "The study").
#
# The config refuses a top plate with viscoelastic guides (docs/model.md section 16.1): this
# model keeps the viscoelastic guides and the top slider, and leaves the plate out, because
#   * the viscoelastic loss is a documented material property with typical values
#     (ptfe_viscoelastic, section 14.2) and the paper names it as the likely cause of its
#     model's misses; the plate's mass, inertia and linkage stiffnesses have no documented
#     value at all (the paper gives only "a custom-made linkage structure");
#   * the plate's limit of a stiff linkage is the paper's own top fixity (top_fixed: lateral),
#     which this model keeps; the plate's effect is studied on its own from the paper's model.
name: calibrated  # calibrated
offsets: [0 mm, 11.4 mm, 24.1 mm, 40.5 mm]
striker:
  masses: [14.1 g, 21.2 g, 28.2 g, 35.3 g, 42.3 g, 49.4 g, 56.5 g, 113 g, 226 g, 339 g,
           452 g, 565 g, 678 g]
guides:
  # four tubes at the corners of a square: two per side at +-45 deg (section 15)
  tubes_per_side: 2
  tube_angle: 45 deg
  # PTFE as a constant-loss solid, tan delta 0.1 over 1 Hz - 10 kHz, E' = 0.46 GPa at 10 Hz
  # (section 14.2: typical values, +-0.05 on the loss factor)
  material: ptfe_viscoelastic
  # a friction-limited top slider along the guides (section 16.2). No value is documented:
  # 5 N is an assumed order of magnitude (a steel linkage, friction coefficient 0.1-0.2, held
  # by a few tens of newtons), the value of issue 15's mechanism scenes (tests/scenes.py)
  top_slide_force: 30.9276650973509 N  # calibrated (was 5 N)
contact:
  # steel on PTFE: restitution 0.6-0.9 typical, its middle e = 0.75 is alpha_n = 0.217
  # (section 2.5); steel on steel keeps the paper's 0.01
  alpha_n: {steel_steel: 0.04632, steel_guide: 0.217}  # steel_steel fitted to the straight chain (docs/validation.md)
sensor:
  # PCB 208C class values (section 2.6, configs/sensor_208c.yaml)
  material: steel_440c
  stiffness: 1 kN/um
  cap_mass: 5.2 g
analysis:
  # what a piezoelectric transducer reads: the crystal's force through the signal
  # conditioning's band, the static preload drained away (section 6.5)
  signal: transducer
  sensor_bandwidth: 36 kHz
  preload: subtract
materials:
  ptfe_viscoelastic:
    loss_factor: 0.0500000421260997  # calibrated (was 0.1)
