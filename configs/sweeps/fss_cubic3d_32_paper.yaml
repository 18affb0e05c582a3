# The 32^3 point of fss_cubic3d_paper.yaml (same scene and overrides), run as its own campaign: a run of the
# cubic-symmetric soft-axes kernel at 32^3 costs about an hour on one core, and the smaller sizes' summary is
# already stored (docs/figures/paper_results.json); docs/figures/make_paper_table.py joins the two.
scene: ../cubic3d.yaml
set: {driver.avalanches: 10000, driver.transient_strain: 300.0}
grid:
  lattice.shape: [[32, 32, 32]]
  seed: [1, 2, 3]
output_dir: runs/fss_cubic3d_32_paper
jobs: 1
