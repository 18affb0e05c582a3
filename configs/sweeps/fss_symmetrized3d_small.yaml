# Symmetrized (synthetic) 3D kernel: the paper's open prediction <x_min> ~ N^-2/3.
scene: ../symmetrized3d.yaml
# Integrated by the default exact scheme (no dt bias: docs/performance.md).
set: {driver.avalanches: 4000, driver.transient_strain: 40.0}
grid:
  lattice.shape: [[8, 8, 8], [12, 12, 12], [16, 16, 16]]
  seed: [1, 2, 3]
output_dir: runs/fss_symmetrized3d_small
jobs: 2
