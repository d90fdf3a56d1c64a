# the calibrated cell (fitrl.envs.cells): written by benchmarks/tools/calibrate_cell.py
values:
  start_gap_mm: 0.9422
  success_depth_mm: 3.049
  hand_eye_mm: 0.135
  hand_eye_deg: 0.21875
  friction_mean: 0.1576
  cup_stiffness_scale: 1.5959
  impratio: 67.125
  sensor_lever_mm: 53.18
fit:
  script: python -m benchmarks.tools.calibrate_cell --write-cell
  result: benchmarks/results/calibrate_cell.json
  objective_final: 2.1132
  start:
  - start_gap_mm: 0.9422
    success_depth_mm: 2.699
    hand_eye_mm: 0.135
    hand_eye_deg: 0.25
    friction_mean: 0.1576
    cup_stiffness_scale: 0.6309
    sensor_lever_mm: 34.43
    impratio: 1.0
  - start_gap_mm: 0.9422
    success_depth_mm: 2.699
    hand_eye_mm: 0.135
    hand_eye_deg: 0.25
    friction_mean: 0.1576
    cup_stiffness_scale: 0.6309
    sensor_lever_mm: 34.43
    impratio: 10.0
  - start_gap_mm: 0.9422
    success_depth_mm: 2.699
    hand_eye_mm: 0.135
    hand_eye_deg: 0.25
    friction_mean: 0.1576
    cup_stiffness_scale: 0.6309
    sensor_lever_mm: 34.43
    impratio: 30.0
  - start_gap_mm: 0.9422
    success_depth_mm: 2.699
    hand_eye_mm: 0.135
    hand_eye_deg: 0.25
    friction_mean: 0.1576
    cup_stiffness_scale: 0.6309
    sensor_lever_mm: 34.43
    impratio: 100.0
  - start_gap_mm: 0.9422
    success_depth_mm: 2.699
    hand_eye_mm: 0.06
    hand_eye_deg: 0.25
    friction_mean: 0.1576
    cup_stiffness_scale: 0.6309
    sensor_lever_mm: 34.43
    impratio: 100.0
  design: 0
  rounds: 3
  radius: 0.125
  trials: 50
  final_trials: 100
  evaluated: 43
  seed: 0
