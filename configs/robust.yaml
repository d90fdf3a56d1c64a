# The robust recipe (beyond the paper; issue 32): fitrl train --config robust, or fitrl run robust
# (configs/run/robust.yaml). Merged over configs/default.yaml (the paper-faithful default, unchanged).
#
# MEASURED in today's cell (realistic, impratio fitted) on seeds 0-4 (seeds_robust_impratio.json): the student's G1-G8
# mean is 60.62-66.75 % (default recipe 63.25-71.62 % on the same seeds, seeds_impratio_default5.json), T1-T4 mean
# 76.25 % (default 79.1 %); the targets are not met (docs/robust.md).
# MEASURED ON FIVE SEEDS in the refit cell (docs/robust.md; the tables in docs/learning.md): the student's
# G1-G8 mean is 74.25-83.5 % on seeds 0-4 (default recipe 73.37-81.75 % on the same seeds), DR under this recipe
# is level with it (PD - DR -1.7 points on G1-G8), and the targets are not met. The levers below are built
# and tested (tests/test_margin.py, tests/test_validation_select.py, tests/test_subtask_fits.py). The weights
# are first guesses, sized from Eq. 15's terms, not tuned.
#
# Levers on:
# - fits drawn over each subtask's interval at every reset (a batch's unknown fit, not four fixed pegs);
# - the failure-margin term (fitrl.envs.margin): -w * sum_i max(0, |F'_S,i| / F'_S,max,i - m)^2 per step.
#   w = 5, m = 0.7: at a bound it costs 5 * 0.3^2 = 0.45 per axis and step, about Eq. 15's force term at
#   2 N (0.2 / N) and under the failure reward k_f = -10 over the ~20 steps a rim contact lasts;
# - checkpoint selection on synthetic validation cells (fitrl.training.validation): none is G1-G8, a
#   default fit-sweep point or a cell of the robustness grid (fitrl.evaluation.robustness): fits beyond
#   the range at both ends, a hole without chamfer at a fit G7 does not have, a smaller chamfer, a bulged
#   peg lighter than G8's, a smaller chamfer beyond the range.
# Off here: env.hole_chamfer_draw_mm (per-episode hole chamfers, fitrl.envs.tolerances): no sourced tolerance
# for a 0.1 mm chamfer (ISO 2768-1's broken-edge table starts at 0.5 mm); give a range to turn it on.
# On FBCC's law (controller.law=fbcc, configs/run/robust-fbcc.yaml; docs/robust.md) in the refit cell the same recipe reaches a G1-G8
# mean of 93.5-97.5 % on the five seeds at 1.9-2.8x the default student's lateral force maxima; it is kept a
# choice, not this file's default, because of that force.
# In today's cell, seeds 0-4 (seeds_robust_fbcc_impratio.json): G1-G8 mean 74.12-84 % at 1.43-2.2x the default
# student's force maxima.
# eval.select=validation_worst (the weakest validation cell first) on FBCC's law in today's cell, seeds 1, 2, 4
# (seeds_robust_fbcc_vworst_impratio.json): G1-G8 mean -2.5 / -5.12 / -1.87 points against validation; not used.
# eval.validation_trials=100 on FBCC's law in today's cell, seeds 0-4 (seeds_robust_fbcc_v100_impratio.json): seed 3
# keeps a better step (G1-G8 +6.0 points), the others the same, at 1.24-1.47x the training time; DR on every seed
# on the same terms (seeds_robust_fbcc_v100_dr*_impratio.json): PD - DR +4.45 points on G1-G8 (recipe_compare_fbcc_v100_impratio.json).
# Not set here: fitrl run --config robust-fbcc with it (robust_fbcc_v100_run_impratio.json) kept the same actors and
# results as without, in 35.7 instead of 27.0 min; the FVFC law's run with it is not measured.
# network.critic_layer_norm (RLPD LayerNorm) on top of that, seeds 0-4 (seeds_robust_fbcc_v100_ln_impratio.json): level
# (G1-G8 80.65 against 80.68 %), not used. Not a lever here (exists, unmeasured): env.episode.axial_reward_exempt=past_rim.
fit:
  subtask_fits: interval
reward:
  margin_weight: 5.0
  margin_start: 0.7
eval:
  select: validation
  validation:
    - {fit_mm: -0.045}
    - {fit_mm: 0.045}
    - {fit_mm: -0.022, chamfer_mm: 0.0}
    - {fit_mm: 0.015, chamfer_mm: 0.05}
    - {fit_mm: -0.015, deform_um: 25.0}
    - {fit_mm: -0.055, chamfer_mm: 0.05}
