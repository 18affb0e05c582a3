# 3D Picard model, cubic box, one deviatoric component of the Eshelby kernel (paper section IV, eq. A6).
# <x_min> keeps drifting for tens of units of strain after the stress is flat (measured at 12^3: it settles
# after a loaded strain of about 60; docs/results.md): long transient.
description: 3D Picard model, Eshelby kernel, quasistatic driving
lattice: {shape: [16, 16, 16]}
kernel: {name: eshelby, kappa: 1.0}
rule: {name: picard}
driver: {name: quasistatic, transient_strain: 80.0, avalanches: 20000}
observables: [{name: xmin}, {name: distance_histogram}, {name: avalanches}, {name: stress}]
numerics: {dt: 0.05}
output: {path: runs/picard3d.h5}
seed: 1
