# The yielding transition of the 2D Picard model under athermal quasistatic cyclic shear at small sizes
# (docs/cyclic.md, docs/figures/make_cyclic_transition.py): the strain amplitude γmax across the transition
# (single runs put it between 0.82 and 0.88 at L = 16 and 32; steps of 0.01 from 0.80 to 0.88) × L = 16, 32
# × 8 seeds: 176 runs, ~10 CPU-minutes (measured). A run ends at its first absorbing state (with Picard's stochastic
# switching, in practice a cycle in which no site yields) or after the cycle cap of 300 cycles, which censors
# slow absorption. L = 64: cyclic2d_amplitude_64.yaml.
scene: ../cyclic2d.yaml
set: {driver.cycles: 300, observables: [{name: cyclic}]}
grid:
  lattice.shape: [[16, 16], [32, 32]]
  driver.amplitude: [0.78, 0.8, 0.81, 0.82, 0.83, 0.84, 0.85, 0.86, 0.87, 0.88, 0.9]
  seed: [1, 2, 3, 4, 5, 6, 7, 8]
output_dir: runs/cyclic2d_amplitude
jobs: 1
