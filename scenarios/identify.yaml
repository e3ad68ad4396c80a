name: identify
description: >
  The default: a rotor-limited vehicle (thrust up to 2.5x hover per rotor, 20 ms motor lag) whose
  true inertia differs from what the controller believes by +40 / +30 / -30 % (Ix, Iy, Iz), flying a 3D Lissajous path with
  a swinging heading so that all three axes are excited. The adaptive rate law must find Ix, Iy
  and Iz to within 2 % in 30 s.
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
expect:
  diverged: false
  inertia_error_pct: {max: 2.0}
  position_rmse_m: {max: 0.1}
