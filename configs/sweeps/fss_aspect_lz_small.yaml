# 3D boxes with fixed Lx = Ly and growing Lz (paper fig. 11, Lx = Ly = 64, Lz = 8..384: <x_min> ~ Lz^-1,
# P0 nearly constant). Small version; long transient (3D drift); exact scheme (the default).
scene: ../picard3d_slab.yaml
set: {driver.avalanches: 3000, driver.transient_strain: 60.0}
grid:
  lattice.shape: [[16, 16, 4], [16, 16, 8], [16, 16, 16]]
  seed: [1, 2]
output_dir: runs/fss_aspect_lz_small
jobs: 2
