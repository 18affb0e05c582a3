# 2D Picard model under oscillatory shear γ(t) = γ0 sin ωt (docs/rheology.md, "Oscillatory shear"). The
# strain rate changes sign, so sites yield in both directions (rule.picard.two_sided). Each of the 64
# segments of a period runs at the constant rate that reaches γ0 sin ωt exactly at its end; the
# observable oscillatory gives, per measured cycle, the storage and loss moduli G′, G″ and the amplitudes
# of the 1st, 3rd and 5th harmonics of the mean stress (ep show: mean ± sem over the cycles).
description: 2D Picard model, Eshelby kernel, oscillatory shear (G′, G″)
lattice:
  shape: [64, 64]
  initial_stress: compatible
  initial_std: 0.1
kernel: {name: eshelby, kappa: 1.0}
rule: {name: picard, tau_on: 1.0, tau_off: 1.0, sigma_th: 1.0, two_sided: true}
driver:
  name: oscillatory
  amplitude: 1.5
  omega: 0.09817477042468103  # 2π/64: period 64 τ, 64 segments of 1 τ (20 steps of dt)
  cycles: 40
  transient_cycles: 2
  samples_per_cycle: 64
observables:
  - {name: oscillatory}
numerics: {dtype: float64, scheme: euler, dt: 0.05}  # two-sided yield runs under the Euler scheme only
output: {path: runs/oscillatory2d.h5}
seed: 1
