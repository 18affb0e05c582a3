# 3D Picard model in a box of aspect ratio Lx = Ly != Lz (paper section IV, figs. 11-12: Lx = Ly = 64, Lz = 8..384).
description: 3D Picard model, anisotropic box
lattice: {shape: [32, 32, 8]}
kernel: {name: eshelby, kappa: 1.0}
rule: {name: picard}
driver: {name: quasistatic, transient_strain: 60.0, avalanches: 20000}
observables: [{name: xmin}, {name: distance_histogram}, {name: avalanches}, {name: stress}]
numerics: {dt: 0.05}
output: {path: runs/picard3d_slab.h5}
seed: 1
