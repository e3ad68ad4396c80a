name: inertia-1000
description: >
  1,000 flights of 10 s: the identify vehicle and gains, with the true inertia drawn per flight
  (Ix, Iy up to +50 %, Iz from -30 % to +5 %, all physical) and a random initial kick. Euler at a
  1 ms step, one physics step per control update, so that the batch is not dominated by RK4;
  two batch threads (results are bit-identical at any thread count). Each flight must end within
  6.5 % on every axis: the hardest draws (Iz near -30 % with Iy near +45 %) end at 5.3-5.6 %
  after 10 s, the others below 4.7 %.
base: ../scenarios/identify.yaml
overrides:
  simulation: {duration_s: 10, integrator: euler, timestep_s: 0.001}
  logging: {rate_hz: 100, rerun: false}
  initial_state: {random_body_rates_rad_s: 0.2}
  expect: {inertia_error_pct: {max: 6.5}}
random:
  count: 1000
  seed: 0
  vary:
    vehicle.perturbation.inertia_scale: {uniform: {low: [1.0, 1.0, 0.7], high: [1.5, 1.5, 1.05]}}
    seed: {integers: {low: 0, high: 1000000}}
chunk_size: 500
threads: 2
