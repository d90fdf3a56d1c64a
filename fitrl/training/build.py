"""A :class:`~fitrl.training.trainer.Trainer` from a config: the :mod:`factory` pieces, wired.

The order below is part of the result: the global RNGs are seeded once (new run) or restored from the
checkpoint right after the env and networks are built (resume), and each piece that draws random
numbers has its own seed off ``cfg.seed`` (buffers +1, selectors +2 / +3, PCGrad +4, warm-up noise +5,
env ``+ 1_000_003 x resumes``). Reordering it changes the numbers a seed gives.

The networks are built on the CPU (the same initial weights whatever the device) and moved to the
learner's ``device`` with the loss and the optimisers; the collection policy and the evaluations run CPU
actors (:class:`~fitrl.training.device.CpuMirror`: the learner's own modules on ``cpu``).
"""

from __future__ import annotations

import json
import random
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from fitrl.collectors.schedule import CollectionPolicy, TaskSchedule
from fitrl.common.io import write_json_atomic
from fitrl.training.averaging import ActorAverage
from fitrl.training.checkpoint import (
    prune_buffers,
    restore_buffers,
    restore_learner,
    restore_selectors,
    run_state_from_checkpoint,
)
from fitrl.training.config import batch_per_task, learner_device, to_container
from fitrl.training.device import CpuMirror
from fitrl.training.evaluator import EvalRunner
from fitrl.training.factory import (
    TaskSetup,
    actor_meta,
    collection_envs,
    make_buffers,
    make_env,
    make_loss,
    make_networks,
    make_selector,
    make_task_setup,
    make_updater,
    make_warmup,
    run_paths,
)
from fitrl.training.logs import EpisodeStats, RunLogger, trim_logs
from fitrl.training.metrics import TrainMetrics
from fitrl.training.state import RunState
from fitrl.training.trainer import TaskChooser, Trainer, warming_up

__all__ = ["build_trainer", "seed_everything"]


def seed_everything(seed: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def build_trainer(cfg: DictConfig, run_dir: str | Path, state: dict[str, Any] | None = None) -> Trainer:
    """Every part of a run in ``run_dir``, new or (``state``: its last checkpoint) resumed.

    ``collection.backend: ray``: the Ray cluster is started or joined first (an unreachable or too
    small one fails before anything is built) and the env is a
    :class:`~fitrl.collectors.ray_collection.RayWorkers`, one env per worker (:func:`_ray_workers`).
    """
    if cfg.collection.backend != "ray":
        return _build(cfg, run_dir, state, None)
    from fitrl.collectors.ray_collection import connect

    session = connect(cfg.collection.ray_address, int(cfg.collection.workers))
    try:
        return _build(cfg, run_dir, state, session)
    except BaseException:
        session.close()
        raise


def _build(cfg: DictConfig, run_dir: str | Path, state: dict[str, Any] | None, session) -> Trainer:
    paths, seed = run_paths(run_dir), int(cfg.seed)
    if state is None:
        seed_everything(seed)
    setup = make_task_setup(cfg)
    run = RunState() if state is None else run_state_from_checkpoint(state)
    chooser = _buffers_and_selectors(cfg, setup, run_dir, paths, run, state)

    num_envs, slot_tasks, reassign = collection_envs(cfg, setup)
    if session is None:
        env = make_env(cfg, setup, num_envs=num_envs, seed=seed + 1_000_003 * run.resumes,  # a resume: fresh episodes
                       slot_tasks=slot_tasks, extra_transforms=[TaskSchedule(chooser)] if reassign else [])
        specs = env
    else:  # the workers step the envs (round-robin slots only: validate_config); one slot here for the specs
        specs = make_env(cfg, setup, num_envs=1, seed=seed + 1_000_003 * run.resumes, slot_tasks=slot_tasks[:1])
        env = _ray_workers(cfg, setup, run_dir, run, session, slot_tasks)
    obs_shape = tuple(specs.observation_spec["observation"].shape[-2:])
    action_dim = int(specs.action_spec.shape[-1])
    device = learner_device(str(cfg.device))
    # built on the CPU (the same initial weights on every device), then moved: networks, loss, optimisers
    learner_actor, qvalues = make_networks(cfg, obs_shape, action_dim)
    learner_actor, qvalues = learner_actor.to(device), [q.to(device) for q in qvalues]
    loss = make_loss(cfg, learner_actor, qvalues, setup.num_tasks).to(device)  # + the value estimator's buffers
    updater = make_updater(cfg, loss, seed + 4)
    noise = torch.Generator().manual_seed(seed + 5)
    tau_avg = float(cfg.actor_average.tau)
    average = ActorAverage(learner_actor, tau_avg) if tau_avg > 0 else None
    if state is not None:
        restore_learner(state, loss=loss, updater=updater, average=average, noise=noise)
    # collection and evaluation run on the CPU: the learner's modules there, else CPU copies (mirror.sync)
    mirror = CpuMirror(device)
    cpu_actor = mirror.cpu(learner_actor)
    cpu_average = None if average is None else mirror.cpu(average.module)
    mirror.sync()

    policy = CollectionPolicy(cpu_actor, action_dim, float(cfg.collection.warmup_noise), noise,
                              warming_up=warming_up(run.step, int(cfg.warmup_steps), chooser.buffers),
                              warmup=make_warmup(cfg, action_dim, noise))
    chooser.policy = policy
    meta = actor_meta(cfg, setup, obs_shape, action_dim)
    _write_actor_meta(Path(run_dir) / "actor_meta.json", meta, keep_old=state is not None)
    eval_actor = cpu_actor if cpu_average is None else cpu_average  # evaluated, kept as best / final
    evaluator = EvalRunner(cfg, meta, setup, eval_actor)
    online_evaluator = (EvalRunner(cfg, meta, setup, cpu_actor)
                        if average is not None and bool(cfg.eval.online_too) else None)

    logger = RunLogger(paths["logs"], Path(run_dir).name, wandb_dir=paths["wandb"] if cfg.logger.wandb else None,
                       wandb_id=run.wandb_id, project=str(cfg.logger.project),
                       config=None if state is not None else to_container(cfg))
    names = [t.name for t in setup.train]
    episodes = EpisodeStats(names)
    if state is not None:
        episodes.total = [int(x) for x in state["episodes"]]
    metrics = TrainMetrics(updater.stat_names(), names, run.step, updater.updates, int(cfg.logger.log_interval))
    return Trainer(cfg=cfg, run_dir=run_dir, paths=paths, setup=setup, run=run, buffers=chooser.buffers,
                   chooser=chooser, env=env, num_envs=num_envs, actor=learner_actor, loss=loss, updater=updater,
                   average=average, noise=noise, policy=policy, meta=meta, eval_actor=eval_actor,
                   device=device, mirror=mirror,
                   evaluator=evaluator, online_evaluator=online_evaluator,
                   logger=logger, episodes=episodes, metrics=metrics,
                   weight_push=None if session is None else env.after_updates)


def _ray_workers(cfg: DictConfig, setup: TaskSetup, run_dir, run: RunState, session, slot_tasks: list[int]):
    """One env factory per Ray worker: slots ``w·N/W …`` of the round-robin list, env seed
    ``seed + 1_000_003 x resumes + 1000 w`` (worker 0: the local env's), warm-up RNG ``seed + 5 + …``."""
    from fitrl.collectors.ray_collection import RayWorkers, WorkerEnv, split_slots, worker_seeds

    w, seed, fresh = int(cfg.collection.workers), int(cfg.seed), 1_000_003 * run.resumes
    slots = split_slots(slot_tasks, w)
    env_fns = [WorkerEnv(partial(make_env, cfg, setup, num_envs=len(s), seed=es, slot_tasks=s))
               for s, es in zip(slots, worker_seeds(seed + fresh, w))]

    def resume_hint() -> str:
        if run.last_ckpt_step < 0:
            return (f"the run stopped at step {run.step} before its first checkpoint (checkpoint.interval="
                    f"{cfg.checkpoint.interval}): nothing to resume; start it again under another name")
        return (f"the run stopped at step {run.step}; its last checkpoint (step {run.last_ckpt_step}) keeps the "
                f"networks, optimisers, selectors and replay buffers up to there: continue with "
                f"`fitrl train --resume {run_dir}`")

    return RayWorkers(env_fns, session, policy_seeds=worker_seeds(seed + 5 + fresh, w), slot_tasks=slots,
                      task_names=[t.name for t in setup.train], resume_hint=resume_hint)


def _buffers_and_selectors(cfg: DictConfig, setup: TaskSetup, run_dir, paths: dict, run: RunState,
                           state: dict[str, Any] | None) -> TaskChooser:
    """Per-task replay buffers (new, or the checkpoint's copy) and the two task selectors (Eq. 18)."""
    seed, n = int(cfg.seed), setup.num_tasks
    if state is not None:
        prune_buffers(run_dir, keep=Path(state["buffers_dir"]).name)
        trim_logs(paths["logs"], run.step)  # a resumed run logs the steps after its checkpoint again
        buffers = restore_buffers(run_dir, state, paths["live"], cfg.buffer.storage, batch_per_task(cfg))
    else:
        buffers = make_buffers(cfg, n, paths["live"], seed + 1)
    selector = make_selector(cfg, n, seed + 2)
    warmup_selector = make_selector(cfg, n, seed + 3, mode=cfg.selector.warmup_mode)
    if state is not None:
        restore_selectors(state, selector, warmup_selector)
    return TaskChooser(selector, warmup_selector, buffers)


def _write_actor_meta(path: Path, meta: dict, keep_old: bool) -> None:
    """``actor_meta.json`` (a resumed run keeps keys written after its start, e.g. ``buffers``)."""
    old = json.loads(path.read_text()) if keep_old and path.exists() else {}
    write_json_atomic(path, {**old, **meta})
