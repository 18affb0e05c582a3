# The 128x128x4 point of fss_aspect_lxy_paper.yaml (same scene and overrides), run as its own campaign: a run
# costs hours on one core; docs/figures/collect_paper_summary.py --extend fss_aspect_lxy_paper joins it to the
# stored summary of the smaller slabs.
scene: ../picard3d_slab.yaml
set: {driver.avalanches: 10000, driver.transient_strain: 80.0, numerics.scheme: exact}
grid:
  lattice.shape: [[128, 128, 4]]
  seed: [1, 2, 3]
output_dir: runs/fss_aspect_lxy_128_paper
jobs: 1
