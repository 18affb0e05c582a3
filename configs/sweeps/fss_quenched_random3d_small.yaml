# Quenched random kernel (paper appendix B: theta = 1, P0 ~ <x_min> ~ N^-1/2), 3D at the N of the 2D sweep (256, 1024, 4096).
scene: ../quenched_random3d.yaml
set: {driver.avalanches: 4000, driver.transient_strain: 10.0}
grid:
  lattice.shape: [[8, 8, 4], [16, 8, 8], [16, 16, 16]]
  seed: [1, 2, 3]
output_dir: runs/fss_quenched_random_small3d
jobs: 2
