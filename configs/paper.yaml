# The paper's setting (paper §3.3, docs/method.md §5.5): one robot collecting one episode at a time on
# the task picked by the selector (Eq. 18), one update per new transition, mini-batch 256 per task,
# 2-layer LSTM-128 with 256x256 heads (NETWORK_PRESETS["paper"]; its cost per update:
# docs/performance.md). Merged over configs/default.yaml.
total_steps: 100000
warmup_steps: 2000
utd: 1.0
network:
  preset: paper
buffer:
  capacity_per_task: 100000
collection:
  mode: sequential
eval:
  interval: 5000
  trials: 20
checkpoint:
  interval: 5000
