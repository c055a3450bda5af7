# Planar clamped–clamped elastica, K0 = L = 1: trivial branch P = 0…100 (two branch points),
# switch at the first onto the symmetric buckled branch and follow it past P = 160.
problem: elastica
parameters: {P: 0.0, Q: 0.0}
continuation:
  parameter: P
  ds: 5.0
  ds_max: 5.0
  max_steps: 100
  bounds: {P: [-1.0, 100.0]}
  switch:
    at: [BP1]
    ds: 2.0
    ds_max: 2.0
    max_steps: 200
    bounds: {P: [0.0, 170.0]}
discretization:
  ntst: 20
  ncol: 6
  adapt: false
solver:
  corrector: newton
output:
  plot_y: end_shortening
