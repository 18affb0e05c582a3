# Figure 4: a heavy-tailed random walk with Hurst exponent H = 2/3 (Lévy index mu = 1/H = 3/2) in
# (0,1), absorbing walls, uniform reinjection. w(xi) ∝ |xi|^-(1/H+1) for |xi| > xi0 (kernel.hurst,
# kernel.xi0); width sigma = <|xi|> = xi0/(1-H). Sweep: --set kernel.xi0=...
# (docs/figures/make_walker_figures.py runs xi0 = 0.001, 0.003, 0.01, 0.03).
# Expected: P0 ∝ sigma^(1/2H) = sigma^0.75; continuum [x(1-x)]^(mu/2)/B(1+mu/2, 1+mu/2).
description: heavy-tailed walk H = 2/3 in (0,1), absorbing walls, uniform reinjection (paper figure 4)
lattice: {shape: [10000]}
kernel: {name: heavy_tailed_kicks, hurst: 0.6666666666666666, xi0: 0.003333333333333333}
rule: {name: reinject_uniform, box: 1.0}
driver: {name: free_walk, transient: 3000, avalanches: 3000}
observables:
  - {name: distance_histogram, log_min: 1.0e-6, log_max: 1.0, bins_per_decade: 20, lin_max: 1.0, lin_bins: 100}
  - {name: xmin}
output: {path: runs/fig4_heavy_tailed_walk.h5}
seed: 1
