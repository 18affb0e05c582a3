# Lin–Wyart mean field (paper eq. 8, PHYSICS.md §2): when site j yields, x_j -> 1 and every other site
# gets x_i += xi_i - (1 - x_j)/(N-1); kicks w(xi) = (A/M_N)|xi|^-(mu+1) with M_N = N and mu = 1 (their
# case). The extremal driver without shift yields the weakest site; sites pushed to x <= 0 yield in
# turn (an avalanche). Sum x is conserved on average, so rule.initial_max fixes the stress
# (<x> = initial_max/2; at initial_max = 1 the density at x -> 0 reaches 1, the branching ratio of an avalanche, and the system flows). N = lattice.shape[0].
description: Lin-Wyart mean-field model, mu = 1, M_N = N (paper eq. 8)
lattice: {shape: [1000]}
kernel: {name: power_law_kicks, mu: 1.0, A: 0.1, m_n: n_sites}
rule: {name: reset_lin_wyart, x_reset: 1.0, initial_max: 1.5}
driver: {name: extremal, shift: false, transient: 100000, avalanches: 100000}
observables:
  - {name: distance_histogram, log_min: 1.0e-7, log_max: 2.0, bins_per_decade: 10, lin_max: 2.0, lin_bins: 200, every: 10}
  - {name: xmin}
  - {name: avalanches}
  - {name: stress}
output: {path: runs/lin_wyart.h5}
seed: 1
