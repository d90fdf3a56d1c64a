# fitrl run robust: the robust recipe (configs/robust.yaml, beyond the paper; issue 32) end to end, with the
# robustness report (eval/robustness.{json,png,md}, a "Robustness" section in report.md).
# Its recipe is measured on five seeds through benchmarks/reproduce/seeds.py (docs/robust.md); this pipeline end to
# end: benchmarks/results/robust_run.json (benchmarks.reproduce.default_run --config robust).
# DR on equal terms: every training run of a pipeline is trained on train.config, so DR gets the same
# margin term, validation cells and selection (it draws its fits over the whole range, as by default),
# and MTRL's env-step budget. MDRL is off: the issue compares the student with DR and FVFC-CP.
name: robust
train:
  config: robust
  overrides: []
baselines:
  mdrl:
    enabled: false
evaluate:
  robustness:
    enabled: true
