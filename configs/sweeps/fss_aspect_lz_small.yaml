# 3D boxes with fixed Lx = Ly and growing Lz (paper fig. 11: <x_min> ~ Lz^-1, P0 nearly constant).
scene: ../picard3d_slab.yaml
set: {driver.avalanches: 3000, driver.transient_strain: 20.0}
grid:
  lattice.shape: [[16, 16, 4], [16, 16, 8], [16, 16, 16], [16, 16, 32]]
  seed: [1, 2]
output_dir: runs/fss_aspect_lz_small
jobs: 2
