# fitrl run robust-fbcc: the robust recipe (configs/robust.yaml) with every learned run on FBCC's law
# (controller.law=fbcc: the residual on FBCC's nine gains, MDRL's controller; beyond the paper, issue 32), end to
# end with the robustness report. Measured on five seeds in the refit cell through benchmarks/reproduce/seeds.py
# (benchmarks/results/seeds_robust_fbcc.json, docs/robust.md): more robust than configs/run/robust.yaml on every
# seed, at more than twice its lateral force maxima.
# In the calibrated cell (seeds 0-4, benchmarks/results/seeds_robust_fbcc_impratio.json): student G1-G8 mean 74.12-84 %,
# PD - DR +14.37 / +9.25 / -1.5 / -0.75 / -2.63 points, force maxima 1.43-2.2x the default student's; the targets
# are not met. End to end (robust_fbcc_run_impratio.json, one seed, 50 trials per cell): 27.0 min on 2 cores, student
# G1-G8 mean 81.75 %, DR 67.75 %.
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
