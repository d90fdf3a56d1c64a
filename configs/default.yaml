# fitrl train: the default run (FVFC-MTRL, METHOD.md §5). Every other config is merged over this
# file, and `key=value` overrides over both; a key that is not here is an error.
# Keys marked (run control) may change on --resume; all others are part of the config hash.

name: null             # (run control) run folder runs_dir/<name>; null: <config>-<algo>[-<task>]-s<seed>-<time>
runs_dir: runs         # (run control)
algo: mtsac            # mtsac | sac (STRL, one policy per task) | dr (domain randomisation) | mdrl
tasks: [T1, T2, T3, T4]  # task set of mtsac; the evaluation set of dr
task: T1               # the single training task of sac / mdrl
seed: 0
total_steps: 60000     # (run control) collected env transitions (sized for make run's 60-minute budget)
warmup_steps: 8000     # first transitions collected with the warm-up policy (collection.warmup_policy), no updates
utd: 0.5               # updates per collected transition (paper: 1; configs/paper.yaml)
threads: 1             # (run control) torch.set_num_threads; 1 measured fastest in the loop (39 ms/update vs 132 ms with 2 + OMP PASSIVE, 37 ms with 2 + ACTIVE on an idle machine, far worse ACTIVE under load)

fit:                   # METHOD.md §1 (mm)
  range_mm: [-0.04, 0.04]
  n_subtasks: 4        # Eq. 2
  dr_distribution: uniform  # dr: f drawn at every reset, uniform | batch (Eq. 1, truncated normal)
  dr_sigma_mm: 0.02    # Eq. 1 sigma for dr_distribution=batch
  subtask_fits: fixed  # mtsac, sac, mdrl: fixed (each subtask one peg, its interval's midpoint: METHOD.md §1) | interval (a fresh f ~ U(subtask interval) at every reset; on 5 seeds: fit sweep and G6 up, G7 down, benchmarks/results/seeds_default_interval.json)

env:
  vision: analytic     # analytic | rendered | ground_truth
  variation: realistic # none | realistic | one factor name (fitrl.envs.variation.FACTORS)
  variation_overrides: {}  # range overrides, e.g. {friction: [0.1, 0.3]}
  frames: 5            # m, Eq. 16
  episode:             # episode geometry (docs/episode_geometry.md; fitrl.envs.config.EpisodeConfig), mm
    success_depth_mm: 3.6  # H: success once the peg bottom is this deep below the hole mouth (reconstructed from Tables 4-5)
    start_gap_mm: 0.2      # peg bottom above the hole mouth at reset
    axial_reward_exempt: interference  # where Eq. 15's r_FM leaves F_z out: interference (every step of an interference fit, METHOD.md 2) | past_rim (only once the axial failure bound is lifted, past the rim: fitrl.envs.limits; with fit.subtask_fits=interval on 5 seeds: G7 up, G6 and the -0.04 mm sweep point down, benchmarks/results/seeds_default_interval_past_rim.json)

controller:            # Eq. 14 (fitrl.transforms.controller)
  k_hat: null          # 10 gains; null: DEFAULT_K_HAT (FVFC-CP). mdrl uses k_hat[:6] and k_V = 0
  action_map: residual # residual | bounds
  residual_fraction: 0.4  # a in [-1,1] spans k-hat +- 40 % of each half-range: k_Fz in [0, 1.2e-5] (benchmarks/studies/oracle_schedule.py)

network:
  preset: default      # fitrl.models.networks.NETWORK_PRESETS: default | paper | tiny
  batch_per_task: null # null: the preset's
  min_scale: 1.0e-4
  critic_layer_norm: false  # LayerNorm after each hidden layer of the critic heads (RLPD)

loss:
  gamma: 0.99
  tau: 0.005
  lr_actor: 3.0e-4
  lr_critic: 3.0e-4
  lr_alpha: 3.0e-4
  alpha_init: 0.01     # 1.0 kept the policy near uniform (entropy 6.7 -> 5.9 nats over 20k steps)
  target_entropy: auto # auto = -dim(a), or a number
  loss_function: l2    # critic distance: l2 (Eq. 19, squared error; teachers >= 95 % and students >= 98 % per subtask on 5 of 5 seeds, smooth_l1 3 and 4: benchmarks/results/seeds_default_l2.json) | smooth_l1 (TorchRL SACLoss default, Huber; every run trained at <= b99203c, and the seed tables but seeds_default_l2.json) | l1
  pcgrad: true         # Eq. 20 over per-task actor and critic gradients (mtsac only)
  pcgrad_reduction: mean  # mean | sum (PCGrad paper Alg. 1)
  pcgrad_scope: joint  # joint (both critics' gradients together) | per_critic (Eq. 20 per critic, as the paper; smooth-L1: lower T1 on 2 seeds; l2, 3 seeds: same T1-T4, G6/G7 no better, F_z higher: benchmarks/results/seeds_default_l2_per_critic.json)
  critic_warmup_updates: 0  # first updates train critics and alpha only
  lstm_recurrence: compiled  # compiled (torch.compile of the LSTM recurrences in the PCGrad update: same values to float rounding, faster; eager where compiling fails) | eager (every run trained at <= fcec9fc)
  adam_kernel: auto     # auto (PyTorch's fused Adam where the device supports it) | fused | per_parameter (the loop every run trained at <= febe533 used; not bit-equal to fused)

actor_average:         # Polyak average of the actor's weights (fitrl.training.averaging)
  tau: 0.0             # per update, in (0, 1]; 0 = off. On: the average is evaluated, kept as best/final actor

buffer:
  capacity_per_task: 100000
  storage: memmap      # memmap (files under the run folder) | lazy (RAM)

selector:
  mode: balanced       # Eq. 18: balanced | proportional (as printed) | uniform | difficulty (slots to the subtasks with lower recent success; needs collection.parallel_tasks=selector)
  warmup_mode: balanced  # used while warming up (fills every buffer; proportional alone locks on)
  floor: 0.1           # difficulty: each subtask's least share of the episodes, in (0, 1/n]
  ema: 0.05            # difficulty: rate of the per-subtask success average, per finished episode

collection:
  mode: parallel       # sequential (one robot, one episode at a time) | parallel (N envs)
  num_envs: 8          # parallel: N slots, round-robin over the training tasks
  frames_per_env: 2    # parallel: k, frames_per_batch = N * k
  parallel_tasks: round_robin  # parallel: round_robin (fixed slots) | selector (re-pick at reset)
  warmup_noise: 0.1    # std of the Gaussian action noise around a = 0 (k-hat) during warm-up
  warmup_policy: two_phase  # two_phase (fitrl.collectors.warmup: random soft-rim / stiff-inside k_Fz schedules) | noise (k-hat + noise)
  warmup_two_phase:    # two_phase: per-episode ranges, action units / mm of the robot's depth estimate
    entry: [0.5, 1.0]  # a_Fz until the switch (soft landing: k_Fz 0.9e-5..1.2e-5)
    inside: [-1.0, -0.5]  # a_Fz after it (stiff push: k_Fz 0..3e-6)
    switch_mm: [0.4, 1.2]
  backend: local       # local (in this process) | ray (Ray workers through TorchRL's RayCollector; pip install 'fitrl[ray]', docs/ray.md)
  workers: 1           # ray: collector workers (1 CPU each), each stepping num_envs / workers slots with its own seed
  ray_address: null    # ray: null starts a local cluster of `workers` CPUs; auto (RAY_ADDRESS, else this node's `ray start`) or host:port joins one

eval:                  # (run control) deterministic evaluation on the training tasks
  interval: 5000       # env steps; 0 = only at the end
  at_start: false      # also evaluate the untrained actor at step 0 (learning curves)
  online_too: false    # with actor_average on, also evaluate the online actor (eval_online/*, eval_online.jsonl)
  trials: 20           # per task
  seed: 1000           # selection seed set (report on another one with `fitrl evaluate`)
  select: mean         # best actor by: mean (mean success over the tasks, then mean reward) | worst_task (the weakest task's success, then mean success, then mean reward)
  select_untrained: false  # false: an actor evaluated before the first update (the warm-up's k-hat actor) is kept as best only until a trained one is evaluated (seed 3 kept its untrained actor: docs/learning.md)
  max_envs: 100

checkpoint:            # (run control)
  interval: 10000      # env steps; 0 = only at the end

logger:                # (run control) CSV (torchrl CSVLogger) is always written under logs/
  wandb: true          # offline unless WANDB_MODE says otherwise (disabled: off)
  project: fitrl
  log_interval: 100    # updates between loss/alpha logs (no host sync in between)
  progress: true       # tqdm bar
