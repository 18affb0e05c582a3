# The 48^3 point of fss_picard3d_paper.yaml (L = 8...32: the same scene and overrides, transient strain 80 from a
# cold start: the 2D preparation does not shorten the 3D transient, docs/paper_results.md), run as its own
# campaign, its seeds over sessions (resumable: rerun after an interruption). Its run records go to
# docs/figures/records/fss_picard3d_48_paper/ and extend the campaign's stored summary:
#   ep sweep configs/sweeps/fss_picard3d_48_paper.yaml
#   python docs/figures/collect_paper_summary.py configs/sweeps/fss_picard3d_48_paper.yaml --records \
#       --extend fss_picard3d_paper
# numerics.max_work raised: from the cold start at 48^3 the first avalanches keep 150-170 sites active at once
# (the exact scheme's active block is diagonalized at every event), which the default 1e10 refuses.
scene: ../picard3d.yaml
set: {driver.avalanches: 10000, driver.transient_strain: 80.0, numerics.scheme: exact, numerics.max_work: 1.0e+13}
grid:
  lattice.shape: [[48, 48, 48]]
  seed: [1, 2, 3]
output_dir: runs/fss_picard3d_48_paper
jobs: 1
