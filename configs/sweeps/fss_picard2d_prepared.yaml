# The 2D Picard finite-size scaling of fss_picard2d_paper.yaml (10^4 steady-state avalanches, 3 seeds), prepared
# by a quench from flow (driver.prepare: a strain of 5 at the strain rate 0.1, relaxed at zero rate) instead of a
# cold start with a transient of 60: after the preparation the measurement starts once a loaded strain of 3 has
# passed and every site has yielded again since the preparation (transient_all_yielded): a further 5.4-7.7 at
# L = 64-256. docs/paper_results.md (The prepared steady state) compares the two campaigns:
#   python docs/figures/make_prepared_comparison.py
scene: ../picard2d.yaml
set:
  driver.avalanches: 10000
  driver.transient_strain: 3.0
  driver.transient_all_yielded: true
  driver.prepare: {name: flow, rate: 0.1, strain: 5.0}
grid:
  lattice.shape: [[64, 64], [128, 128], [256, 256]]
  seed: [1, 2, 3]
output_dir: runs/fss_picard2d_prepared
jobs: 1
