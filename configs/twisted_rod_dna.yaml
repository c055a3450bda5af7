# A DNA-like rod in physical units: 300 nm (~880 bp), A = 50 nm, C = 95 nm (K3/K0 = 1.9),
# kT = 4.1 pN nm, pulled with 1 pN (f L^2/K0 = 439: a long rod, buckling close to the
# localized-helix limit M = 2 sqrt(K0 f)). Values are reported in both unit systems.
problem: twisted_rod
units:
  system: physical
  kT_pN_nm: 4.1
  persistence_length_nm: 50.0
rod:
  length: 300.0               # nm
  twist_stiffness: 389.5      # pN nm^2 = C kT
  formulation: half
load:
  tension: 1.0                # pN
continuation:
  parameter: turns
  ds: 0.5
  ds_max: 1.0
  max_steps: 100
  bounds: {turns: [-1.0, 3.8]}
  events:
    - {monitor: mirror_distance, value: 0.0, stop: true}
  switch:
    at: [BP1]
    ds: 0.1
    ds_max: 0.5
    max_steps: 400
    bounds: {turns: [-5.0, 20.0], extension: [-1.0, 1.01]}
discretization: {ntst: 40, ncol: 4, adapt: true}
output: {plot_x: turns, plot_y: extension}
