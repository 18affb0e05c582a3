# 2D Picard elastoplastic model, quasistatic protocol (paper section IV, appendix A).
# The default size finishes in about a minute; the paper goes to L = 2048.
description: 2D Picard model, Eshelby kernel, quasistatic driving
lattice:
  shape: [64, 64]
  initial_stress: compatible
  initial_std: 0.1
kernel: {name: eshelby, kappa: 1.0}
rule: {name: picard, tau_on: 1.0, tau_off: 1.0, sigma_th: 1.0}
# From a cold start every site has yielded only after a loaded strain of about 0.17 L (11 at L = 64): the
# run is prepared by a quench from flow instead (a strain of 5 at the strain rate 0.1, then relaxed), and
# measures once a further strain of 3 has passed and every site has yielded again since the preparation
# (docs/physics.md, Preparation by a quench from flow). driver.prepare: null gives the cold start.
driver:
  name: quasistatic
  transient_strain: 3.0
  transient_all_yielded: true
  prepare: {name: flow, rate: 0.1, strain: 5.0}
  avalanches: 20000
observables:
  - {name: xmin}
  - {name: distance_histogram}
  - {name: avalanches}
  - {name: stress}
numerics: {dtype: float64}  # the default scheme (auto) runs exact here: no time step; scheme euler takes numerics.dt (docs/performance.md)
output: {path: runs/picard2d.h5}
seed: 1
