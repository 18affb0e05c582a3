# The L = 512 (and 1024) points of the 2D Picard campaign (fss_picard2d_paper.yaml), kept apart for their
# cost: the transient must grow with L (every site yields at least once only after a loaded strain of about
# 0.17 L: docs/paper_results.md), so L = 512 gets 120 and costs about 14 CPU-h per run on one core at the
# measured 7 min per unit of strain; L = 1024 would need about 240 and ~10x the cost per unit strain.
# A longer transient is a new scene, so these runs have their own output_dir and ep fss is run on both
# directories' summaries separately.
scene: ../picard2d.yaml
set: {driver.avalanches: 10000, driver.transient_strain: 120.0, driver.prepare: null, driver.transient_all_yielded: false}  # a cold start
grid:
  lattice.shape: [[512, 512]]
  seed: [1, 2, 3]
output_dir: runs/fss_picard2d_512_paper
jobs: 2
