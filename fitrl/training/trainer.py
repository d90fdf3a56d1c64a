"""The parts of a training run and what the loop does with them, one method per step of
:func:`fitrl.training.loop.train` (built by :func:`fitrl.training.build.build_trainer`)."""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig

from fitrl.collectors import TaskSelector, buffer_counts, extend_by_task, sample_all
from fitrl.collectors.schedule import CollectionPolicy
from fitrl.common.io import write_json_atomic
from fitrl.losses import MTSACLoss
from fitrl.models.saved_actor import save_actor
from fitrl.training.averaging import ActorAverage
from fitrl.training.checkpoint import (
    buffers_subdir,
    save_best,
    save_checkpoint,
    training_checkpoint,
)
from fitrl.training.device import CpuMirror, batch_to
from fitrl.training.evaluator import EvalRunner
from fitrl.training.validation import selection_key_validation, selection_key_validation_worst
from fitrl.training.factory import STORE_KEYS, TaskSetup
from fitrl.training.logs import EpisodeStats, RunLogger
from fitrl.training.metrics import TrainMetrics, eval_scalars
from fitrl.training.state import RunState
from fitrl.training.update import SACUpdater

__all__ = ["TaskChooser", "Trainer", "beats_best", "kept_step", "selection_key", "warming_up"]


def selection_key(res: dict[str, Any], mode: str = "mean") -> tuple[float, ...]:
    """The key a training evaluation ``res`` is ranked by for the best actor (higher is better).

    ``mean``: (mean success, mean reward). ``worst_task``: (the weakest task's success, mean success,
    mean reward): the target is every subtask, and one weak task is not averaged away. ``validation``:
    :func:`fitrl.training.validation.selection_key_validation` (the ``eval.validation`` cells too);
    ``validation_worst``: :func:`fitrl.training.validation.selection_key_validation_worst` (the weakest
    validation cell first).

    Examples:
        >>> r = {"tasks": {"T1": {"success": 0.8}, "T2": {"success": 1.0}}, "mean_success": 0.9, "mean_reward": 5.0}
        >>> selection_key(r, "worst_task")
        (0.8, 0.9, 5.0)
    """
    if mode == "mean":
        return (float(res["mean_success"]), float(res["mean_reward"]))
    if mode == "worst_task":
        worst = min(float(t["success"]) for t in res["tasks"].values())
        return (worst, float(res["mean_success"]), float(res["mean_reward"]))
    if mode == "validation":  # beyond the paper: fitrl.training.validation
        return selection_key_validation(res)
    if mode == "validation_worst":
        return selection_key_validation_worst(res)
    raise ValueError(f"eval.select={mode!r}: expected mean, worst_task, validation or validation_worst")


def beats_best(key: tuple[float, ...], trained: bool, best: dict[str, Any], select_untrained: bool = False) -> bool:
    """True if an evaluation with selection ``key`` (of a ``trained`` actor: one update or more) replaces
    the run's ``best`` (``run.best``: score None until the first evaluation).

    With ``select_untrained`` False a trained actor beats an untrained one (the warm-up's k-hat actor,
    evaluated before the first update) whatever the scores; among equals the higher key wins, the
    earlier on a tie. A best kept before these keys counts as trained, its key as (score, reward).

    Examples:
        >>> untrained = {"score": 0.96, "reward": 9.0, "key": [0.96, 9.0], "trained": False}
        >>> beats_best((0.90, 8.0), True, untrained), beats_best((0.90, 8.0), True, untrained, select_untrained=True)
        (True, False)
    """
    if best.get("score") is None:
        return True
    best_key = tuple(best.get("key") or (best["score"], best["reward"]))
    if not select_untrained:
        return (float(trained), *key) > (float(best.get("trained", True)), *best_key)
    return tuple(key) > best_key


def kept_step(evals: Sequence[dict[str, Any]], mode: str, select_untrained: bool = False) -> int | None:
    """The step whose actor a run would keep as best under ``eval.select=mode``, replaying its training
    evaluations (``logs/eval.jsonl`` records, in order) through :func:`selection_key` and :func:`beats_best`
    as :meth:`Trainer.evaluate` does. Reads another key's choice from a finished run without retraining; None
    for no evaluations.

    Examples:
        >>> evals = [{"step": 0, "updates": 0, "tasks": {"T1": {"success": 1.0}}, "mean_success": 1.0, "mean_reward": 9.0},
        ...          {"step": 5, "updates": 3, "tasks": {"T1": {"success": 0.5}}, "mean_success": 0.5, "mean_reward": 2.0}]
        >>> kept_step(evals, "mean"), kept_step(evals, "mean", select_untrained=True)
        (5, 0)
    """
    best: dict[str, Any] = {"score": None}
    for e in evals:
        key, trained = selection_key(e, mode), int(e["updates"]) > 0
        if beats_best(key, trained, best, select_untrained):
            best = {"score": key[0], "key": list(key), "trained": trained, "step": int(e["step"])}
    return best.get("step")


def warming_up(step: int, warmup_steps: int, buffers: Sequence) -> bool:
    """Warm-up behaviour until ``warmup_steps`` *and* until every task buffer holds data."""
    return step < warmup_steps or min(buffer_counts(buffers)) == 0


@dataclass(eq=False)
class TaskChooser:
    """Eq. 18 at every reset of a slot that re-picks its task (:class:`TaskSchedule`'s ``choose``):
    the warm-up selector while the policy warms up, the main one after."""

    selector: TaskSelector
    warmup_selector: TaskSelector
    buffers: list
    policy: CollectionPolicy | None = None  # set once the policy is built (the env exists before it)

    def __call__(self) -> int:
        sel = self.warmup_selector if self.policy.warming_up else self.selector
        return sel.select(buffer_counts(self.buffers))


@dataclass(eq=False)
class Trainer:
    """Everything a training run is made of; :attr:`run` and the ``state_dict`` of the parts are what a
    checkpoint keeps (:func:`fitrl.training.checkpoint.training_checkpoint`)."""

    cfg: DictConfig
    run_dir: str | Path
    paths: dict[str, Path]
    setup: TaskSetup
    run: RunState
    buffers: list  # RB_1 … RB_n, one per training task
    chooser: TaskChooser
    env: Any
    num_envs: int
    actor: torch.nn.Module  # the learner's (on ``device``)
    loss: MTSACLoss  # actor, twin critics, targets, log α_j
    updater: SACUpdater  # Adam, PCGrad, soft target update
    average: ActorAverage | None
    noise: torch.Generator  # warm-up noise
    policy: CollectionPolicy
    meta: dict
    eval_actor: torch.nn.Module  # evaluated, kept as best / final: the average when on (on the CPU)
    evaluator: EvalRunner
    online_evaluator: EvalRunner | None
    logger: RunLogger
    episodes: EpisodeStats
    metrics: TrainMetrics
    device: torch.device  # the learner's: networks, loss, optimisers, sampled batches
    mirror: CpuMirror  # the CPU actor(s) of collection and evaluation, refreshed after each round of updates
    last_eval: dict[str, Any] | None = field(default=None)
    #: collection.backend=ray: ``(updated) -> None`` sends the policy to the workers after a round of updates
    weight_push: Callable[[bool], None] | None = field(default=None)

    @property
    def names(self) -> list[str]:
        return [t.name for t in self.setup.train]

    @property
    def selector(self) -> TaskSelector:
        return self.chooser.selector

    @property
    def warmup_selector(self) -> TaskSelector:
        return self.chooser.warmup_selector

    # ------------------------------------------------------------------ the loop's steps
    def collect(self, batches: Iterator) -> int:
        """One collector batch into episode stats and the per-task buffers; returns its size."""
        t0 = time.perf_counter()
        data = next(batches).reshape(-1)
        self.metrics.t_collect += time.perf_counter() - t0
        k = data.numel()
        self.run.step += k
        self.episodes.add(data)
        for j, success in self.episodes.last:  # recent success per task (selector.mode=difficulty)
            self.selector.record(j, success > 0.5)
        extend_by_task(self.buffers, data.select(*STORE_KEYS))  # routed by task_id
        self.policy.warming_up = warming_up(self.run.step, int(self.cfg.warmup_steps), self.buffers)
        return k

    def update(self, k: int) -> None:
        """``utd`` gradient steps per collected transition (the fraction carries over), after warm-up."""
        if self.policy.warming_up:
            return
        run = self.run
        run.upd_credit += float(self.cfg.utd) * k
        n_upd = int(run.upd_credit)
        run.upd_credit -= n_upd
        t0 = time.perf_counter()
        for _ in range(n_upd):
            batch = batch_to(sample_all(self.buffers).reshape(-1), self.device)  # one mini-batch per task, B_1 … B_n
            self.metrics.stats.append(self.updater.update(batch))  # Eqs. 19-21, soft target update
            if self.average is not None:
                self.average.update()  # θ̄ ← (1 - τ) θ̄ + τ θ
        if n_upd:
            self.mirror.sync()  # the next batch is collected (and evaluated) with these weights
        self.metrics.t_update += time.perf_counter() - t0
        if self.weight_push is not None:  # Ray workers: the next batch is collected with these weights
            self.weight_push(n_upd > 0)

    def log(self) -> None:
        counts = buffer_counts(self.buffers)
        picked = [a + b for a, b in zip(self.selector.selection_counts, self.warmup_selector.selection_counts)]
        metrics = self.metrics.scalars(self.run.step, self.updater.updates, self.episodes, counts, picked)
        self.logger.log(metrics, self.run.step)

    def evaluate(self) -> dict[str, Any]:
        """Evaluate (and log) the actor; a better score keeps it as the best actor."""
        res = self.evaluator()
        self.run.last_eval_step = self.run.step
        self._log_eval(res, "eval", self.paths["eval_log"])
        if self.online_evaluator is not None:
            self._log_eval(self.online_evaluator(), "eval_online", self.paths["eval_online_log"])
        if self.cfg.eval.get("keep_actors", False):  # every evaluated actor, for selection after training
            save_actor(self.run_dir, self.eval_actor, self.meta, f"step:{self.run.step}", step=self.run.step,
                       mean_success=res["mean_success"], mean_reward=res["mean_reward"])
        key = selection_key(res, self.cfg.eval.select)
        trained = self.updater.updates > 0
        if beats_best(key, trained, self.run.best, bool(self.cfg.eval.select_untrained)):
            self._keep_best(res, key, trained)
        self.metrics.postfix["eval"] = f"{res['mean_success']:.2f}"
        self.last_eval = res
        return res

    def checkpoint(self) -> None:
        state = training_checkpoint(
            self.cfg, self.run, loss=self.loss, updater=self.updater, average=self.average,
            selector=self.selector, warmup_selector=self.warmup_selector, noise=self.noise,
            episodes=self.episodes.total, logger={"wandb_id": self.logger.wandb_id, "exp_name": self.exp_name},
            elapsed_s=self.run.elapsed_before + time.perf_counter() - self.metrics.t_start)
        save_checkpoint(self.run_dir, state, self.buffers)
        self.run.last_ckpt_step = self.run.step

    def finish(self) -> None:
        """Last log line, evaluation and checkpoint (unless just done), the final actor."""
        run, evals = self.run, int(self.cfg.eval.trials) > 0
        if self.metrics.pending(run.step):
            self.log()
        if evals and run.last_eval_step != run.step:
            self.evaluate()
        if run.last_ckpt_step != run.step:
            self.checkpoint()
        last = self.last_eval
        save_actor(self.run_dir, self.eval_actor, self.meta, "final", step=run.step,
                   **({"mean_success": last["mean_success"]} if last else {}))
        meta_file = Path(self.run_dir) / "actor_meta.json"
        st = json.loads(meta_file.read_text())
        st["buffers"] = buffers_subdir(run.step)  # the replay buffers saved with the last checkpoint
        write_json_atomic(meta_file, st)

    def write_summary(self) -> dict[str, Any]:
        """``summary.json`` (returned); drops the live memmap buffers (their saved copy stays)."""
        final_counts = buffer_counts(self.buffers)
        if self.cfg.buffer.storage == "memmap":  # the saved copy under buffers/step_N is what stays
            shutil.rmtree(self.paths["live"], ignore_errors=True)
        m, run = self.metrics, self.run
        wall = time.perf_counter() - m.t_start
        steps_run = run.step - run.start_step
        summary = {
            "run_dir": str(self.run_dir), "algo": str(self.cfg.algo), "method": self.setup.method,
            "tasks": self.names, "steps": run.step, "updates": self.updater.updates,
            "episodes": list(self.episodes.total), "buffer_counts": final_counts, "wall_s": round(wall, 2),
            "env_steps_per_s": round(steps_run / wall, 2) if wall > 0 else None,
            "collect_steps_per_s": round(steps_run / m.t_collect, 2) if m.t_collect > 0 else None,
            "update_ms": round(1e3 * m.t_update / max(self.updater.updates - run.start_updates, 1), 2),
            "final_eval": self.last_eval, "best": run.best,
            "alpha": [float(a) for a in self.loss.log_alpha.detach().exp()],
        }
        write_json_atomic(Path(self.run_dir) / "summary.json", summary)
        return summary

    # ------------------------------------------------------------------ helpers
    @property
    def exp_name(self) -> str:
        return Path(self.run_dir).name

    def banner(self) -> str:
        cfg, n, run, num_envs = self.cfg, self.setup, self.run, self.num_envs
        return (f"fitrl train: {cfg.algo} on {self.names} ({n.method}), {cfg.collection.mode} collection "
                f"({num_envs} env{'s' if num_envs > 1 else ''}), {int(cfg.total_steps)} steps, run folder "
                f"{self.run_dir}" + (f" (resumed at step {run.step})" if run.resumed else ""))

    def _log_eval(self, res: dict[str, Any], prefix: str, path: Path) -> None:
        self.logger.log(eval_scalars(res, prefix), self.run.step)
        with open(path, "a") as f:
            f.write(json.dumps({"step": self.run.step, "updates": self.updater.updates, **res}) + "\n")

    def _keep_best(self, res: dict[str, Any], key: tuple[float, ...], trained: bool) -> None:
        step = self.run.step
        self.run.best.update(score=res["mean_success"], reward=res["mean_reward"], step=step, key=list(key),
                             trained=bool(trained))
        save_actor(self.run_dir, self.eval_actor, self.meta, "best", step=step, mean_success=res["mean_success"],
                   mean_reward=res["mean_reward"])
        save_best(self.run_dir, self.cfg, step, res, self.loss, self.average)
