"""Deterministic evaluation during training (``eval.*``): the current actor on the evaluation tasks."""

from __future__ import annotations

from typing import Any

import numpy as np
from omegaconf import DictConfig

from fitrl.episodes import actor_policy, evaluate_tasks, make_policy_env

__all__ = ["EvalRunner"]


class EvalRunner:
    """``eval.trials`` deterministic episodes per task of ``actor`` (its envs built once, reused).

    The tasks are the training tasks with a task encoding (MTSAC), else the evaluation tasks (DR is
    trained on the whole range and evaluated on the subtasks). Returns
    ``{"tasks": {name: {success, reward, steps}}, "mean_success", "mean_reward"}``.
    """

    def __init__(self, cfg: DictConfig, meta: dict, setup, actor) -> None:
        self.cfg, self.meta, self.setup, self.actor = cfg, meta, setup, actor
        self.tasks = list(setup.train if setup.task_encoding else setup.eval)
        self._envs: dict[Any, Any] = {}

    def _make_env(self, tasks, n, slot_tasks=None):
        key = (n, tuple(slot_tasks) if slot_tasks is not None else None)
        if key not in self._envs:  # built once, reused by every evaluation (episode seeds are forced)
            kw = {} if slot_tasks is None else {"slot_tasks": list(slot_tasks)}
            self._envs[key] = make_policy_env(self.meta, tasks, n, seed=int(self.cfg.eval.seed), **kw)
        return self._envs[key]

    def __call__(self) -> dict[str, Any]:
        e = self.cfg.eval
        pol = actor_policy(self.actor, self.meta)
        cells, _ = evaluate_tasks(self._make_env, lambda env: pol, self.setup.method, self.tasks, int(e.trials),
                                  int(e.seed), max_envs=int(e.max_envs))
        per = {c.task: {"success": c.success_rate, "reward": c.mean_reward, "steps": c.mean_steps} for c in cells}
        return {"tasks": per, "mean_success": float(np.mean([c.success_rate for c in cells])),
                "mean_reward": float(np.mean([c.mean_reward for c in cells]))}
