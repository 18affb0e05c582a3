# Cubic-symmetric 3D kernel with soft axes (synthetic, the second symmetrization), 3 seeds, 10^4 steady-state
# avalanches. Its transient is long: from a cold start the plastic strain stays in a band of one or two whole
# planes until a strain of ~100-200 at L = 12-16 (docs/paper_results.md, "Symmetrized 3D kernels"), so the
# transient strain is 300, and the largest box is 24^3. 32^3 is its own sweep, fss_cubic3d_32_paper.yaml (about
# an hour per run; the same transient is ample there: the avalanche rate per unit strain is flat from ~80).
scene: ../cubic3d.yaml
set: {driver.avalanches: 10000, driver.transient_strain: 300.0}
grid:
  lattice.shape: [[8, 8, 8], [12, 12, 12], [16, 16, 16], [24, 24, 24]]
  seed: [1, 2, 3]
output_dir: runs/fss_cubic3d_paper
jobs: 2
