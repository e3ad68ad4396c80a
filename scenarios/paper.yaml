name: paper
description: >
  The paper's setting as closely as this testbed can: Table 1, KP = KD = 100, alpha = 1e4,
  gamma1 = 0.1, gamma2 = 0.01, ideal rotors (any thrust, either sign, no lag), no projection.
  alpha = 1e4 needs a control period of 1e-4 s or less (alpha*dt*I_hat/I < 2), so control and
  physics both run at 10 kHz. True inertia 30/20/10 % above the nominal the controller starts from.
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
simulation:
  integrator: rk4
  timestep_s: 0.0001
  control_rate_hz: 10000
  duration_s: 5
logging:
  rate_hz: 1000
  rerun: true
