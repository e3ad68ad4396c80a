name: paper-transient
description: >
  The paper's gains (KP = KD = 100, alpha = 1e4, gamma1 = 0.1, gamma2 = 0.01), Table 1, ideal
  rotors, no projection, started at rest at the origin, away from the helix it must fly: the
  strong start-up transient is what makes the paper's gradient law learn (its Figs. 5-6). Control
  at 50 kHz, where the discrete adaptation step is stable for this transient (at 10-20 kHz it
  overshoots and diverges). Beside paper.yaml, which starts on the trajectory and learns almost
  nothing in 5 s.
seed: 0
vehicle:
  perturbation:
    inertia_scale: [1.3, 1.2, 1.1]
rotors:
  mode: ideal
controller:
  kp: 100.0
  kd: 100.0
  k_eta: 100.0
  angle_filter: {wn_rad_s: 400.0, zeta: 1.0}
  rate_filter: {wn_rad_s: 400.0, zeta: 1.0}
  alpha: 10000.0
  gamma1: 0.1
  gamma2: 0.01
  law: corrected
  pause_on_saturation: false
  projection: {enabled: false}
trajectory:
  type: helix
  center_m: [0.0, 0.0, 1.0]
  radius_m: 1.0
  period_s: 5.0
  climb_rate_m_s: 0.1
  yaw: {type: sine, amplitude_rad: 0.5, period_s: 3.0}
initial_state:
  position_m: [0.0, 0.0, 0.0]
  velocity_m_s: [0.0, 0.0, 0.0]
  attitude: level
simulation:
  integrator: rk4
  timestep_s: 0.00002
  control_rate_hz: 50000
  duration_s: 0.5
  max_position_error_m: 5.0
  max_body_rate_rad_s: 1000.0
  max_tilt_deg: 180
logging:
  rate_hz: 5000
  rerun: true
expect:
  diverged: false
  inertia_error_pct: {max: 0.5}
