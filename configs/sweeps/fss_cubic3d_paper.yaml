# Cubic-symmetric 3D kernel with soft axes (synthetic, the second symmetrization) up to N = 32^3, 3 seeds,
# 10^4 steady-state avalanches, transient strain 80 (as the 3D Eshelby kernel, whose soft lines it keeps).
scene: ../cubic3d.yaml
set: {driver.avalanches: 10000, driver.transient_strain: 80.0}
grid:
  lattice.shape: [[8, 8, 8], [12, 12, 12], [16, 16, 16], [24, 24, 24], [32, 32, 32]]
  seed: [1, 2, 3]
output_dir: runs/fss_cubic3d_paper
jobs: 2
