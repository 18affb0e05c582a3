# A state for benchmarks/bench_scale.py --state at L = 512 (2D Picard, Eshelby κ = 1): the quench from flow
# (strain 5 at rate 0.1, then relaxed), then a quasistatic strain of 0.4 with the local scheme (about 10 minutes on
# one core). Not the measured steady state of the campaigns (those wait until every site has yielded since the
# preparation, a strain of about 8 more at L = 512), but its avalanches are the steady flow's in size (S ≈ 22, 75
# events; the campaign's steady state at L = 512: S ≈ 23). docs/performance.md's far_patch rows
# come from the checkpoint at strain 0.40 after the preparation of a run of this scene with numerics.far_patch: 32.
#   ep run benchmarks/states/prepared_512.yaml
#   python benchmarks/bench_scale.py --sizes 2:512 --state runs/bench_states/prepared_512.h5 --far 32
lattice: {shape: [512, 512]}
kernel: {name: eshelby, kappa: 1.0}
rule: {name: picard, tau_on: 1.0, tau_off: 1.0, sigma_th: 1.0}
driver:
  name: quasistatic
  transient_strain: 0.4
  prepare: {name: flow, rate: 0.1, strain: 5.0}
  avalanches: 1
observables: [{name: xmin}, {name: avalanches}, {name: stress}]
numerics: {scheme: local}
output: {path: runs/bench_states/prepared_512.h5, progress_every_s: 60}
seed: 1
