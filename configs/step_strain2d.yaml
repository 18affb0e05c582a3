# 2D Picard model: stress relaxation after a step strain (docs/rheology.md, "Stress relaxation after a
# step strain"). At t = 0 every stress moves by γ0 (elastic), then the time-stepped dynamics relax the
# sites above threshold at fixed strain; σ(t) is recorded on a log-spaced time grid up to duration, or
# until the system arrests (no site active or unstable: the stress stays there). The kernel has κ > 0:
# with a stress-conserving kernel the mean stress could not relax.
description: 2D Picard model, Eshelby kernel, stress relaxation after a step strain
lattice:
  shape: [64, 64]
  initial_stress: compatible
  initial_std: 0.1
kernel: {name: eshelby, kappa: 1.0}
rule: {name: picard, tau_on: 1.0, tau_off: 1.0, sigma_th: 1.0, two_sided: true}
driver: {name: step_strain, strain: 1.5, first_time: 0.05, duration: 1000.0, samples: 40}
observables:
  - {name: relaxation}
numerics: {dtype: float64, scheme: euler, dt: 0.05}
output: {path: runs/step_strain2d.h5}
seed: 1
