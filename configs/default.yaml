# fitrl train: the default run (FVFC-MTRL, docs/method.md §5). Every other config is merged over this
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
threads: 1             # (run control) torch.set_num_threads, an integer >= 1 (fitrl sets OMP_WAIT_POLICY=PASSIVE unless you set it; docs/performance.md)
device: auto           # (run control) the learner's device (networks, loss, optimisers, sampled batches): cpu | cuda | auto (cuda where available, else cpu); the env and collection stay on the CPU

fit:                   # fit amounts f = d_hole - d_peg in mm, f < 0 interference (docs/method.md §1)
  range_mm: [-0.04, 0.04]
  n_subtasks: 4        # Eq. 2
  dr_distribution: uniform  # dr: f drawn at every reset, uniform | batch (Eq. 1, truncated normal)
  dr_sigma_mm: 0.02    # Eq. 1 sigma for dr_distribution=batch
  subtask_fits: fixed  # mtsac, sac, mdrl: fixed (each subtask one peg at its interval's midpoint, the paper's reading) | interval (a fresh f ~ U(subtask interval) at every reset); docs/method.md §1, measured in docs/learning.md

env:
  cell: realistic      # realistic (the calibrated cell, configs/cells/realistic.yaml) | realistic-v0 (the cell before the calibration) | realistic-hard-friction (realistic with impratio 100, a probe); fitrl.envs.cells, docs/simulator.md
  vision: analytic     # analytic | rendered | ground_truth
  variation: realistic # none | realistic | one factor name (fitrl.envs.variation.FACTORS)
  variation_overrides: {}  # range overrides, e.g. {friction: [0.1, 0.3]}
  frames: 5            # m, Eq. 16
  episode:             # episode geometry (docs/episode_geometry.md; fitrl.envs.config.EpisodeConfig), mm
    success_depth_mm: null  # H: success once the peg bottom is this deep below the hole mouth; null: the cell's (calibrated)
    start_gap_mm: null      # peg bottom above the hole mouth at reset; null: the cell's (calibrated)
    axial_reward_exempt: interference  # where Eq. 15's r_FM leaves F_z out: interference (every step of an interference fit) | past_rim (only once the axial failure bound is lifted, past the rim: fitrl.envs.limits); docs/method.md §2.3, measured in docs/learning.md
  hole_chamfer_draw_mm: null  # beyond the paper: [low, high] mm, a fresh 45-degree hole chamfer per training episode (5 um grid); never 0 nor the robustness grid's 0.025 / 0.05 mm; no default range (fitrl.envs.tolerances)

reward:                # beyond the paper's Eq. 15 (fitrl.envs.margin; docs/method.md §2.3 "Failure margin"); training envs only
  margin_weight: 0.0   # w >= 0: - w * sum over the F'_S axes of max(0, |F'_S,i| / F'_S,max,i - margin_start)^2 per step; 0 = Eq. 15 exactly
  margin_start: 0.7    # in [0, 1): the share of each bound below which the term pays nothing

controller:            # Eq. 14 (fitrl.transforms.controller; docs/method.md §3.5)
  law: fvfc            # mtsac | sac | dr: fvfc (Eqs. 7-9, the paper) | fbcc (beyond the paper: the same residual on FBCC's 9 gains around env.cell's tuned set (realistic: configs/gains/fbcc.yaml), as MDRL's; k_hat unused); algo=mdrl: mdrl.controller picks
  k_hat: null          # 10 gains inside Table 2's bounds; null: env.cell's FVFC-CP k̂ (realistic: DEFAULT_K_HAT; fitrl.transforms.cell_gains). mdrl with mdrl.controller=fvfc_kv0 uses k_hat[:6] and k_V = 0
  action_map: residual # residual (k-hat + a x fraction x half range, clipped) | bounds (a = -1/0/+1 at low/k-hat/high)
  residual_fraction: 0.4  # residual map, in (0, 1]: a in [-1, 1] spans k-hat +- this fraction of each half-range (0.4: k_Fz in [0, 1.17e-5] around the calibrated k-hat; the first fit's: [2.2e-6, 1.42e-5]); why 0.4: docs/learning.md, "Residual range"

mdrl:                  # algo=mdrl only (fitrl.transforms.mdrl; docs/method.md §4)
  controller: fbcc     # fbcc (after [16]: SAC on FBCC's 9 gains, residual around configs/gains/fbcc.yaml mapped into FBCC's gain box) | fvfc_kv0 (fitrl <= 0.3: the FVFC with k_V = 0, 6 gains)

network:               # docs/method.md §5.1
  preset: default      # fitrl.models.networks.NETWORK_PRESETS: default | paper | tiny
  batch_per_task: null # null: the preset's
  min_scale: 1.0e-4    # > 0: lower bound of the actor's (pre-tanh) standard deviation
  critic_layer_norm: false  # LayerNorm after each hidden layer of the critic heads (RLPD)

loss:                  # MTSAC, Eqs. 19-21 (docs/method.md §5.3-5.4)
  gamma: 0.99          # discount, in (0, 1) (not in the paper)
  tau: 0.005           # soft target update rate, in (0, 1] (not in the paper)
  lr_actor: 3.0e-4     # Adam learning rates, > 0 (Table 2: 3e-4)
  lr_critic: 3.0e-4
  lr_alpha: 3.0e-4
  alpha_init: 0.01     # initial entropy weight alpha_j of every task, > 0; why 0.01: docs/learning.md, "Entropy weight"
  target_entropy: auto # auto = -dim(a), or a number
  loss_function: l2    # critic distance of Eq. 19: l2 (squared error, as the paper) | smooth_l1 (Huber, TorchRL SACLoss's default) | l1; measured in docs/learning.md
  pcgrad: true         # Eq. 20 over per-task actor and critic gradients (mtsac only; docs/method.md §5.4)
  pcgrad_reduction: mean  # mean | sum (PCGrad paper Alg. 1)
  pcgrad_scope: joint  # joint (both critics' gradients projected together) | per_critic (Eq. 20 per critic, as the paper writes it); measured in docs/learning.md
  critic_warmup_updates: 0  # integer >= 0: the first updates train critics and alpha only
  lstm_recurrence: compiled  # compiled (torch.compile of the LSTM recurrences in the PCGrad update: same values to float rounding; eager where compiling fails) | eager; docs/performance.md
  adam_kernel: auto     # auto (PyTorch's fused Adam where the device supports it) | fused | per_parameter (one Adam step per parameter tensor; not bit-equal to fused)
  update_path: auto   # auto (fused where it applies: PCGrad over 2+ tasks on fitrl's networks; else reference) | reference (MTSACLoss.task_gradients, then PCGrad, Adam, SoftUpdate) | fused (the same step as two graphs, compiled with lstm_recurrence, fitrl.losses.fused: equal to float rounding; refused without PCGrad over 2+ tasks); docs/performance.md

actor_average:         # Polyak average of the actor's weights (fitrl.training.averaging)
  tau: 0.0             # per update, in (0, 1]; 0 = off. On: the average is evaluated, kept as best/final actor

buffer:
  capacity_per_task: 100000
  storage: memmap      # memmap (files under the run folder) | lazy (RAM)

selector:
  mode: balanced       # Eq. 18 (docs/method.md §5.2): balanced | proportional (as printed) | uniform | difficulty (slots to the subtasks with lower recent success; needs collection.parallel_tasks=selector)
  warmup_mode: balanced  # used while warming up (fills every buffer; proportional alone locks on)
  floor: 0.1           # difficulty: each subtask's least share of the episodes, in (0, 1/n]
  ema: 0.05            # difficulty: rate of the per-subtask success average, per finished episode

collection:            # docs/method.md §5.5
  mode: parallel       # sequential (one robot, one episode at a time) | parallel (N envs)
  num_envs: 8          # parallel: N slots, round-robin over the training tasks
  frames_per_env: 2    # parallel: k, frames_per_batch = N * k
  parallel_tasks: round_robin  # parallel: round_robin (fixed slots) | selector (re-pick at reset)
  warmup_noise: 0.1    # std of the Gaussian action noise around a = 0 (k-hat) during warm-up
  warmup_policy: two_phase  # two_phase (fitrl.collectors.warmup: random soft-rim / stiff-inside k_Fz schedules) | noise (k-hat + noise)
  warmup_two_phase:    # two_phase: per-episode ranges, action units / mm of the robot's depth estimate
    entry: [0.5, 1.0]  # a_Fz until the switch (soft landing: k_Fz 8.7e-6..1.17e-5)
    inside: [-1.0, -0.5]  # a_Fz after it (stiff push: k_Fz 0..2.7e-6)
    switch_mm: [0.4, 1.2]
  backend: local       # local (in this process) | ray (Ray workers through TorchRL's RayCollector; pip install 'fitrl[ray]', docs/ray.md)
  workers: 1           # ray: collector workers (1 CPU each), each stepping num_envs / workers slots with its own seed
  ray_address: null    # ray: null starts a local cluster of `workers` CPUs; auto (RAY_ADDRESS, else this node's `ray start`) or host:port joins one

eval:                  # (run control) deterministic evaluation on the training tasks
  interval: 5000       # env steps; 0 = only at the end
  at_start: false      # also evaluate the untrained actor at step 0 (learning curves)
  online_too: false    # with actor_average on, also evaluate the online actor (eval_online/*, eval_online.jsonl)
  trials: 20           # per task
  keep_actors: false   # true: every evaluated actor kept as actors/step_N.pt (load it as which=step:N), to select after training
  validation_trials: null  # episodes per eval.validation cell; null = eval.trials (more: a steadier selection key, each costs evaluation time)
  seed: 1000           # selection seed set (report on another one with `fitrl evaluate`)
  select: mean         # best actor by: mean (mean success over the tasks, then mean reward) | worst_task (the weakest task's success, then mean success, then mean reward) | validation (beyond the paper: mean success over the tasks and eval.validation's cells, then the weakest cell, then mean reward)
  select_untrained: false  # false: an actor evaluated before the first update (the warm-up's k-hat actor) is kept as best only until a trained one is evaluated | true: it competes with the trained ones (docs/learning.md)
  max_envs: 100
  validation: []       # synthetic cells evaluated beside the tasks, e.g. [{fit_mm: -0.045, chamfer_mm: 0.05}] (keys fit_mm, chamfer_mm, deform_um, edge_break_um); never G1-G8 nor a fit-sweep point (fitrl.training.validation)

checkpoint:            # (run control)
  interval: 10000      # env steps; 0 = only at the end

logger:                # (run control) CSV (torchrl CSVLogger) is always written under logs/
  wandb: true          # offline unless WANDB_MODE says otherwise (disabled: off)
  project: fitrl
  log_interval: 100    # updates between loss/alpha logs (no host sync in between)
  progress: true       # tqdm bar
