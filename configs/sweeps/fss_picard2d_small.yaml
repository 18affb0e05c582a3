# Finite-size scaling of the 2D Picard model on small lattices (a quick version of paper figs. 6-8).
# ep sweep configs/sweeps/fss_picard2d_small.yaml && ep fss runs/fss_picard2d_small --plot fss2d.png
scene: ../picard2d.yaml
# Transient 30: every site has yielded at least once after a loaded strain of about 21 at L = 128 (11 at
# L = 64; docs/figures/make_transient_2d.py); a transient of 3 left 30 % of the L = 128 lattice unyielded.
set: {driver.avalanches: 4000, driver.transient_strain: 30.0, driver.prepare: null, driver.transient_all_yielded: false}   # a cold start; scheme: the default (exact)
grid:
  lattice.shape: [[16, 16], [32, 32], [64, 64], [128, 128]]
  seed: [1, 2, 3]
output_dir: runs/fss_picard2d_small
jobs: 2
