# The control of noise_pinned_paper.yaml: the same steady states (2D Picard, transient strain 60, 10^4
# avalanches, 3 seeds) with 16 free test sites (configs/mechanical_noise2d.yaml, sites: 16, nothing pinned),
# so that docs/figures/make_mechanical_noise_pinned.py can tell what pinning changes from what the steady
# state changes (the earlier free-site runs of docs/mechanical_noise.md had a transient strain of 3).
scene: ../mechanical_noise2d.yaml
set: {driver.transient_strain: 60.0, driver.avalanches: 10000}
grid:
  lattice.shape: [[64, 64], [128, 128]]
  seed: [1, 2, 3]
output_dir: runs/noise_free_paper
jobs: 1
