# The L = 512 points of the prepared 2D Picard campaign (fss_picard2d_prepared.yaml, L = 64-256): the same scene,
# prepared by a quench from flow, so the loaded strain before the measurement does not grow with L (a cold start
# needs about 0.17 L, i.e. 90 at L = 512). Kept apart for its cost (measured per run in docs/paper_results.md);
# the run records join those of L <= 256 in docs/figures/records/fss_picard2d_prepared:
#   ep sweep configs/sweeps/fss_picard2d_prepared_512.yaml       # resumable: rerun after an interruption
#   ep fss runs/fss_picard2d_prepared_512 --save-records docs/figures/records/fss_picard2d_prepared
scene: ../picard2d.yaml
set:
  driver.avalanches: 10000
  driver.transient_strain: 3.0
  driver.transient_all_yielded: true
  driver.prepare: {name: flow, rate: 0.1, strain: 5.0}
grid:
  lattice.shape: [[512, 512]]
  seed: [1, 2, 3]
output_dir: runs/fss_picard2d_prepared_512
jobs: 1
