# 2D Picard model under athermal quasistatic cyclic shear between ±γmax (docs/physics.md, section 1,
# "Two-sided yield and athermal quasistatic cyclic shear"). Sites yield in both directions
# (rule.picard.two_sided); the run ends at the first absorbing state (the plastic strain at γ = 0 recurs
# after p cycles) or after driver.cyclic.cycles cycles. About a minute at this size and amplitude (measured:
# no absorbing state within 100 cycles at γmax = 1.0, 16 s; at 0.8 the cycles were elastic after 5).
description: 2D Picard model, Eshelby kernel, athermal quasistatic cyclic shear
lattice:
  shape: [32, 32]
  initial_stress: compatible
  initial_std: 0.1
kernel: {name: eshelby, kappa: 1.0}
rule: {name: picard, tau_on: 1.0, tau_off: 1.0, sigma_th: 1.0, two_sided: true}
driver:
  name: cyclic
  amplitude: 1.0
  cycles: 300
  max_period: 4
  tolerance: 0.0  # stroboscopic states compared bitwise
observables:
  - {name: cyclic}
  - {name: stress}
numerics: {dtype: float64, scheme: euler, dt: 0.05}  # two-sided yield runs under the Euler scheme only
output: {path: runs/cyclic2d.h5}
seed: 1
