# 3D boxes with fixed Lz and growing Lx = Ly (paper fig. 12, Lz = 64, Lx = Ly = 16..512: <x_min> ~ L^-4/3
# ~ N^-2/3, P0 ~ N^-0.3). Small version with Lz = 4; long transient (3D drift); exact scheme (the default).
scene: ../picard3d_slab.yaml
set: {driver.avalanches: 3000, driver.transient_strain: 60.0}
grid:
  lattice.shape: [[8, 8, 4], [16, 16, 4], [32, 32, 4]]
  seed: [1, 2]
output_dir: runs/fss_aspect_lxy_small
jobs: 2
