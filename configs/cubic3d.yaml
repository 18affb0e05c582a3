# SYNTHETIC: a second symmetrization of the 3D Eshelby kernel, G_q = -3 (qx^2 qy^2 + qy^2 qz^2 + qz^2 qx^2)/q^4.
# Symmetric under permutations of the axes, like eshelby_symmetrized, but it keeps soft lines: it vanishes on
# all three axes of q-space, where the 3D Eshelby kernel vanishes on two (docs/physics.md, section 1).
# Tests whether the paper's <x_min> ~ N^-2/3 needs a symmetric kernel or a symmetric kernel with soft modes.
# Long transient: from a cold start the plastic strain stays in a band of whole planes for a strain of ~100-200
# at L = 12-16 (docs/paper_results.md, "Symmetrized 3D kernels").
description: cubic-symmetric 3D kernel with soft axes (synthetic)
lattice: {shape: [16, 16, 16]}
kernel: {name: eshelby_cubic, kappa: 1.0}
rule: {name: picard}
driver: {name: quasistatic, transient_strain: 300.0, avalanches: 20000}
observables: [{name: xmin}, {name: distance_histogram}, {name: avalanches}, {name: stress}]
output: {path: runs/cubic3d.h5}
seed: 1
