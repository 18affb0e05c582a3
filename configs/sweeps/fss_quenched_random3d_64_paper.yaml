# The N = 64^3 = 262144 point of fss_quenched_random3d_paper.yaml (same scene and overrides: transient 10, 3 seeds
# x 10^4 measured avalanches, the exact scheme), run as its own campaign: the 3D partner of
# fss_quenched_random2d_512_paper.yaml at the same N (a random kernel knows no dimension). Its run records go to
# docs/figures/records/fss_quenched_random3d_64_paper/ and extend the stored summary:
#   ep sweep configs/sweeps/fss_quenched_random3d_64_paper.yaml     # resumable: rerun after an interruption
#   python docs/figures/collect_paper_summary.py configs/sweeps/fss_quenched_random3d_64_paper.yaml \
#       --records --extend fss_quenched_random3d_paper
# Seeds 2 and 3 were run with driver.avalanches 10000 and lengthened to 20000 from their ends (ep sweep does that
# when the count is raised: docs/cluster.md): seed 2's stress halves differed by 3.4 errors at 10^4 and agree at
# 2*10^4. Seed 1 has 10^4 (its run file was lost with a machine before the count was raised; its record is kept).
scene: ../quenched_random3d.yaml
set: {driver.avalanches: 20000, driver.transient_strain: 10.0, numerics.scheme: exact}
grid:
  lattice.shape: [[64, 64, 64]]
  seed: [1, 2, 3]
output_dir: runs/fss_quenched_random3d_64_paper
jobs: 1
