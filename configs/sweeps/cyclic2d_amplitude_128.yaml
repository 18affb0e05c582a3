# L = 128 for configs/sweeps/cyclic2d_amplitude.yaml (same scene, cycle cap 300): a few runs near the
# crossing that L = 64 put between 0.80 and 0.81, 4 seeds (0.795 and seeds 3, 4 added once seeds 1, 2 had put
# it between 0.79 and 0.80). A run that keeps yielding for 300 cycles costs about five to seven CPU-minutes
# (measured; 13.8 CPU-minutes for the first 6 runs, the 4 below 0.80 absorbed within 7 cycles).
# Analysed with the smaller sizes by docs/figures/make_cyclic_transition.py.
scene: ../cyclic2d.yaml
set: {driver.cycles: 300, observables: [{name: cyclic}]}
grid:
  lattice.shape: [[128, 128]]
  driver.amplitude: [0.78, 0.79, 0.795, 0.8]
  seed: [1, 2, 3, 4]
output_dir: runs/cyclic2d_amplitude_128
jobs: 1
