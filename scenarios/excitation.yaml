name: excitation
description: 'A designed 5 s identification flight: trajectory type excitation chooses the Lissajous path
  and swinging heading that maximise the smallest eigenvalue of the inertia regression''s information
  matrix within 35 deg of tilt and 15-85 % of the rotors'' thrust (control/excitation.py). identify''s
  vehicle (limited rotors, 20 ms lag, +40/+30/-30 %) and gains; RLS and IV with the lag model must be
  within 1 % per axis after 5 s. The paper''s gradient law, flying the vehicle, is not (its error is shown,
  not asserted).'
seed: 0
vehicle:
  perturbation:
    inertia_scale:
    - 1.4
    - 1.3
    - 0.7
rotors:
  mode: limited
  thrust_to_weight: 2.5
  tau_m_s: 0.02
controller:
  alpha: 80
  gamma1: 30
  gamma2: 0.1
trajectory:
  type: excitation
  center_m:
  - 0
  - 0
  - 1.5
estimators:
- type: rls
  torque: lagged
  expect_error_pct:
    max: 1.0
- type: iv
  torque: lagged
  expect_error_pct:
    max: 1.0
simulation:
  integrator: rk4
  timestep_s: 0.0005
  control_rate_hz: 1000
  duration_s: 5
logging:
  rate_hz: 100
  rerun: true
expect:
  diverged: false
  position_rmse_m:
    max: 0.1
