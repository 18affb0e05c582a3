# Mechanical noise on 16 pinned test sites (configs/mechanical_noise_pinned2d.yaml), 2D Picard, L = 32 ... 256,
# 3 seeds, 10^4 steady-state avalanches after a transient strain of 60 (lags 1 ... 1000: three decades).
# Analysis and figure: docs/figures/make_mechanical_noise.py --pinned.
scene: ../mechanical_noise_pinned2d.yaml
grid:
  lattice.shape: [[32, 32], [64, 64], [128, 128], [256, 256]]
  seed: [1, 2, 3]
output_dir: runs/noise_pinned_paper
jobs: 1
