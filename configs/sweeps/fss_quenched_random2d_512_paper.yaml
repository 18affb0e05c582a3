# The N = 512^2 = 262144 point of fss_quenched_random2d_paper.yaml (same scene and overrides: transient 10,
# 3 seeds x 10^4 measured avalanches, the exact scheme: the random kernel does not decay, so the local scheme
# does not apply), run as its own campaign: a run costs hours on one core, so its seeds run over sessions.
# Its run records go to docs/figures/records/fss_quenched_random2d_512_paper/ and extend the stored summary:
#   ep sweep configs/sweeps/fss_quenched_random2d_512_paper.yaml     # resumable: rerun after an interruption
#   python docs/figures/collect_paper_summary.py configs/sweeps/fss_quenched_random2d_512_paper.yaml \
#       --records --extend fss_quenched_random2d_paper
scene: ../quenched_random2d.yaml
set: {driver.avalanches: 10000, driver.transient_strain: 10.0, numerics.scheme: exact}
grid:
  lattice.shape: [[512, 512]]
  seed: [1, 2, 3]
output_dir: runs/fss_quenched_random2d_512_paper
jobs: 1
