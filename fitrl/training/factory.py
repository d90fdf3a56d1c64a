"""Factories from a validated config (TorchRL ``sota-implementations/sac/utils.py`` style).

Each ``make_*`` builds one piece from ``cfg`` (see ``configs/default.yaml``); :mod:`fitrl.training.build`
wires them. Algorithms (docs/method.md §4–5):

=========  ===================  ============  =====================================================
algo       method (evaluate)    tasks         notes
=========  ===================  ============  =====================================================
mtsac      fvfc-mtrl            ``tasks``     one actor/critic pair, one-hot task encoding, per-task
                                              α_j, buffers, PCGrad (Eqs. 16–21)
sac        fvfc-strl            ``task``      plain SAC on one subtask (one run per task)
dr         dr                   whole range   one policy, no one-hot, f drawn at every reset
                                              (uniform or Eq. 1) over ``fit.range_mm``
mdrl       mdrl                 ``task``      ``mdrl.controller``: fbcc (SAC on FBCC's gains, 9-D
                                              action, after [16]) | fvfc_kv0 (FVFC, k_V = 0, 6-D)
=========  ===================  ============  =====================================================
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch
from omegaconf import DictConfig
from torchrl.objectives import ValueEstimators

import fitrl
from fitrl.collectors import TaskSelector, make_task_buffers
from fitrl.collectors.factory import make_collector
from fitrl.collectors.warmup import TwoPhaseWarmup
from fitrl.envs.cells import cell_values
from fitrl.envs.config import SimConfig
from fitrl.envs.tasks import FitRange, Task, decompose_fit_range, sample_batch_fits
from fitrl.envs.tolerances import chamfer_draw_of
from fitrl.losses import MTSACLoss
from fitrl.models.networks import make_actor, make_qvalue, network_kwargs
from fitrl.training.config import ADAM_KERNELS, LSTM_RECURRENCES, batch_per_task, episode_mm, sim_config, to_container, variation_config
from fitrl.training.update import SACUpdater
from fitrl.transforms.controller import FVFCController
from fitrl.transforms.methods import method_spec

__all__ = [
    "ALGO_METHODS",
    "TaskSetup",
    "actor_meta",
    "make_buffers",
    "make_collector",
    "make_controller",
    "make_env",
    "make_loss",
    "make_networks",
    "make_selector",
    "make_task_setup",
    "make_updater",
]

ALGO_METHODS = {"mtsac": "fvfc-mtrl", "sac": "fvfc-strl", "dr": "dr", "mdrl": "mdrl"}
#: What each transition keeps in the replay buffer (enough for the loss and for distillation).
STORE_KEYS = ("observation", "action", "task_id", ("next", "observation"), ("next", "reward"),
              ("next", "done"), ("next", "terminated"), ("next", "truncated"))


@dataclass
class TaskSetup:
    """Training tasks (``task_id`` indexes them), evaluation tasks, DR fit sampler, method name."""

    train: list[Task]
    eval: list[Task]
    fit_sampler: Callable[[np.random.Generator], float] | None
    method: str
    task_encoding: bool

    @property
    def num_tasks(self) -> int:
        return len(self.train)


def make_task_setup(cfg: DictConfig) -> TaskSetup:
    lo, hi = (float(x) * 1e-3 for x in cfg.fit.range_mm)
    fr = FitRange(lo, hi)
    subtasks = {t.name: t for t in decompose_fit_range(fr, int(cfg.fit.n_subtasks))}
    method = ALGO_METHODS[cfg.algo]
    if cfg.algo == "mtsac":
        train = [subtasks[n] for n in cfg.tasks]
        return TaskSetup(train, list(train), None, method, True)
    if cfg.algo in ("sac", "mdrl"):
        return TaskSetup([subtasks[cfg.task]], [subtasks[cfg.task]], None, method, False)
    # dr: one task over the whole range, a fresh f at every reset
    whole = replace(decompose_fit_range(fr, 1)[0], name="DR")
    if cfg.fit.dr_distribution == "uniform":
        def sampler(rng: np.random.Generator) -> float:
            return float(rng.uniform(lo, hi))
    else:
        sigma = float(cfg.fit.dr_sigma_mm) * 1e-3

        def sampler(rng: np.random.Generator) -> float:
            return float(sample_batch_fits(fr, 1, sigma=sigma, rng=rng)[0])
    return TaskSetup([whole], [subtasks[n] for n in cfg.tasks], sampler, method, False)


def controller_settings(cfg: DictConfig, setup: TaskSetup) -> dict:
    """Plain-python controller settings (also stored in ``actor_meta.json``)."""
    k_hat = None if cfg.controller.k_hat is None else torch.tensor(list(cfg.controller.k_hat))  # None: the cell's
    mdrl = str(cfg.mdrl.controller) if cfg.algo == "mdrl" else None
    law = "fvfc" if mdrl else str(cfg.controller.law)
    spec = method_spec(setup.method, k_hat=k_hat, law=law, cell=str(cfg.env.cell),
                       **({"mdrl_controller": mdrl} if mdrl else {}))
    out = {"mode": spec.controller_mode, "k_hat": [float(str(np.float32(x))) for x in spec.k_hat.tolist()],
           "action_map": str(cfg.controller.action_map),
           "residual_fraction": float(cfg.controller.residual_fraction)}
    if mdrl:  # which law MDRL learned on (the mode says it too; old runs have neither key: fvfc_kv0)
        out["mdrl_controller"] = mdrl
    elif law != "fvfc":  # beyond the paper: MTRL / STRL / DR on FBCC's gains (runs without the key: fvfc)
        out["law"] = law
    return out


def make_controller(settings: dict) -> FVFCController:
    sim = SimConfig()
    return FVFCController(mode=settings["mode"], k_hat=torch.tensor(settings["k_hat"]),
                          action_map=settings["action_map"], residual_fraction=settings["residual_fraction"],
                          m_per_px=1e-3 / sim.camera.scale_px_per_mm, peg_height=sim.geometry.peg_height)


def make_env(cfg: DictConfig, setup: TaskSetup, *, num_envs: int, seed: int,
             slot_tasks: Sequence[int] | None = None, extra_transforms: Sequence = ()):
    """The training env (:func:`fitrl.transforms.agent_env.make_agent_env`), episodes of ``env.episode``, with
    the failure-margin term of ``reward.*`` (training only: evaluation envs pay Eq. 15, :mod:`fitrl.envs.margin`)."""
    from fitrl.transforms.agent_env import make_agent_env

    return make_agent_env(setup.train, num_envs, controller=make_controller(controller_settings(cfg, setup)),
                          config=sim_config(cfg),
                          vision=cfg.env.vision, variation=variation_config(cfg), frames=int(cfg.env.frames),
                          task_encoding=setup.task_encoding, slot_tasks=slot_tasks,
                          fit_sampler=setup.fit_sampler, seed=seed, extra_transforms=list(extra_transforms),
                          subtask_fits=str(cfg.fit.subtask_fits),
                          margin_weight=float(cfg.reward.margin_weight), margin_start=float(cfg.reward.margin_start),
                          chamfer_draw=chamfer_draw_of(to_container(cfg.env.hole_chamfer_draw_mm)
                                                       if cfg.env.hole_chamfer_draw_mm is not None else None))


def net_kwargs(cfg: DictConfig) -> dict:
    kw = network_kwargs(cfg.network.preset)
    return {**kw, "mlp_hidden": [int(h) for h in kw["mlp_hidden"]]}


def make_networks(cfg: DictConfig, obs_shape: Sequence[int], action_dim: int):
    """Actor and two separately built critics (twin Q)."""
    kw = {**net_kwargs(cfg)}
    kw["mlp_hidden"] = tuple(kw["mlp_hidden"])
    actor = make_actor(tuple(obs_shape), action_dim, min_scale=float(cfg.network.min_scale), **kw)
    qs = [make_qvalue(tuple(obs_shape), action_dim, layer_norm=bool(cfg.network.critic_layer_norm), **kw)
          for _ in range(2)]
    return actor, qs


def make_loss(cfg: DictConfig, actor, qvalues, num_tasks: int) -> MTSACLoss:
    te = cfg.loss.target_entropy
    loss = MTSACLoss(actor, list(qvalues), num_tasks=num_tasks, loss_function=cfg.loss.loss_function,
                     alpha_init=float(cfg.loss.alpha_init),
                     target_entropy="auto" if te == "auto" else float(te),
                     compile_recurrence=LSTM_RECURRENCES[str(cfg.loss.lstm_recurrence)])
    loss.make_value_estimator(ValueEstimators.TD0, gamma=float(cfg.loss.gamma))
    return loss


def make_updater(cfg: DictConfig, loss: MTSACLoss, seed: int) -> SACUpdater:
    lo = cfg.loss
    return SACUpdater(loss, lr_actor=float(lo.lr_actor), lr_critic=float(lo.lr_critic),
                      lr_alpha=float(lo.lr_alpha), tau=float(lo.tau), pcgrad=bool(lo.pcgrad),
                      pcgrad_reduction=lo.pcgrad_reduction, pcgrad_scope=str(lo.pcgrad_scope),
                      critic_warmup_updates=int(lo.critic_warmup_updates),
                      fused_adam=ADAM_KERNELS[str(lo.adam_kernel)], seed=seed, update_path=str(lo.update_path))


def make_buffers(cfg: DictConfig, num_tasks: int, scratch_dir: str | os.PathLike | None, seed: int):
    """RB_1 … RB_n (memmap files under ``scratch_dir`` or RAM)."""
    return make_task_buffers(num_tasks, int(cfg.buffer.capacity_per_task), batch_per_task(cfg),
                             storage=cfg.buffer.storage,
                             scratch_dir=scratch_dir if cfg.buffer.storage == "memmap" else None, seed=seed)


def make_selector(cfg: DictConfig, num_tasks: int, seed: int, mode: str | None = None) -> TaskSelector:
    return TaskSelector(num_tasks, mode=mode or cfg.selector.mode, seed=seed, floor=float(cfg.selector.floor),
                        ema=float(cfg.selector.ema))


def frames_per_batch(cfg: DictConfig) -> int:
    if cfg.collection.mode == "sequential":
        return 1
    return int(cfg.collection.num_envs) * int(cfg.collection.frames_per_env)


def collection_envs(cfg: DictConfig, setup: TaskSetup) -> tuple[int, list[int], bool]:
    """(num_envs, slot_tasks, reassign at reset) of the collection mode."""
    n = setup.num_tasks
    if cfg.collection.mode == "sequential":
        return 1, [0], True
    num = int(cfg.collection.num_envs)
    return num, [i % n for i in range(num)], cfg.collection.parallel_tasks == "selector" and n > 1


def make_warmup(cfg: DictConfig, action_dim: int, generator: torch.Generator) -> TwoPhaseWarmup | None:
    """The warm-up behaviour of ``collection.warmup_policy`` (``None``: k̂ + ``warmup_noise``)."""
    co = cfg.collection
    if co.warmup_policy == "noise" or action_dim == 0:
        return None
    tp = co.warmup_two_phase
    return TwoPhaseWarmup(action_dim, entry=list(tp.entry), inside=list(tp.inside), switch_mm=list(tp.switch_mm),
                          noise_std=float(co.warmup_noise), generator=generator)


def actor_meta(cfg: DictConfig, setup: TaskSetup, obs_shape, action_dim: int) -> dict:
    """What :func:`fitrl.models.saved_actor.load_actor` needs to rebuild the actor and
    :func:`fitrl.episodes.make_policy_env` its env."""
    return {
        "format": 1,
        "fitrl_version": fitrl.__version__,
        "algo": str(cfg.algo),
        "method": setup.method,
        "obs_shape": [int(x) for x in obs_shape],
        "action_dim": int(action_dim),
        "network": {**net_kwargs(cfg), "min_scale": float(cfg.network.min_scale)},
        "task_encoding": setup.task_encoding,
        "num_tasks": setup.num_tasks,
        "train_tasks": [t.name for t in setup.train],
        "eval_tasks": [t.name for t in setup.eval],
        "fit": {"range_mm": [float(x) for x in cfg.fit.range_mm], "n_subtasks": int(cfg.fit.n_subtasks),
                "dr_distribution": str(cfg.fit.dr_distribution), "dr_sigma_mm": float(cfg.fit.dr_sigma_mm)},
        "controller": controller_settings(cfg, setup),
        "env": {"cell": str(cfg.env.cell), "cell_values": cell_values(str(cfg.env.cell)),
                "vision": str(cfg.env.vision), "variation": str(cfg.env.variation),
                "variation_overrides": to_container(cfg.env.variation_overrides) or {},
                "frames": int(cfg.env.frames), "episode": episode_mm(cfg)},
        "seed": int(cfg.seed),
    }


def run_paths(run_dir: str | os.PathLike) -> dict[str, Path]:
    """The run folder layout."""
    r = Path(run_dir)
    return {"root": r, "config": r / "config.yaml", "checkpoints": r / "checkpoints", "buffers": r / "buffers",
            "live": r / "buffers" / "_live", "logs": r / "logs", "wandb": r / "wandb",
            "eval_log": r / "logs" / "eval.jsonl", "eval_online_log": r / "logs" / "eval_online.jsonl"}
