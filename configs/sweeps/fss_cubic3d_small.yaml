# Cubic-symmetric 3D kernel with soft axes (synthetic, the second symmetrization): does <x_min> ~ N^-2/3 appear?
# Transient strain 300: the plastic strain stays in a band of whole planes for a strain of ~100-200 at L = 12-16.
scene: ../cubic3d.yaml
set: {driver.avalanches: 4000, driver.transient_strain: 300.0}
grid:
  lattice.shape: [[8, 8, 8], [12, 12, 12], [16, 16, 16]]
  seed: [1, 2, 3]
output_dir: runs/fss_cubic3d_small
jobs: 2
