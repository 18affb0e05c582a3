# L = 256 for configs/sweeps/cyclic2d_amplitude.yaml (same scene, cycle cap 300): amplitudes just below the
# L = 128 crossing (0.795 ± 0.005), 2 seeds; 0.7925 added once 0.79 and 0.795 had bracketed the crossing. A run
# that absorbs does so within a few cycles (seconds); one that keeps yielding for 300 cycles costs about an hour
# here (about 8x the L = 128 one). Analysed with the smaller sizes by docs/figures/make_cyclic_transition.py.
scene: ../cyclic2d.yaml
set: {driver.cycles: 300, observables: [{name: cyclic}]}
grid:
  lattice.shape: [[256, 256]]
  driver.amplitude: [0.78, 0.785, 0.79, 0.7925, 0.795]
  seed: [1, 2]
output_dir: runs/cyclic2d_amplitude_256
jobs: 1
