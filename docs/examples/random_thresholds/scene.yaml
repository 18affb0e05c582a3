# Picard's rule with random thresholds (package ep-random-thresholds), 2D, L = 32.
# Run:  ep run scene.yaml      then:  ep show random_thresholds.h5
lattice:
  shape: [32, 32]
kernel:
  name: eshelby
  kappa: 1.0
rule:
  name: picard_random_thresholds
  threshold_mean: 1.0
  threshold_std: 0.2
driver:
  name: quasistatic
  avalanches: 5000
  transient_strain: 2.0
observables:
  - name: xmin
  - name: distance_histogram
  - name: avalanches
  - name: stress
output:
  path: random_thresholds.h5
seed: 1
