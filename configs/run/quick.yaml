# Every stage on small numbers, sized for minutes on 2 cores: checks that every artefact is produced, not
# that the policy is good.
name: quick
jobs: 2                  # as make run: MTRL, the baselines and the evaluation parts as parallel processes
train:
  config: quick
  overrides: [total_steps=1500, warmup_steps=500, eval.interval=0, eval.trials=2, checkpoint.interval=1000]
baselines:
  dr:
    overrides: [eval.trials=2]
  mdrl:
    tasks: [T1, T4]
    overrides: [total_steps=600, warmup_steps=300, eval.interval=0, eval.trials=2, buffer.capacity_per_task=2000]
distill:
  epochs: 3
  patience: 2
  dagger_rounds: 1
  dagger_episodes: 2
evaluate:
  trials: 3
  sweep_points: 3
  sweep_trials: 2
