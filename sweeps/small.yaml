name: small
description: >
  A grid of 2 gains x 3 inertias, 3 s each; a quick check of the sweep machinery. identify's
  expectations ask for 2 % after 30 s; after 3 s the estimates are still on their way (the worst
  axis 0.3-23 % off, from up to 43 %), so this sweep asks what 3 s achieve: every flight tracks
  (position RMSE 0.066-0.068 m flown, 0.08 asked) and no axis is more than 30 % off at the end.
base: ../scenarios/identify.yaml
overrides:
  simulation: {duration_s: 3, integrator: euler, timestep_s: 0.001}
  logging: {rate_hz: 100, rerun: false}
  expect: {diverged: false, inertia_error_pct: {max: 30.0}, position_rmse_m: {max: 0.08}}
grid:
  controller.alpha: [50.0, 80.0]
  vehicle.perturbation.inertia_scale: [[1.4, 1.3, 0.7], [1.2, 1.2, 1.0], [1.0, 1.0, 1.0]]
chunk_size: 4
