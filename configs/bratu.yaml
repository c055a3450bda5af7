# Bratu's problem u'' + λ e^u = 0, u(0) = u(1) = 0, from λ = 0 around the fold (AUTO demo exp).
problem: bratu
parameters:
  lambda: 0.0
continuation:
  parameter: lambda
  ds: 0.1
  ds_max: 0.5
  max_steps: 100
  events:
    - {monitor: u_max, value: 3.0}
discretization:
  ntst: 10
  ncol: 4
  adapt: true
solver:
  corrector: newton
output:
  plot_y: u_max
