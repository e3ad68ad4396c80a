name: circle
description: >
  Partial excitation: the identify vehicle and gains on a horizontal circle at a fixed heading.
  Roll and pitch move, yaw does not (r stays near 0), so Iz gets almost no information and its
  estimate stays far from the truth; the expectations record that honestly.
seed: 0
vehicle:
  perturbation:
    inertia_scale: [1.4, 1.25, 1.2]
rotors:
  mode: limited
  thrust_to_weight: 2.5
  tau_m_s: 0.02
controller:
  kp: [4.0, 4.0, 6.0]
  kd: [3.0, 3.0, 4.0]
  k_eta: [8.0, 8.0, 6.0]
  angle_filter: {wn_rad_s: 40.0, zeta: 1.0}
  rate_filter: {wn_rad_s: 40.0, zeta: 1.0}
  alpha: 80.0
  gamma1: 30.0
  gamma2: 0.1
  law: corrected
  pause_on_saturation: true
  projection: {enabled: true, inertia_min_scale: 0.25, inertia_max_scale: 4.0, w1_bound: 1.0}
trajectory:
  type: circle
  center_m: [0.0, 0.0, 1.0]
  radius_m: 1.0
  period_s: 4.0
simulation:
  integrator: rk4
  timestep_s: 0.0005
  control_rate_hz: 1000
  duration_s: 20
logging:
  rate_hz: 100
  rerun: true
expect:
  diverged: false
  position_rmse_m: {max: 0.1}
  inertia_error_pct: {min: [0.0, 0.0, 5.0]}
