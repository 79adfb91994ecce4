# The paper's model (configs/paper.yaml's values for every key not named here) in the
# four-tube holder in three dimensions (docs/model.md section 15.11): the dem3d-fe level.
# Each tube is its own 3-D beam, free to bend, twist and spread out of the bending plane,
# and the beads are free to leave it. The chain starts with a 1 um half-sine out of the
# plane (beads.out_of_plane): a symmetric holder keeps a symmetric chain in its plane to
# round-off, so an out-of-plane instability shows only from an imperfection, whose growth
# the summary reports (out_of_plane_growth). The light and the heavy striker, straight and
# at the paper's largest offset.
#
#   granchain sweep configs/holder3d.yaml && granchain report results/holder3d.h5
name: holder3d
offsets: [0 mm, 40.5 mm]
striker:
  masses: [14.1 g, 678 g]
guides:
  tubes_per_side: 2
  tube_angle: 45 deg
  out_of_plane: free
beads:
  out_of_plane:
    amplitude: 1 um
    mode: 1
