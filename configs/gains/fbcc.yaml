# fbcc gains tuned by benchmarks/tools/gain_search.py (loaded by fitrl.transforms.methods.tuned_gains).
# Re-tune: python -m benchmarks.tools.gain_search --method fbcc --write-gains (see its docstring).
method: fbcc
gains:
  k_Fx: 1.0509146852705257e-05
  k_Fy: 5.265059285664052e-06
  k_Fz: 8.914032364145431e-06
  k_Mx: -0.008667175010856242
  k_My: -0.015250279931029606
  k_Mz: 0.02134458209124944
  k_Cx: 0.024441222760169003
  k_Cy: 0.021449542460095877
  d_ins: 0.00039289782733595595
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
    T2: 0.88
    T3: 0.88
    T4: 0.86
  result: benchmarks/results/gain_search_fbcc_realistic.json
