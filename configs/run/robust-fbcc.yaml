# fitrl run robust-fbcc: the robust recipe (configs/robust.yaml) with every learned run on FBCC's law
# (controller.law=fbcc: the residual on FBCC's nine gains, MDRL's controller; beyond the paper, issue 32), end to
# end with the robustness report. Measured on five seeds in the refit cell through benchmarks/reproduce/seeds.py
# (benchmarks/results/seeds_robust_fbcc.json, docs/robust.md): more robust than configs/run/robust.yaml on every
# seed, at more than twice its lateral force maxima.
# In the calibrated cell (seeds 0-2, benchmarks/results/seeds_robust_fbcc_impratio.json): student G1-G8 mean 77.12-84 %,
# PD - DR +14.37 / +9.25 / -1.5 points, force maxima 1.46-2.2x the default student's; the targets are not met.
# DR on equal terms: train.overrides reach every training run, so DR learns on the same law and recipe.
name: robust-fbcc
train:
  config: robust
  overrides: [controller.law=fbcc]
baselines:
  mdrl:
    enabled: false
evaluate:
  robustness:
    enabled: true
