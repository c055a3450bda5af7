# Planar clamped–clamped elastica (K0 = L = 1) below a rigid frictionless wall at y = h = 0.1.
# One run, no hand-holding: trivial branch -> BP1 (4π²) -> buckled branch toward the wall ->
# the midpoint touches (CE) -> point-contact branch (contact force N >= 0, a jump in the
# lateral force) -> the contact moment reaches 0 (LC) -> line-contact branch (a flat segment
# of unknown length on the wall) -> the load bound P = 300 (below the flat part's buckling
# off the wall, FL at P = 346.46, where the line contact becomes unstable).
# Physics and references: docs/elastica_wall.md.
problem: elastica
wall: {height: 0.1}
parameters: {P: 0.0, Q: 0.0}
continuation:
  parameter: P
  ds: 5.0
  ds_max: 5.0
  max_steps: 30
  bounds: {P: [-1.0, 60.0]}
  switch:
    at: [BP1]
    side: positive        # the bulge toward the wall
    ds: 2.0
    ds_max: 10.0
    max_steps: 300
    bounds: {P: [0.0, 300.0]}
discretization:
  ntst: 20
  ncol: 6
  adapt: false
solver:
  corrector: newton
output:
  plot_y: end_shortening
