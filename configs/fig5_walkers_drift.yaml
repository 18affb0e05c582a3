# Figure 5 (right): N walkers in (0,2) WITH the global drift (paper section II.A). Each event: shift
# every x_i by -x_min, reinject the walker at 0 at x = 1, kick every walker from
# w(xi) = (A/M_N)|xi|^-(mu+1), xi_lo < |xi| < xi_up, M_N = 1/x_min; walkers landing at x <= 0 or
# x >= 2 are reinjected at 1. N = lattice.shape[0]; the figure's sweep over sigma ~ M_N^(-1/mu) is a
# sweep over N:  ep run configs/fig5_walkers_drift.yaml --set lattice.shape=[100000] --output ...
# Expected: theta = mu/2 = 0.75 on a power-law range, a plateau P0 ∝ sigma^theta, and a "belly".
description: N walkers with drift, power-law kicks mu = 3/2, A = 0.1, M_N = 1/x_min (paper figure 5b,d)
lattice: {shape: [10000]}
kernel: {name: power_law_kicks, mu: 1.5, A: 0.1, m_n: xmin}
rule: {name: reset, box: 2.0, x_reset: 1.0}
driver: {name: extremal, shift: true, transient: 200000, avalanches: 200000}
observables:
  - {name: distance_histogram, log_min: 1.0e-7, log_max: 2.0, bins_per_decade: 10, lin_max: 2.0, lin_bins: 200, every: 100}
  - {name: xmin}
  - {name: avalanches}
output: {path: runs/fig5_walkers_drift.h5}
seed: 1
