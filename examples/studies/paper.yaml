# The paper-scale study: 4 sizes x 4 levels x 200 trials with the `paper` preset (image mode,
# four cameras, a large U-Net, 200k steps per policy). A GPU / cluster job: 16 policies, 3200
# rollouts with image observations; do not run it on a CPU machine (docs/studies.md).
name: paper
description: the seed's grid; sizes 50-200 x levels L0-L3; paper preset; 200 trials per cell
source:
  kind: generate
  n_episodes: 250  # headroom over the largest size: perturbation may drop episodes
  seed: 0
  world: compliant-9N  # where the constraint error costs the task (docs/WORLD.md)
  obs_mode: image  # the paper preset observes images
  image_size: 96
  processes: 8
sizes: [50, 100, 150, 200]
levels:
  - {name: L0, eta: 0.0}
  - {name: L1, eta: 0.001}
  - {name: L2, eta: 0.0025}
  - {name: L3, eta: 0.005}
alpha: 0.01
smoothing_s: 0.25  # low-pass on the noise: keeps the drift, not the 100 Hz jitter
seed: 0
train:
  preset: paper
  overrides: {}
  seeds: [0]
evaluation:
  n_trials: 200
  seed: 0
  processes: 8
analysis: true
