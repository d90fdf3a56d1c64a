# CI config: a few hundred steps (tests/test_train.py). Exercises MTSAC with PCGrad,
# parallel collection, warm-up, evaluation, checkpoints; no wandb.
tasks: [T1, T2]
total_steps: 240
warmup_steps: 40
utd: 0.25
threads: 1            # a tiny net gains nothing from 2 threads; 1 avoids OpenMP spin on a busy machine
env:
  vision: ground_truth
  variation: none
network:
  preset: tiny
loss:
  lstm_recurrence: eager  # no compile per test process (tests/test_compiled_recurrence.py covers compiled)
buffer:
  capacity_per_task: 1000
collection:
  mode: parallel
  num_envs: 4
  frames_per_env: 4
eval:
  interval: 120
  trials: 1
  max_envs: 8
checkpoint:
  interval: 120
logger:
  wandb: false
  log_interval: 5
  progress: false
