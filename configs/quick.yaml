# A quick end-to-end run, sized for minutes on 2 CPU cores: the default MTSAC setup (4 tasks, default
# network, PCGrad, realistic variation, analytic vision) on a short budget, with warm-up, updates,
# evaluations, checkpoints, CSV and offline wandb logs. Not long enough to learn much.
total_steps: 4000
warmup_steps: 1000
utd: 1.0
buffer:
  capacity_per_task: 20000
collection:
  mode: parallel
  num_envs: 4
  frames_per_env: 4
eval:
  interval: 1500
  trials: 5
checkpoint:
  interval: 2000
logger:
  log_interval: 100
