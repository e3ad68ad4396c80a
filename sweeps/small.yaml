name: small
description: A grid of 2 gains x 3 inertias, 3 s each; a quick check of the sweep machinery.
base: ../scenarios/identify.yaml
overrides:
  simulation: {duration_s: 3, integrator: euler, timestep_s: 0.001}
  logging: {rate_hz: 100, rerun: false}
grid:
  controller.alpha: [50.0, 80.0]
  vehicle.perturbation.inertia_scale: [[1.4, 1.3, 0.7], [1.2, 1.2, 1.0], [1.0, 1.0, 1.0]]
chunk_size: 4
