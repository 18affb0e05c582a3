# Picard model with a quenched random kernel G_q = -U(0,1), drawn once from the seed (paper appendix B).
description: quenched random kernel, 2D
lattice: {shape: [64, 64]}
kernel: {name: quenched_random, kappa: 1.0}
rule: {name: picard}
driver: {name: quasistatic, transient_strain: 3.0, avalanches: 20000}
observables: [{name: xmin}, {name: distance_histogram}, {name: avalanches}, {name: stress}]
numerics: {dt: 0.05}
output: {path: runs/quenched_random2d.h5}
seed: 1
