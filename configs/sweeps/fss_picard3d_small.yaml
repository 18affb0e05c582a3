# 3D cubic boxes (paper fig. 9-10: <x_min> ~ N^-7/9, P0 ~ N^-2/9), small sizes.
scene: ../picard3d.yaml
# <x_min> drifts down for tens of units of strain (at 12^3 it settles after ~60): transient 80.
# Integrated by the default exact scheme (no dt bias: docs/performance.md).
set: {driver.avalanches: 4000, driver.transient_strain: 80.0}
grid:
  lattice.shape: [[8, 8, 8], [12, 12, 12], [16, 16, 16], [20, 20, 20]]
  seed: [1, 2, 3]
output_dir: runs/fss_picard3d_small
jobs: 2
