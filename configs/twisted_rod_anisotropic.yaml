# Anisotropic section (K2 = 1.02 K0): the full rod, no symmetry left. The straight branch has two
# branch points 0.015 turn apart, closer than one step: the subspace test finds and orders both
# (the determinant test, like AUTO-07p, sees neither). Switch at the first, follow its mode.
problem: twisted_rod
rod:
  twist_stiffness: 1.5
  bending_stiffness_2: 1.02
  formulation: full
load:
  tension: 10.0
continuation:
  parameter: turns
  ds: 0.05
  ds_max: 0.25
  max_steps: 200
  bp_test: subspace
  bounds: {turns: [-1.0, 1.3]}
  switch:
    at: [BP1]
    ds: 0.05
    ds_max: 0.3
    max_steps: 400
    bounds: {turns: [-5.0, 10.0], extension: [-1.0, 1.01]}
  events:
    - {monitor: mirror_distance, value: 0.0, stop: true}
discretization: {ntst: 20, ncol: 4, adapt: true}
output: {plot_x: turns, plot_y: extension}
