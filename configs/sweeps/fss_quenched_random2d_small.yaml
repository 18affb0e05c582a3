# Quenched random kernel (paper appendix B: theta = 1, P0 ~ <x_min> ~ N^-1/2), 2D; compare with the 3D sweep at equal N.
scene: ../quenched_random2d.yaml
set: {driver.avalanches: 4000, driver.transient_strain: 10.0}
grid:
  lattice.shape: [[16, 16], [32, 32], [64, 64]]
  seed: [1, 2, 3]
output_dir: runs/fss_quenched_random_small2d
jobs: 2
