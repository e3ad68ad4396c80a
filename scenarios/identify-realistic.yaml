name: identify-realistic
description: >
  identify with the sensors a real vehicle has: a BMI088-class gyro and accelerometer (white
  noise and bias random walk, seeded from the scenario seed), attitude from a Mahony filter on the
  noisy IMU with a noisy heading, position and velocity from a 100 Hz mocap (0.5 mm noise, 10 ms
  latency, differenced and low-passed velocity). The controller and the adaptive law see only these
  measurements; the log keeps the truth beside them. Tracking holds; the paper's law does not
  identify: rate noise drives its estimates up to the projection bound, while IV in shadow on
  the same signals ends within 1 %.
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
sensors:
  type: realistic
estimators:
  # On the same noisy signals: instrumental variables stay unbiased (their instruments, the
  # regressor one window earlier, are uncorrelated with this window's noise); RLS is attenuated.
  - {type: iv, torque: lagged, expect_error_pct: {max: 1.0}}
  - {type: rls, torque: lagged}
expect:
  diverged: false
  # What this shows (honestly): tracking survives the sensors, identification does not. Gyro
  # noise enters the law's always-positive gamma2*alpha*e^2 term, so Ix and Iy drift up at about
  # gamma2*alpha*sigma^2 per second until the projection bound stops them (README, Realism).
  position_rmse_m: {max: 0.1}
  inertia_error_pct: {min: [50.0, 50.0, 10.0]}
