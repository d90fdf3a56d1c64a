# the first calibrated cell (fitrl.envs.cells, "realistic-v1"): written by benchmarks/tools/calibrate_cell.py as
# configs/cells/realistic.yaml on 2026-12-24 (impratio held at 1: not yet a cell parameter), renamed when the
# refit with impratio free became "realistic"
values:
  start_gap_mm: 0.9422
  success_depth_mm: 2.699
  hand_eye_mm: 0.135
  hand_eye_deg: 0.25
  friction_mean: 0.1576
  cup_stiffness_scale: 0.6309
  impratio: 1.0
  sensor_lever_mm: 34.43
fit:
  script: python -m benchmarks.tools.calibrate_cell --write-cell
  result: benchmarks/results/calibrate_cell_v1.json
  objective_final: 3.275
  start:
  - start_gap_mm: 0.9422
    success_depth_mm: 3.049
    hand_eye_mm: 0.0601
    hand_eye_deg: 0.25
    friction_mean: 0.2201
    cup_stiffness_scale: 0.6309
    sensor_lever_mm: 53.18
  - start_gap_mm: 0.9422
    success_depth_mm: 3.049
    hand_eye_mm: 0.1
    hand_eye_deg: 0.25
    friction_mean: 0.2201
    cup_stiffness_scale: 0.6309
    sensor_lever_mm: 53.18
  - start_gap_mm: 0.9422
    success_depth_mm: 3.049
    hand_eye_mm: 0.14
    hand_eye_deg: 0.25
    friction_mean: 0.2201
    cup_stiffness_scale: 0.6309
    sensor_lever_mm: 53.18
  design: 0
  rounds: 3
  radius: 0.125
  trials: 50
  final_trials: 100
  evaluated: 42
  seed: 0
