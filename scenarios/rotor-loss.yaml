name: rotor-loss
description: >
  identify (limited rotors, 20 ms lag, inertia +40/+30/-30 %, perfect state) with rotor 1 losing
  20 % of its thrust (and of its reaction torque) at t = 15 s: a scaled actuator gain in the
  compiled model, which the controller does not know about.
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
events:
  - {type: rotor_loss, t_s: 15.0, rotor: rotor1, fraction: 0.2}
expect:
  diverged: false
  # Tracking survives the loss (the rate loop's feedback absorbs the torque the weak rotor no
  # longer gives); the law has no term for a torque disturbance and turns it into drift: the
  # estimates run to the projection bound (Iy sits on 4x nominal).
  position_rmse_m: {max: 0.12}
  inertia_error_pct: {min: [50.0, 50.0, 5.0]}
