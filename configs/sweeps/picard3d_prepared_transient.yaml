# After the quench from flow, how long a quasistatic transient does 3D Picard (16^3) need before <x_min>, P0 and
# theta are those of the cold-start campaign (fss_picard3d_paper, transient 80), if not every site has to yield
# first? The flow at rate 0.1 or 0.01 to a strain of 5, then quasistatic transients of 10 and 20 (no
# transient_all_yielded), 10^4 measured avalanches; docs/paper_results.md, The prepared steady state. A few CPU-min.
#   ep sweep configs/sweeps/picard3d_prepared_transient.yaml && ep show runs/picard3d_prepared_transient/*.h5
scene: ../picard3d.yaml
set:
  driver.avalanches: 10000
  numerics.scheme: exact
  lattice.shape: [16, 16, 16]
grid:
  driver.prepare: [{name: flow, rate: 0.1, strain: 5.0}, {name: flow, rate: 0.01, strain: 5.0}]
  driver.transient_strain: [10.0, 20.0]
output_dir: runs/picard3d_prepared_transient
jobs: 1
