# The CPU study: 2 sizes x 2 levels in the 16 N world, `cpu` preset (state mode), 100 trials
# per cell, curvature analysis on. Runs on a laptop-class machine (docs/studies.md):
#   make run    # in another shell: the app and a worker (CLAB_WORKERS=2 make run for two)
#   curl -sS -X POST localhost:8000/api/studies -H 'content-type: application/yaml' \
#        --data-binary @examples/studies/cpu-16N-small.yaml
name: cpu-16N-small
description: sizes 50, 100 x levels L0 (eta 0), L3 (eta 0.005); firm-16N; cpu preset; 100 trials
source:
  kind: generate
  n_episodes: 220  # headroom: a perturbation may drop episodes, the cells need 100 common ones
  seed: 300
  world: firm-16N
  processes: 2
sizes: [50, 100]
levels:
  - {name: L0, eta: 0.0}
  - {name: L3, eta: 0.005}
alpha: 0.01
smoothing_s: 0.0  # the unfiltered noise of the documented run (README, docs/results.md)
seed: 0
train:
  preset: cpu
  # The step budget: 8000 steps (half the preset's 16k) so that four trainings, two at a time,
  # fit with generation and 400 trials in about two hours on a 2-core machine (docs/studies.md).
  overrides: {train.num_steps: 8000}
  seeds: [0]
evaluation:
  n_trials: 100
  seed: 0
  max_duration_s: 40.0
analysis: true
