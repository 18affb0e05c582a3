# SYNTHETIC: the 3D Eshelby kernel averaged over the three choices of its special axis (paper section V).
# The paper predicts <x_min> ~ N^-2/3 for it and shows no data.
description: symmetrized 3D kernel (synthetic)
lattice: {shape: [16, 16, 16]}
kernel: {name: eshelby_symmetrized, kappa: 1.0}
rule: {name: picard}
driver: {name: quasistatic, transient_strain: 60.0, avalanches: 20000}
observables: [{name: xmin}, {name: distance_histogram}, {name: avalanches}, {name: stress}]
numerics: {dt: 0.05}
output: {path: runs/symmetrized3d.h5}
seed: 1
