# fvfc-cp gains tuned by benchmarks/tools/gain_search.py (loaded by fitrl.transforms.methods.tuned_gains).
# Re-tune: python -m benchmarks.tools.gain_search --method fvfc-cp --cell realistic-v1 --write-gains (see its docstring).
method: fvfc-cp
cell: realistic-v1
gains:
  k_Fx: 1.5366026548486464e-05
  k_Fy: 5.999999848427251e-05
  k_Fz: 8.216960836494314e-06
  k_Mx: -0.024968911222537655
  k_My: 0.029094326736988033
  k_Mz: 0.020861342227332352
  k_Vx: 0.03723085659120465
  k_Vy: 0.05711347258800491
  k_Valpha: 0.02753523275846682
  k_Vbeta: 0.018237726569337007
search:
  evaluated_sets: 96
  random_sets: 64
  local_sets: 32
  trials_per_set: 8
  final_sets: 6
  final_trials: 50
  holdout_trials: 100
  episodes: 5272
  variation: realistic
  vision: analytic
  seed: 0
  final_per_task:
    T1: 0.9
    T2: 1.0
    T3: 0.96
    T4: 0.94
  result: benchmarks/results/gain_search_fvfc-cp_realistic_v1.json
