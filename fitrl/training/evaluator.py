"""Deterministic evaluation during training (``eval.*``): the current actor on the evaluation tasks, and on
the ``eval.validation`` cells (:mod:`fitrl.training.validation`) where there are any."""

from __future__ import annotations

from typing import Any

import numpy as np
from omegaconf import DictConfig

from fitrl.episodes import actor_policy, episode_seed, evaluate_tasks, make_policy_env, run_episodes, summarise
from fitrl.training.validation import encoded_tasks, validation_tasks

__all__ = ["EvalRunner"]


class EvalRunner:
    """``eval.trials`` deterministic episodes per task of ``actor`` (its envs built once, reused).

    The tasks are the training tasks with a task encoding (MTSAC), else the evaluation tasks (DR is
    trained on the whole range and evaluated on the subtasks). Returns
    ``{"tasks": {name: {success, reward, steps}}, "mean_success", "mean_reward"}``, plus, with
    ``eval.validation`` cells, ``"validation": {V1: {success, reward, steps, fit_mm, geometry}, …}`` and
    ``"validation_mean_success"`` (``mean_success`` stays the tasks' alone). Each cell runs
    ``eval.validation_trials`` episodes (null: ``eval.trials``). Validation episodes have their
    own seeds (``episode_seed(eval.seed, fit.n_subtasks + i, k)``, after the subtasks' keys, so one-subtask
    runs draw the same ones, and a larger ``validation_trials`` runs the smaller one's episodes first); a task-encoded actor is told the subtask of
    :func:`fitrl.training.validation.encoded_index`.
    """

    def __init__(self, cfg: DictConfig, meta: dict, setup, actor) -> None:
        self.cfg, self.meta, self.setup, self.actor = cfg, meta, setup, actor
        self.tasks = list(setup.train if setup.task_encoding else setup.eval)
        self._envs: dict[Any, Any] = {}
        from fitrl.training.config import sim_config, to_container

        self.validation = validation_tasks(to_container(cfg.eval.validation) if "validation" in cfg.eval else [],
                                           default_chamfer=sim_config(cfg).geometry.chamfer)

    def _make_env(self, tasks, n, slot_tasks=None):
        key = (n, tuple(slot_tasks) if slot_tasks is not None else None)
        if key not in self._envs:  # built once, reused by every evaluation (episode seeds are forced)
            kw = {} if slot_tasks is None else {"slot_tasks": list(slot_tasks)}
            self._envs[key] = make_policy_env(self.meta, tasks, n, seed=int(self.cfg.eval.seed), **kw)
        return self._envs[key]

    def _validation_env(self, i: int, tasks, n: int, slot: int):
        key = ("validation", i, n)
        if key not in self._envs:
            self._envs[key] = make_policy_env(self.meta, tasks, n, seed=int(self.cfg.eval.seed), slot_tasks=[slot] * n)
        return self._envs[key]

    def _validate(self, pol) -> dict[str, dict]:
        e, out = self.cfg.eval, {}
        n = e.get("validation_trials")
        trials, seed, chunk = int(e.trials if n is None else n), int(e.seed), int(e.max_envs)
        first = int(self.cfg.fit.n_subtasks)  # the subtasks' episode keys are 0 .. n - 1
        for i, task in enumerate(self.validation):
            if self.setup.task_encoding:
                tasks, slot = encoded_tasks(task, self.setup.train)
            else:
                tasks, slot = [task], 0
            recs = []
            for start in range(0, trials, chunk):
                ks = list(range(start, min(trials, start + chunk)))
                env = self._validation_env(i, tasks, len(ks), slot)
                recs += run_episodes(env, pol, [episode_seed(seed, first + i, k) for k in ks],
                                     [slot] * len(ks), tasks, ks)
            c = summarise(self.setup.method, task, recs)
            out[task.name] = {"success": c.success_rate, "reward": c.mean_reward, "steps": c.mean_steps,
                              "fit_mm": round(task.fit * 1e3, 6), "geometry": dict(task.geometry)}
        return out

    def __call__(self) -> dict[str, Any]:
        e = self.cfg.eval
        pol = actor_policy(self.actor, self.meta)
        cells, _ = evaluate_tasks(self._make_env, lambda env: pol, self.setup.method, self.tasks, int(e.trials),
                                  int(e.seed), max_envs=int(e.max_envs))
        per = {c.task: {"success": c.success_rate, "reward": c.mean_reward, "steps": c.mean_steps} for c in cells}
        res = {"tasks": per, "mean_success": float(np.mean([c.success_rate for c in cells])),
               "mean_reward": float(np.mean([c.mean_reward for c in cells]))}
        if self.validation:
            res["validation"] = self._validate(pol)
            res["validation_mean_success"] = float(np.mean([v["success"] for v in res["validation"].values()]))
        return res
