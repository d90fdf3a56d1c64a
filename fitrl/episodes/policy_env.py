"""The env a saved actor expects, rebuilt from its ``actor_meta.json`` (:mod:`fitrl.models.saved_actor`).

The meta records the controller (Eq. 14 mapping, k̂), the env (vision, variation, frames, episode
geometry), the task encoding and the task lists; these functions turn it back into the
:class:`~fitrl.transforms.controller.FVFCController`, the :class:`~fitrl.envs.config.SimConfig`, the
:class:`~fitrl.envs.tasks.Task` list and the agent env, and the actor into a deterministic policy for
:func:`fitrl.episodes.rollout.run_episodes` / :func:`~fitrl.episodes.rollout.evaluate_tasks`.

Examples:
    A trained actor comes with ``actor, meta = load_actor("runs/<name>")``; here an untrained one and a
    meta written by hand (a single-task actor of the four-subtask fit range, three frames):

    >>> from fitrl.models.saved_actor import build_actor
    >>> from fitrl.transforms.controller import DEFAULT_K_HAT
    >>> meta = {"algo": "mtsac", "fit": {"range_mm": [-0.04, 0.04], "n_subtasks": 4},
    ...         "train_tasks": ["T1", "T2", "T3", "T4"], "eval_tasks": ["T1", "T4"], "task_encoding": False,
    ...         "controller": {"mode": "fvfc", "k_hat": DEFAULT_K_HAT.tolist(), "action_map": "residual",
    ...                        "residual_fraction": 0.2},
    ...         "env": {"vision": "analytic", "variation": "none", "frames": 3},
    ...         "obs_shape": [3, 29], "action_dim": 10, "network": {}}
    >>> [t.name for t in policy_tasks(meta)]
    ['T1', 'T4']
    >>> env = make_policy_env(meta, num_envs=2, seed=0)
    >>> td = actor_policy(build_actor(meta), meta)(env.reset())
    >>> td["observation"].shape, td["action"].shape
    (torch.Size([2, 3, 29]), torch.Size([2, 10]))
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Sequence

import torch
from tensordict import TensorDictBase
from torchrl.envs import ExplorationType, TransformedEnv, set_exploration_type

from fitrl.envs.config import EpisodeConfig, SimConfig
from fitrl.envs.tasks import FitRange, Task, decompose_fit_range
from fitrl.envs.cells import CELL_NAMES, cell_sim_config, cell_values, cell_variation
from fitrl.envs.variation import VariationConfig
from fitrl.episodes.rollout import Policy
from fitrl.transforms.agent_env import make_agent_env
from fitrl.transforms.controller import FVFCController

__all__ = ["actor_policy", "controller_from_meta", "make_policy_env", "policy_tasks", "sim_config_from_meta"]


def actor_policy(actor: torch.nn.Module, meta: dict | None = None) -> Policy:
    """A deterministic policy ``td -> td`` (writes ``"action"``, the tanh of the Gaussian mode, Eq. 13).

    With ``meta``, an observation whose ``[m, D]`` differs from ``meta["obs_shape"]`` is an error.
    """
    obs_shape = tuple(meta["obs_shape"]) if meta else None

    def policy(td: TensorDictBase) -> TensorDictBase:
        obs = td.get("observation")
        if obs_shape is not None and tuple(obs.shape[-2:]) != obs_shape:
            raise ValueError(f"observation shape {tuple(obs.shape[-2:])} does not match the actor's "
                             f"{obs_shape} (task encoding / frames / task set differ?)")
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            out = actor(td.select(*actor.in_keys))
        td.set("action", out.get("action"))
        return td

    return policy


def policy_tasks(meta: dict, which: str = "eval") -> list[Task]:
    """The :class:`~fitrl.envs.Task` list the actor was trained (``"train"``) or evaluated on (§3.3's
    subtasks of ``meta["fit"]``; a DR actor trained on the whole fit range as one task)."""
    if which not in ("train", "eval"):
        raise ValueError(f"which={which!r}: expected 'train' or 'eval'")
    lo, hi = meta["fit"]["range_mm"]
    fits = FitRange(lo * 1e-3, hi * 1e-3)
    names = meta["eval_tasks" if which == "eval" else "train_tasks"]
    if which == "train" and meta["algo"] == "dr":
        return [replace(decompose_fit_range(fits, 1)[0], name=names[0])]
    subtasks = {t.name: t for t in decompose_fit_range(fits, int(meta["fit"]["n_subtasks"]))}
    return [subtasks[n] for n in names]


def controller_from_meta(meta: dict) -> FVFCController:
    """The :class:`~fitrl.transforms.controller.FVFCController` the actor was trained with (Eq. 14 mapping
    and k̂ of ``meta["controller"]``; the default camera scale and peg height). Mode ``fbcc_rl`` (MDRL on
    FBCC's gains) gives a :class:`~fitrl.transforms.mdrl.FBCCGainController`, mode ``mdrl`` (older MDRL
    runs, ``mdrl.controller=fvfc_kv0``) the FVFC with k_V = 0."""
    c, sim = meta["controller"], SimConfig()
    return FVFCController(mode=c["mode"], k_hat=torch.tensor(c["k_hat"], dtype=torch.float32),
                          action_map=c["action_map"], residual_fraction=float(c["residual_fraction"]),
                          m_per_px=1e-3 / sim.camera.scale_px_per_mm, peg_height=sim.geometry.peg_height)


#: the cell of an actor whose meta names none: it was trained before cells were named (fitrl.envs.cells)
LEGACY_CELL = "realistic-v0"
#: the cell an actor that names ``realistic`` but records no cell values was trained in when its recorded success
#: depth is this one's: it was trained before the refit made the first fit ``realistic-v1``
FIRST_FIT_CELL = "realistic-v1"


def meta_cell(meta: dict) -> str:
    """The cell (:mod:`fitrl.envs.cells`) the actor was trained in.

    ``meta["env"]["cell_values"]`` (written since the refit) decide: the named cell, or the one cell whose values
    they are (a cell file refit since the run was trained); values no cell has are an error. A meta without them
    names its cell (``realistic-v0`` if none); one that names ``realistic`` with the first fit's success depth
    (2.699 mm, ``meta["env"]["episode"]``) was trained in the first fit, ``realistic-v1``.

    Examples:
        >>> meta_cell({"env": {}})
        'realistic-v0'
        >>> meta_cell({"env": {"cell": "realistic", "episode": {"success_depth_mm": 2.699}}})
        'realistic-v1'
    """
    env = meta.get("env", {})
    name = str(env.get("cell") or LEGACY_CELL)
    values = env.get("cell_values")
    if values is not None:
        same = [c for c in CELL_NAMES if cell_values(c) == values]
        if not same:
            raise ValueError(f"the actor was trained in cell {name!r} with values {values}, which no cell has now "
                             f"({', '.join(CELL_NAMES)}); restore its cell file")
        return name if name in same else same[0]
    depth = (env.get("episode") or {}).get("success_depth_mm")
    first = cell_values(FIRST_FIT_CELL)["success_depth_mm"]
    if name == "realistic" and depth is not None and abs(float(depth) - first) < 1e-9 \
            and cell_values("realistic")["success_depth_mm"] != first:
        return FIRST_FIT_CELL
    return name


def sim_config_from_meta(meta: dict) -> SimConfig:
    """The :class:`~fitrl.envs.config.SimConfig` the actor was trained in: its cell (:func:`meta_cell`) with its
    episode geometry (``meta["env"]["episode"]``, mm; the cell's where a meta has none)."""
    return cell_sim_config(meta_cell(meta), meta.get("env", {}).get("episode") or {})


def make_policy_env(meta: dict, tasks: Sequence[Task] | None = None, num_envs: int = 1, *, seed: int | None = None,
                    vision: str | None = None, variation: VariationConfig | None = None,
                    **kwargs: Any) -> TransformedEnv:
    """The agent env the actor expects (controller, frames, task encoding, episode geometry of ``meta``).

    ``tasks`` defaults to the evaluation tasks; for a multi-task actor it must be the training task
    list (the one-hot indexes it). ``vision``/``variation`` default to the training ones; ``kwargs``
    go to :func:`~fitrl.transforms.agent_env.make_agent_env` (``config`` replaces the meta's).
    """
    if tasks is None:
        tasks = policy_tasks(meta, "eval")
    if meta["task_encoding"] and [t.name for t in tasks] != list(meta["train_tasks"]):
        raise ValueError(f"a multi-task actor needs its training task list {meta['train_tasks']} (the one-hot "
                         f"indexes it), got {[t.name for t in tasks]}")
    if variation is None:
        variation = cell_variation(meta_cell(meta), meta["env"]["variation"], meta["env"].get("variation_overrides") or {})
    return make_agent_env(list(tasks), num_envs, controller=controller_from_meta(meta),
                          vision=vision or meta["env"]["vision"], variation=variation,
                          frames=int(meta["env"]["frames"]), task_encoding=bool(meta["task_encoding"]),
                          seed=seed, **{"config": sim_config_from_meta(meta), **kwargs})
