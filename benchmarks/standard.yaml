# The standard online inertia-identification suite (quadadapt benchmark). A case is a path x a
# condition; each case is flown once per seed with every estimator in the shadow role beside the
# paper's law (control role), once per seed by the fixed-true baseline (the same controller
# with the true inertia) for the tracking cost, and once per seed and control_role estimator with
# that estimator steering (controller.estimator promotes it) for the closed-loop tables. A
# condition is a mapping of scenario overrides merged into the base (after the path's): a new
# condition is one entry. A path's trajectory replaces the base's whole; a mapping that names
# another type or mode than the one before it (sensors: {type: realistic}, rotors: {mode: ideal})
# replaces it; the same kind merges.
#
# Any base: --base NAME|FILE flies the suite on a shipped scenario (crazyflie-identify) or a
# scenario file instead of the base below. The base gives the vehicle (model, nominal,
# perturbation), the controller and its gains; the suite gives the rest (overrides: the
# simulation, logging and sensors; the paths and conditions; the estimators, replacing the
# base's; the base's expect, wind and events are dropped).
#
# Sizes follow the base vehicle (scale:): every size below is written for the reference vehicle
# (the paper's Table 1: 0.52 kg, arm 0.205 m) and multiplied by the base's nominal over the
# reference's: a payload's mass by the mass ratio, its inertia by mass x arm^2, the CoM offsets
# (vehicle's, payload's) by the arm ratio, and the estimators' absolute torque weight row_std_nm
# (rls, iv; given or the zoo's default 1e-3 N m) by the hover torque scale m g arm. On the
# reference every ratio is 1 exactly: its flights are the numbers written here. Wind, sensors,
# rates and times are not sizes and stay. The paths stay as written (scale.paths: fixed; arm
# scales their amplitudes and radii by the arm ratio): a path's tilt and body rates follow its
# accelerations, amplitude x frequency^2, not the vehicle's size, and at the arm ratio (0.19 for
# the Crazyflie) the quick suite found Ix and Iy not identifiable on every path but the designed
# excitation. The composite law's gamma1, gamma2 (the paper's tracking law) are the base
# controller's unless its entry gives them.
# Rotors: the limited conditions give only mode: limited, so the base vehicle's own thrust limit
# and motor lag apply (the Table 1 vehicle's are thrust-to-weight 2.5 and 20 ms, plant/vehicle.py
# RotorParams; the Crazyflie's 0.130 N per rotor and 71.6 ms, models/crazyflie2/params.yaml). A
# condition about the rotors (a lag, a limit) names them; none of these does, lag20 included
# (its name is the Table 1 vehicle's lag).
name: standard
description: >
  identify's vehicle (true inertia +40 / +30 / -30 % of the nominal) and gains on five paths
  (identify's Lissajous, a figure-8, the designed excitation manoeuvre, hover, a circle) under
  seven conditions (ideal rotors; limited rotors with 20 ms lag; plus a 1 cm CoM offset; plus a
  realistic IMU and mocap; plus gusty wind; plus a payload drop at 1.5 s; real-vehicle: all of
  these at once, the CoM 1 cm off in x and y), 10 seeds each (seed, initial body-rate kick and
  sensor noise vary), 10 s flights; the recommended preset, rls, iv and composite also fly every
  case and seed in the control role, scored for tracking against fixed-true.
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
# on every base (a --base scenario's own simulation, logging and sensors are replaced)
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
  ideal:
    rotors: {mode: ideal}
  lag20:           # limited rotors: the vehicle's thrust limit and motor lag (20 ms on Table 1's)
    rotors: {mode: limited}
  com-offset:
    rotors: {mode: limited}
    vehicle: {perturbation: {com_offset_m: [0.01, 0.0, 0.0]}}
  realistic-imu:   # BMI088-class IMU, Mahony attitude, 100 Hz mocap (sensors/: defaults and sources)
    rotors: {mode: limited}
    sensors: {type: realistic}
  gusty:           # constant 1 m/s + Dryden turbulence + a 3 m/s 1-cos gust at 1 s
    rotors: {mode: limited}
    wind:
      constant_m_s: [1.0, 0.0, 0.0]
      dryden: {wind_speed_6m_m_s: 5.0, altitude_m: 2.0, direction_rad: 0.0}
      gusts:
        - {start_s: 1.0, rise_s: 0.5, amplitude_m_s: 3.0, direction: [1.0, 0.0, 0.0], shape: pulse}
  payload-drop:    # a 0.1 kg payload (on Table 1's 0.52 kg) with its own inertia, carried from the start, dropped at 1.5 s
    rotors: {mode: limited}
    events:
      - {type: payload, t_s: 0.0, action: attach, mass_kg: 0.1, inertia_kg_m2: [0.0015, 0.0015, 0.0005], com_m: [0.0, 0.0, 0.0]}
      - {type: payload, t_s: 1.5, action: drop, mass_kg: 0.1, inertia_kg_m2: [0.0015, 0.0015, 0.0005], com_m: [0.0, 0.0, 0.0]}
  # What a real vehicle brings, all at once: the realistic IMU and mocap, a 1 cm CoM offset in x
  # and y, the gusty condition's wind, the payload drop at 1.5 s, and the 20 ms lag.
  # "20 ms lag" here is the Table 1 vehicle's first-order motor time constant (rotors.tau_m_s:
  # 0.02, each rotor's thrust reaches 63 % of a step in 20 ms; on another base its own), the same lag as lag20 and every limited
  # condition, which the estimators' torque: lagged model knows. It is not a transport delay:
  # actuation.delay_periods (commands reach the motors k control periods late) stays 0, because
  # a pure delay on top of this lag is the issue's separate "Delay" item: measured on identify's
  # Lissajous with everything below, 20 periods (20 ms) diverge the paper's law within 6 s, and 5
  # periods already raise its body-rate-error RMS from 0.08 to 5 rad/s.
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
  count: 10
  first: 0
  random_body_rates_rad_s: [0.1, 0.5]   # spread linearly over the seeds
# Every estimator runs in the shadow role (the paper's law flies the vehicle and is scored as the
# control-role entry "paper"). One configuration each, the same in every case: the lag model and
# the constant torque-bias term (a CoM offset is in the suite). A user's class: "module:Class" or
# {type: custom, name: NAME, class_path: module:Class, params: {...}}.
# The first entry is the recommended configuration (config/schema.py RECOMMENDED_ESTIMATOR; what
# `type: recommended` resolves to, written out so that the suite's size scaling sees an rls entry
# and scales its row_std_nm; tests/test_change_detection.py checks the two agree). The second,
# iv-shift, is the preset before the triangle form (the shifted-instrument IV), kept for the
# comparison.
estimators:
  - {type: rls, name: recommended, form: triangle, window_s: 0.05, torque: lagged, com: true, lag_start: true, ci_hac: true, cusum_threshold: 14.0}
  - {type: iv, name: iv-shift, torque: lagged, com: true, ci_hac: true, cusum_threshold: 16.0, instrument_shift_periods: 1}
  - {type: rls, torque: lagged, bias: true}
  - {type: iv, torque: lagged, bias: true}
  - {type: composite, torque: lagged, bias: true}
  - {type: concurrent, torque: lagged, bias: true}
  - {type: drem, torque: lagged, bias: true}
# The estimator row shown first in every table (paper or an estimator's name; default paper, then
# the estimators in their order): the recommended configuration goes here, one line.
first: recommended
# Flown again with the estimator in the control role (each case and seed; the entry of that name
# above, alone on the flight), scored for position and rate-error RMS against fixed-true.
control_role: [recommended, rls, iv, composite]
baseline: fixed-true
# --quick: 2 seeds of 2 s; real-vehicle keeps one seed
quick: {seeds: 2, duration_s: 2, seeds_per_condition: {real-vehicle: 1}}
chunk_size: 50
threads: 1
