# 3D boxes with fixed Lz and growing Lx = Ly (paper fig. 12: <x_min> ~ L^-4/3 ~ N^-2/3, P0 ~ N^-0.3).
scene: ../picard3d_slab.yaml
set: {driver.avalanches: 3000, driver.transient_strain: 20.0}
grid:
  lattice.shape: [[8, 8, 8], [16, 16, 8], [32, 32, 8]]
  seed: [1, 2]
output_dir: runs/fss_aspect_lxy_small
jobs: 2
