"""Seeded episodes of a policy: the episode seeds, the one rollout loop, per-episode records and per-task
cells (paper §4.3–4.4), and the env, controller and policy a saved actor expects. Training's periodic
evaluation, ``fitrl evaluate`` and distillation all run their episodes through this layer."""

from fitrl.episodes.policy_env import (
    actor_policy,
    controller_from_meta,
    make_policy_env,
    policy_tasks,
    sim_config_from_meta,
)
from fitrl.episodes.rollout import (
    CellResult,
    EpisodeRecord,
    Policy,
    Step,
    episode_keys,
    episode_seed,
    evaluate_tasks,
    rollout_steps,
    run_episodes,
    summarise,
    zero_policy,
)

__all__ = [
    "CellResult",
    "EpisodeRecord",
    "Policy",
    "Step",
    "actor_policy",
    "controller_from_meta",
    "episode_keys",
    "episode_seed",
    "evaluate_tasks",
    "make_policy_env",
    "policy_tasks",
    "rollout_steps",
    "run_episodes",
    "sim_config_from_meta",
    "summarise",
    "zero_policy",
]
