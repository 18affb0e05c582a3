# Paper-scale finite-size scaling of the 2D Picard model (paper figs. 6-8): L = 16..256, 3 seeds, 10^4
# steady-state avalanches per run, the default (exact) scheme. The transient is a loaded strain of 60: from
# a cold start the plastic strain first runs in bands along the kernel's soft directions, and every site
# has yielded at least once only after a strain that grows about linearly with L (11 at L = 64, 21 at
# L = 128: docs/figures/make_transient_2d.py, docs/paper_results.md); 60 is about 1.5x what L = 256 needs.
# L = 512 needs a transient of about 80 or more (about 9 CPU-h per run): fss_picard2d_512_paper.yaml.
# Check the steady state in ep fss: never_yielded_max 0, xmin_drift_max small, xmin_seed_chi2 ~ 1.
scene: ../picard2d.yaml
set: {driver.avalanches: 10000, driver.transient_strain: 60.0, driver.prepare: null, driver.transient_all_yielded: false}  # a cold start
grid:
  lattice.shape: [[16, 16], [32, 32], [64, 64], [128, 128], [256, 256]]
  seed: [1, 2, 3]
output_dir: runs/fss_picard2d_paper_t60
jobs: 2
