name: payload-drop
description: >
  identify (limited rotors, 20 ms lag, inertia +40/+30/-30 %, perfect state) carrying a 0.1 kg
  payload at the CoM with its own inertia (0.0015, 0.0015, 0.0005) kg m^2: attached at t = 0
  (an event, so that the scenario's vehicle stays the bare one) and dropped at t = 15 s. Ix, Iy
  and Iz step by -13 %, -14 % and -5 %; mass, inertia and CoM are edited in the compiled MuJoCo
  model (mj_setConst) and logged as a time series.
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
  - {type: payload, t_s: 0.0, action: attach, mass_kg: 0.1, inertia_kg_m2: [0.0015, 0.0015, 0.0005], com_m: [0.0, 0.0, 0.0]}
  - {type: payload, t_s: 15.0, action: drop, mass_kg: 0.1, inertia_kg_m2: [0.0015, 0.0015, 0.0005], com_m: [0.0, 0.0, 0.0]}
expect:
  diverged: false
  # The truth the errors are taken against is the vehicle at the end (after the drop). The
  # summary's events: list gives, per event, the time to re-converge within 2 % of the new
  # truth (about 12 s after the drop here; the 15 s before it are not enough to converge on the
  # loaded vehicle) and the peak tracking error after it.
  inertia_error_pct: {max: 2.0}
  # The controller believes the nominal 0.52 kg: carrying 0.62 kg it sags by about
  # 0.1*9.8/(0.52*kp_z) = 0.3 m until the drop (the PD outer loop has no integral action).
  position_rmse_m: {max: 0.3}
