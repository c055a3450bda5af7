# Tension sweep, f L^2/K0 = 100 (see twisted_rod.yaml). Magnetic-tweezer twisted rod (K0 = L = 1): both ends clamped on the z axis, tension f along z at
# the sliding end, end rotation `turns` as the continuation parameter. Isotropic section, solved on
# the symmetric half rod (the straight -> buckled branch point is simple there).
# Straight branch from n = 0 -> first branch point BP1 -> switch -> buckled branch (two folds)
# until the rod would pass through itself (mirror_distance = 0: contact is not modelled yet).
problem: twisted_rod
rod:
  twist_stiffness: 1.5        # K3/K0
  formulation: half
load:
  tension: 100.0               # f L^2/K0
continuation:
  parameter: turns
  ds: 0.5
  ds_max: 0.5
  max_steps: 200
  bounds: {turns: [-1.0, 2.5]}
  events:
    - {monitor: mirror_distance, value: 0.0, stop: true}
  switch:
    at: [BP1]
    ds: 0.1
    ds_max: 0.5
    max_steps: 400
    bounds: {turns: [-5.0, 10.0], extension: [-1.0, 1.01]}
discretization:
  ntst: 30
  ncol: 4
  adapt: true
output:
  plot_x: turns
  plot_y: extension
