# Self-contact of the magnetic-tweezer rod (K0 = L = 1), f L^2/K0 = 100, cross-section radius
# rho/L = 0.02. Straight branch from n = 0 -> BP1 -> switch -> buckled branch (fold) -> the
# partner distance reaches 2 rho (CE): the run rebuilds the half rod with one contact point
# (unknown position, force jump dF >= 0) and goes on through the contact branches: 1 -> 2 contacts
# by a split (CS) past the fold of n, 2 -> 3 by a new contact (CE), until the contact region turns
# into a line contact (n ~ 2.6; not modelled). A contact
# leaving (CX) or entering (CE) rebuilds again. See docs/rod.md, "Self-contact".
problem: twisted_rod
rod:
  twist_stiffness: 1.5        # K3/K0
  formulation: half
load:
  tension: 100.0              # f L^2/K0
contact:
  radius: 0.02                # rho/L
continuation:
  parameter: turns
  ds: 0.5
  ds_max: 0.5
  max_steps: 60
  bounds: {turns: [-1.0, 2.5]}
  switch:
    at: [BP1]
    ds: 0.1
    ds_max: 8.0
    max_steps: 400
    bounds: {turns: [-5.0, 4.0], extension: [-1.0, 1.01]}
discretization:
  ntst: 30
  ncol: 4
  adapt: true
output:
  plot_x: turns
  plot_y: extension
