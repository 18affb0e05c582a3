# L = 64 for configs/sweeps/cyclic2d_amplitude.yaml (same scene, cycle cap 300), at the amplitudes where the
# smaller sizes put the transition's trend (γc falls from L = 16 to 32; single runs at L = 64 absorbed within
# 6 cycles at γmax = 0.80 and kept yielding ~640 sites a cycle over 30 cycles at 0.82), 8 seeds (0.805 and
# seeds 5-8 added once seeds 1-4 had put the crossing between 0.80 and 0.81). A run that keeps yielding for
# 300 cycles costs 20 s to a CPU-minute, hence no amplitude above 0.81. Analysed with the smaller sizes by
# docs/figures/make_cyclic_transition.py.
scene: ../cyclic2d.yaml
set: {driver.cycles: 300, observables: [{name: cyclic}]}
grid:
  lattice.shape: [[64, 64]]
  driver.amplitude: [0.78, 0.79, 0.8, 0.805, 0.81]
  seed: [1, 2, 3, 4, 5, 6, 7, 8]
output_dir: runs/cyclic2d_amplitude_64
jobs: 1
