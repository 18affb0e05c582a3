# Mechanical noise on 16 test sites that are kept from yielding (lattice.pinned: their threshold is +inf,
# so their stress follows the kicks of the plastic activity elsewhere only), 2D Picard model. The paper
# (section "Effective mechanical noise ...") quotes H ~ 2/3 for the noise on such a test site; the Hurst
# exponent of the walk in the avalanche index is `ep show RUN --json` -> observables.mechanical_noise.hurst
# (docs/mechanical_noise.md). The transient strain 60 is the one shown long enough up to L = 256
# (configs/sweeps/fss_picard2d_paper.yaml).
description: 2D Picard model, mechanical noise on 16 pinned test sites
lattice:
  shape: [64, 64]
  initial_stress: compatible
  initial_std: 0.1
  pinned: 16
kernel: {name: eshelby, kappa: 1.0}
rule: {name: picard, tau_on: 1.0, tau_off: 1.0, sigma_th: 1.0}
driver: {name: quasistatic, transient_strain: 60.0, avalanches: 10000}
observables:
  - {name: mechanical_noise, sites: pinned}
  - {name: xmin}
  - {name: avalanches}
  - {name: stress}
output: {path: runs/mechanical_noise_pinned2d.h5}
seed: 1
