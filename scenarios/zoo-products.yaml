name: zoo-products
seed: 0
vehicle:
  perturbation:
    inertia_scale:
    - 1.4
    - 1.3
    - 0.7
    products_kg_m2:
    - 0.000483
    - 0.000483
    - 0.000483
rotors:
  mode: limited
  thrust_to_weight: 2.5
  tau_m_s: 0.02
controller:
  kp:
  - 4.0
  - 4.0
  - 6.0
  kd:
  - 3.0
  - 3.0
  - 4.0
  k_eta:
  - 8.0
  - 8.0
  - 6.0
  angle_filter:
    wn_rad_s: 40.0
    zeta: 1.0
  rate_filter:
    wn_rad_s: 40.0
    zeta: 1.0
  alpha: 80.0
  gamma1: 30.0
  gamma2: 0.1
  law: corrected
  pause_on_saturation: true
  projection:
    enabled: true
    inertia_min_scale: 0.25
    inertia_max_scale: 4.0
    w1_bound: 1.0
trajectory:
  type: lissajous
  center_m:
  - 0.0
  - 0.0
  - 1.0
  amplitude_m:
  - 1.0
  - 0.6
  - 0.2
  frequency_hz:
  - 0.2
  - 0.4
  - 0.3
  yaw:
    type: sine
    amplitude_rad: 1.0
    period_s: 4.0
simulation:
  integrator: rk4
  timestep_s: 0.0005
  control_rate_hz: 1000
  duration_s: 30
logging:
  rate_hz: 100
  rerun: true
expect:
  diverged: false
  position_rmse_m:
    max: 0.15
description: identify's flight with products of inertia of 5 % of Ix; the estimators fit the full tensor.
estimators:
- type: rls
  torque: lagged
  bias: false
  products: true
  expect_error_pct:
    max: 2.0
- type: iv
  torque: lagged
  bias: false
  products: true
  expect_error_pct:
    max: 2.0
- type: drem
  torque: lagged
  bias: false
  products: true
- type: composite
  torque: lagged
  bias: false
  products: true
