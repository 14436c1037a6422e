# The CPU study in the world where breaking the constraint costs the task (compliant-9N,
# docs/WORLD.md): 2 sizes x 2 levels, `cpu` preset at its full 16000 steps (at 8000 steps a
# compliant-9N policy kept the box in 3 of 100 trials, at 16000 in 58), 100 trials per cell.
#   make run    # in another shell: the app and a worker (CLAB_WORKERS=2 make run for two)
#   curl -sS -X POST localhost:8000/api/studies -H 'content-type: application/yaml' \
#        --data-binary @examples/studies/cpu-compliant-small.yaml
name: cpu-compliant-small
description: sizes 50, 100 x levels L0 (eta 0), L3 (eta 0.005); compliant-9N; cpu preset; 100 trials
source:
  kind: generate
  n_episodes: 120  # 96 of 100 were full successes; every one regenerated at eta 0.005
  seed: 0
  world: compliant-9N
  processes: 2
sizes: [50, 100]
levels:
  - {name: L0, eta: 0.0}
  - {name: L3, eta: 0.005}
alpha: 0.01
smoothing_s: 0.25  # low-pass on the noise: keeps the drift, removes the 100 Hz jitter
seed: 0
train:
  preset: cpu
  seeds: [0]
evaluation:
  n_trials: 100
  seed: 0
  max_duration_s: 40.0
analysis: true
