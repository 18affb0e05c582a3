# The 32x32x64 point of fss_aspect_lz_paper.yaml (same scene and overrides), run as its own campaign: its runs
# did not finish in the session that ran the other boxes, and each session starts without the earlier .h5
# files; docs/figures/collect_paper_summary.py --extend fss_aspect_lz_paper joins it to the stored summary.
scene: ../picard3d_slab.yaml
set: {driver.avalanches: 10000, driver.transient_strain: 80.0, numerics.scheme: exact}
grid:
  lattice.shape: [[32, 32, 64]]
  seed: [1, 2, 3]
output_dir: runs/fss_aspect_lz_64_paper
jobs: 1
