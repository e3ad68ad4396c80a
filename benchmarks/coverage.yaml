# The interval-calibration suite (quadadapt benchmark coverage): the standard suite's vehicle,
# paths and its two noise-driven conditions (realistic-imu, real-vehicle), 100 seeds each, so
# that each case's 95 % interval coverage is measured on ~300 axis-flights (binomial sd 0.013)
# instead of the standard suite's 30 (sd 0.04, where a calibrated interval reads 0.93-0.97 only
# 60 % of the time). Only the noise-driven conditions: on the standard suite's noise-free ones
# (ideal, lag20, com-offset, payload-drop) the seeds differ only in the initial body-rate kick,
# the ten flights are nearly one flight, and coverage over them is all or nothing whatever the
# interval (docs/estimation.md). The base, overrides, paths and the two conditions are the
# standard suite's (tests/test_benchmark.py checks they stay equal); the estimators are the
# recommended preset and iv-shift, in shadow, with no control-role flights or baseline.
name: coverage
description: >
  identify's vehicle and gains on the standard suite's five paths under its realistic-imu and
  real-vehicle conditions, 100 seeds each (seed, initial body-rate kick and sensor noise vary),
  10 s flights: the 95 % interval coverage per case of the recommended preset and iv-shift.
base:
  vehicle:
    perturbation: {inertia_scale: [1.4, 1.3, 0.7]}
  controller:
    kp: [4.0, 4.0, 6.0]
    kd: [3.0, 3.0, 4.0]
    k_eta: [8.0, 8.0, 6.0]
    alpha: 80.0
    gamma1: 30.0
    gamma2: 0.1
overrides:
  simulation: {integrator: rk4, timestep_s: 0.0005, control_rate_hz: 1000, duration_s: 10}
  logging: {rate_hz: 100, rerun: false}
  sensors: {type: identity}   # ideal; a condition names its sensors
scale: {reference: quadrotor, paths: fixed}
paths:
  lissajous:
    trajectory: {type: lissajous, center_m: [0, 0, 1], amplitude_m: [1.0, 0.6, 0.2], frequency_hz: [0.2, 0.4, 0.3],
                 yaw: {type: sine, amplitude_rad: 1.0, period_s: 4.0}}
  figure8:
    trajectory: {type: figure8, center_m: [0, 0, 1], amplitude_m: [1.2, 0.8, 0.3], period_s: 8.0,
                 yaw: {type: sine, amplitude_rad: 1.2, period_s: 5.0}}
  excitation:
    trajectory: {type: excitation, center_m: [0, 0, 1.5]}
  hover:
    trajectory: {type: hover, center_m: [0, 0, 1]}
  circle:
    trajectory: {type: circle, center_m: [0, 0, 1], radius_m: 1.0, period_s: 4.0}
conditions:
  realistic-imu:   # BMI088-class IMU, Mahony attitude, 100 Hz mocap (sensors/: defaults and sources)
    rotors: {mode: limited}
    sensors: {type: realistic}
  real-vehicle:
    rotors: {mode: limited}
    sensors: {type: realistic}
    vehicle: {perturbation: {com_offset_m: [0.01, 0.01, 0.0]}}
    wind:
      constant_m_s: [1.0, 0.0, 0.0]
      dryden: {wind_speed_6m_m_s: 5.0, altitude_m: 2.0, direction_rad: 0.0}
      gusts:
        - {start_s: 1.0, rise_s: 0.5, amplitude_m_s: 3.0, direction: [1.0, 0.0, 0.0], shape: pulse}
    events:
      - {type: payload, t_s: 0.0, action: attach, mass_kg: 0.1, inertia_kg_m2: [0.0015, 0.0015, 0.0005], com_m: [0.0, 0.0, 0.0]}
      - {type: payload, t_s: 1.5, action: drop, mass_kg: 0.1, inertia_kg_m2: [0.0015, 0.0015, 0.0005], com_m: [0.0, 0.0, 0.0]}
seeds:
  count: 100
  first: 0
  random_body_rates_rad_s: [0.1, 0.5]   # spread linearly over the seeds
estimators:
  - {type: rls, name: recommended, form: triangle, window_s: 0.05, torque: lagged, com: true, lag_start: true, ci_hac: true, cusum_threshold: 14.0}
  - {type: iv, name: iv-shift, torque: lagged, com: true, ci_hac: true, cusum_threshold: 16.0, instrument_shift_periods: 1}
first: recommended
control_role: []
baseline: none
# --quick: 5 seeds of 2 s
quick: {seeds: 5, duration_s: 2}
chunk_size: 50
threads: 1
