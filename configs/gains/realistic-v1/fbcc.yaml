# fbcc gains tuned by benchmarks/tools/gain_search.py (loaded by fitrl.transforms.methods.tuned_gains).
# Re-tune: python -m benchmarks.tools.gain_search --method fbcc --cell realistic-v1 --write-gains (see its docstring).
method: fbcc
cell: realistic-v1
gains:
  k_Fx: 3.4384897685685424e-05
  k_Fy: 2.476001794042903e-05
  k_Fz: 4.906302361950782e-06
  k_Mx: 0.012161340692685756
  k_My: -0.012738782905029184
  k_Mz: 0.014761590491463236
  k_Cx: 0.022224872523948114
  k_Cy: 0.02552288966763585
  d_ins: 0.000800182483078312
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
    T1: 0.98
    T2: 0.96
    T3: 0.98
    T4: 0.96
  result: benchmarks/results/gain_search_fbcc_realistic_v1.json
