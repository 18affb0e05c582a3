# Flow curve of the 2D Picard model (docs/rheology.md): finite strain rate, no separation into
# avalanches, dΣ_i/dt = γ̇ + Σ_j G_ij n_j Σ_j. One rate here; the sweep configs/sweeps/flow_curve2d.yaml
# runs the rates × sizes of the measured flow curve. Steady plastic strain rate = γ̇/κ (κ = 1).
description: 2D Picard model, Eshelby kernel, finite strain rate
lattice:
  shape: [32, 32]
  initial_stress: compatible
  initial_std: 0.1
kernel: {name: eshelby, kappa: 1.0}
rule: {name: picard, tau_on: 1.0, tau_off: 1.0, sigma_th: 1.0}
driver: {name: strain_rate, rate: 0.01, transient_strain: 10.0, strain: 4.0, sample_strain: 0.01}
observables:
  - {name: flow}
numerics: {dt: 0.05, dtype: float64}  # auto = Euler in dt here; scheme: exact runs with no dt (docs/rheology.md)
output: {path: runs/flow_curve2d.h5}
seed: 1
