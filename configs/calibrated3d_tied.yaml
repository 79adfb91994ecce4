# configs/calibrated3d_tied.yaml: written by benchmarks/validation_study3d.py --steps calibrate --holder tied from
# configs/rig3d.yaml in two granchain calibrate stages (docs/validation.md, "f. The study in three dimensions"):
#   stage 1 (the straight chain's data): contact.alpha_n.steel_steel = 0.04248 ± 0.0072
#   stage 2 (below, from results/validation/3d/tied/rig3d-straight-fit.yaml = rig3d.yaml with one tie of 1e3 N/m per
#   side, its tubes free (section f.6), and stage 1's value):
# Calibrated by granchain 0.1.0 calibrate (2026-12-24 21:35 UTC) from results/validation/3d/tied/rig3d-straight-fit.yaml
# against tests/data/yang2012_measured.csv: bounded least squares (trf) on 12 residuals in standard
# uncertainties, finite-difference step 0.05 (relative); cost 139.2 -> 25.42, chi^2/dof 5.08.
# Fitted (standard errors from the Jacobian at the solution, not scaled):
#   guides.top_slide_force = 12.0408 N ± 0.58 N (bounds 1 N - 100 N)
#   guides.clearance = -9.76754e-06 m ± 3.3e-06 m (bounds -5e-05 m - 5e-05 m)
# Below: the original config with the fitted keys set.
# The full model of the rig in three dimensions (docs/model.md section 15.11; docs/validation.md,
# "f. The study in three dimensions"): configs/rig.yaml's mechanisms, every one at the same
# value, on the dem3d-fe level, plus the four-tube holder's own mechanisms that the bending
# plane cannot hold (issue 26):
#   * the tubes free to bend, twist and spread out of the bending plane, and the beads free to
#     leave it (guides.out_of_plane: free);
#   * an initial out-of-plane imperfection of the chain, so the symmetric in-plane state is
#     never assumed by accident: a 10 um half-sine (beads.out_of_plane), an assumed value far
#     inside the straightness tolerance of drawn tubing (0.010 in per foot, about 0.16 mm
#     over the chain's height); the study reports its growth (out_of_plane_growth);
#   * the holder's fit: each tube set 10 um into every bead (guides.clearance: -10 um). No
#     value is documented: an assumed snug fit within the tubes' tolerance (+-0.002 in on
#     the diameter of drawn tubing of this size, +-25 um on each tube's radius, and the
#     plates' holes' positions of the same order); the calibration fits it within +-50 um;
#   * yielding steel: Thornton's elastic-perfectly-plastic law on the steel contacts
#     (docs/model.md section 2.8), the onset of yield from hardened 440C's 0.2 % proof
#     stress, 1.9 GPa (docs/validity.md).
# Nothing here is fitted to a measurement.
name: calibrated3d_tied  # calibrated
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
  top_slide_force: 12.0408382183697 N  # calibrated (was 5 N)
  # the holder in three dimensions (above)
  out_of_plane: free
  clearance: -9.76754233920855e-06 m  # calibrated (was -1e-05 m)
  # one tie per side at mid-height, 1e3 N/m: assumed, not measured (docs/validation.md f.6)
  ties: {count: 1, stiffness: 1e3 N/m}
beads:
  out_of_plane:
    amplitude: 10 um
    mode: 1
contact:
  # steel on PTFE: restitution 0.6-0.9 typical, its middle e = 0.75 is alpha_n = 0.217
  # (section 2.5); steel on steel keeps the paper's 0.01
  alpha_n: {steel_steel: 0.04248, steel_guide: 0.217}  # steel_steel fitted to the straight chain (docs/validation.md f)
  # yielding steel (above); the bead-tube contacts stay Hertz
  normal_law: {steel_steel: thornton, steel_guide: hertz}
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
solver:
  model: dem3d-fe
