# The L = 1024 points of the prepared 2D Picard campaign (fss_picard2d_prepared.yaml, L = 64-256, and
# fss_picard2d_prepared_512.yaml): the same scene, prepared by a quench from flow, run with the local scheme
# (the exact scheme's dynamics with work local to the avalanche; docs/architecture.md), whose lead over the
# exact scheme grows with L. Several CPU-hours per seed: run over sessions from a fixed checkout
# (docs/cluster.md), then collect its records and join them with the smaller sizes:
#   ep sweep configs/sweeps/fss_picard2d_prepared_1024.yaml     # resumable: rerun after an interruption
#   python docs/figures/collect_paper_summary.py configs/sweeps/fss_picard2d_prepared_1024.yaml --records
#   python docs/figures/collect_paper_summary.py --join fss_picard2d_prepared fss_picard2d_prepared_512 \
#       fss_picard2d_prepared_1024 --key fss_picard2d_prepared_all
# Its seeds were run with driver.avalanches 10000 and then lengthened to 20000 from their ends (ep sweep does
# that when the count is raised: docs/cluster.md), since 10^4 avalanches are only 0.39 of strain at this size.
scene: ../picard2d.yaml
set:
  driver.avalanches: 20000
  driver.transient_strain: 3.0
  driver.transient_all_yielded: true
  driver.prepare: {name: flow, rate: 0.1, strain: 5.0}
  numerics.scheme: local
grid:
  lattice.shape: [[1024, 1024]]
  seed: [1, 2, 3]
output_dir: runs/fss_picard2d_prepared_1024
jobs: 1
