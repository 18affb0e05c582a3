# Mechanical noise on test sites of the 2D Picard model (paper: "Effective mechanical noise of an
# interacting system and the P(x) distribution"; docs/mechanical_noise.md). The Hurst exponent of the
# noise as a walk in the avalanche index is `ep show RUN --json` -> observables.mechanical_noise.hurst.
description: 2D Picard model, mechanical noise on 16 test sites
lattice:
  shape: [64, 64]
  initial_stress: compatible
  initial_std: 0.1
kernel: {name: eshelby, kappa: 1.0}
rule: {name: picard, tau_on: 1.0, tau_off: 1.0, sigma_th: 1.0}
driver: {name: quasistatic, transient_strain: 3.0, avalanches: 5000}
observables:
  - {name: mechanical_noise, sites: 16}
  - {name: avalanches}
  - {name: stress}
numerics: {dt: 0.05, dtype: float64}
output: {path: runs/mechanical_noise2d.h5}
seed: 1
