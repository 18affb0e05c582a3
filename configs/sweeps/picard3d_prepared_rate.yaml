# Does a slower flow prepare the 3D steady state? picard3d_prepared_check.yaml found that the quench from a flow
# at rate 0.1 leaves 3D Picard (16^3) far from its quasistatic steady state; here the flow runs at rates 0.01 and
# 0.003 to the same strain of 5, then a quasistatic transient of 3 (and, with transient_all_yielded, until every
# site has yielded since the preparation) and 10^4 measured avalanches; compare with the cold-start campaign
# (fss_picard3d_paper, transient 80) as in docs/paper_results.md, The prepared steady state. A few CPU-min.
#   ep sweep configs/sweeps/picard3d_prepared_rate.yaml && ep show runs/picard3d_prepared_rate/*.h5
scene: ../picard3d.yaml
set:
  driver.avalanches: 10000
  driver.transient_strain: 3.0
  numerics.scheme: exact
  lattice.shape: [16, 16, 16]
grid:
  driver.prepare: [{name: flow, rate: 0.01, strain: 5.0}, {name: flow, rate: 0.003, strain: 5.0}]
  driver.transient_all_yielded: [false, true]
output_dir: runs/picard3d_prepared_rate
jobs: 1
