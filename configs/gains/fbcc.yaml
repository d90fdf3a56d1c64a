# fbcc gains tuned by benchmarks/tools/gain_search.py (loaded by fitrl.transforms.methods.tuned_gains).
# Re-tune: python -m benchmarks.tools.gain_search --method fbcc --write-gains (see its docstring).
method: fbcc
gains:
  k_Fx: 5.7304330987300954e-05
  k_Fy: 1.426622332599832e-05
  k_Fz: 4.049202857146043e-06
  k_Mx: 0.02572911740296995
  k_My: 0.021675905759792377
  k_Mz: 0.009767956536319185
  k_Cx: 0.05608029650758532
  k_Cy: 0.052859559272205224
  d_ins: 0.000740109782396555
search:
  evaluated_sets: 96
  random_sets: 64
  local_sets: 32
  trials_per_set: 8
  final_sets: 6
  final_trials: 50
  holdout_trials: 100
  episodes: 5872
  variation: realistic
  vision: analytic
  seed: 0
  final_per_task:
    T1: 0.9
    T2: 0.96
    T3: 0.96
    T4: 0.92
  result: benchmarks/results/gain_search_fbcc_realistic.json
