name: gusty
description: >
  identify (limited rotors, 20 ms lag, inertia +40/+30/-30 %, perfect state) in wind: 1 m/s
  steady along x, Dryden turbulence of the MIL-F-8785C low-altitude model (5 m/s at 6 m, flying at
  2 m: sigma_u = sigma_v = 1.0 m/s, sigma_w = 0.5 m/s), and two 3 m/s "1 - cosine" gusts at 8 s
  and 18 s. The wind enters the drag law on the air-relative velocity, -kt (v - w), through a
  force kt w at the CoM held over each control period.
seed: 0
vehicle:
  perturbation:
    inertia_scale: [1.4, 1.3, 0.7]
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
  type: lissajous
  center_m: [0.0, 0.0, 1.0]
  amplitude_m: [1.0, 0.6, 0.2]
  frequency_hz: [0.2, 0.4, 0.3]
  yaw: {type: sine, amplitude_rad: 1.0, period_s: 4.0}
simulation:
  integrator: rk4
  timestep_s: 0.0005
  control_rate_hz: 1000
  duration_s: 30
logging:
  rate_hz: 100
  rerun: true
wind:
  constant_m_s: [1.0, 0.0, 0.0]
  dryden: {wind_speed_6m_m_s: 5.0, altitude_m: 2.0, direction_rad: 0.0}
  gusts:
    - {start_s: 8.0, rise_s: 0.5, amplitude_m_s: 3.0, direction: [1.0, 0.0, 0.0], shape: pulse}
    - {start_s: 18.0, rise_s: 0.3, amplitude_m_s: 3.0, direction: [0.0, 1.0, 0.3], shape: pulse}
expect:
  diverged: false
  # Wind acts at the CoM: no torque, so the rate loop and the law still identify (within 5 %),
  # while the PD outer loop, which has no integral action and a drag feed-forward on the
  # vehicle's own velocity, is pushed off its path by about kt*w/(m*kp) = 0.46 m per m/s.
  inertia_error_pct: {max: 6.0}
  position_rmse_m: {max: 1.1}
