"""Training configs: ``configs/default.yaml`` + ``configs/<NAME>.yaml`` + ``key=value`` overrides.

OmegaConf in struct mode: a key that ``default.yaml`` does not define is an error (the one open
mapping is ``env.variation_overrides``, checked by :func:`fitrl.envs.variation.variation_from_dict`).
:func:`validate_config` checks every value and names the allowed ones. :func:`config_hash` hashes
everything except the *run-control* keys (:data:`RUN_CONTROL_KEYS`: where the run lives, how long it
runs, evaluation/checkpoint/log cadence), so ``--resume`` may extend ``total_steps`` but refuses a
changed experiment unless explicitly allowed.

Example:
    >>> cfg = load_config("tiny", ["algo=sac", "task=T2"])
    >>> cfg.algo, cfg.task
    ('sac', 'T2')
    >>> load_config(None, ["nope=1"])
    Traceback (most recent call last):
    ...
    fitrl.training.config.ConfigError: unknown config key 'nope' (from the overrides); see configs/default.yaml
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Sequence

from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException

from fitrl.common.paths import config_dir as _config_dir
from fitrl.common.validate import check_choice, check_int, check_number
__all__ = [
    "ADAM_KERNELS",
    "ALGOS",
    "COLLECTION_MODES",
    "ConfigError",
    "RUN_CONTROL_KEYS",
    "config_dir",
    "config_diff",
    "config_hash",
    "load_config",
    "load_saved_config",
    "merge_overrides",
    "to_container",
    "validate_config",
]

ALGOS = ("mtsac", "sac", "dr", "mdrl")
COLLECTION_MODES = ("sequential", "parallel")
COLLECTION_BACKENDS = ("local", "ray")
PARALLEL_TASKS = ("round_robin", "selector")
DR_DISTRIBUTIONS = ("uniform", "batch")
SUBTASK_FITS = ("fixed", "interval")  # = fitrl.envs.peg_env.SUBTASK_FITS (this module imports no env code)
VISION_KINDS = ("analytic", "rendered", "ground_truth")
#: Keys that may differ between a checkpoint and a resumed run (not part of the config hash).
#: how the best actor is picked from the training evaluations (fitrl.training.trainer.selection_key)
SELECT_MODES = ("mean", "worst_task")
#: loss.adam_kernel -> SACUpdater(fused_adam=...): None picks fused where the device supports it.
ADAM_KERNELS = {"auto": None, "fused": True, "per_parameter": False}
#: loss.lstm_recurrence -> MTSACLoss(compile_recurrence=...)
LSTM_RECURRENCES = {"compiled": True, "eager": False}
RUN_CONTROL_KEYS = ("name", "runs_dir", "total_steps", "threads", "eval", "checkpoint", "logger")
_OPEN_MAPPINGS = (("env", "variation_overrides"),)


class ConfigError(ValueError):
    """A bad config name, key or value (a ``ValueError``: the CLI prints it without a traceback)."""


def config_dir() -> Path:
    """Where named configs live (:func:`fitrl.common.paths.config_dir`); a config given as a path
    (``--config my.yaml``) is read from that path wherever this points."""
    return _config_dir(error=ConfigError)


def _config_file(name: str) -> Path:
    p = Path(name)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return p
    f = config_dir() / f"{name}.yaml"
    if not f.exists():
        avail = sorted(x.stem for x in config_dir().glob("*.yaml"))
        raise ConfigError(f"unknown config {name!r}: no {f}; available: {', '.join(avail)}")
    return f


def _open(cfg: DictConfig) -> None:
    for path in _OPEN_MAPPINGS:
        node = cfg
        for k in path:
            node = node[k]
        if isinstance(node, DictConfig):
            OmegaConf.set_struct(node, False)


def _merge(base: DictConfig, other: DictConfig, what: str) -> DictConfig:
    try:
        out = OmegaConf.merge(base, other)
    except ConfigKeyError as e:
        key = getattr(e, "full_key", None) or str(e)
        raise ConfigError(f"unknown config key {key!r} (from {what}); see configs/default.yaml") from None
    except OmegaConfBaseException as e:
        raise ConfigError(f"bad config value (from {what}): {e}") from None
    OmegaConf.set_struct(out, True)
    _open(out)
    return out


def merge_overrides(cfg: DictConfig, overrides: Sequence[str]) -> DictConfig:
    """Merge ``key=value`` strings (OmegaConf dotlist) over ``cfg`` in struct mode."""
    bad = [o for o in overrides if "=" not in o]
    if bad:
        raise ConfigError(f"overrides must be key=value, got {bad}")
    try:
        dot = OmegaConf.from_dotlist(list(overrides))
    except OmegaConfBaseException as e:
        raise ConfigError(f"cannot parse overrides {list(overrides)}: {e}") from None
    return _merge(cfg, dot, "the overrides")


def load_config(name: str | None = None, overrides: Sequence[str] = ()) -> DictConfig:
    """``default.yaml``, then ``<name>.yaml`` (a name in :func:`config_dir` or a path), then overrides."""
    base = OmegaConf.load(config_dir() / "default.yaml")
    OmegaConf.set_struct(base, True)
    _open(base)
    cfg = base
    if name and name != "default":
        f = _config_file(name)
        cfg = _merge(cfg, OmegaConf.load(f), f"config {f.name}")
    return merge_overrides(cfg, overrides)


def load_saved_config(path: str | os.PathLike, overrides: Sequence[str] = ()) -> DictConfig:
    """A run folder's ``config.yaml`` merged over ``default.yaml`` (struct mode), then overrides."""
    base = load_config(None, [])
    cfg = _merge(base, OmegaConf.load(path), str(path))
    return merge_overrides(cfg, overrides)


def to_container(cfg: DictConfig) -> dict:
    """Plain python dict (resolved), e.g. for JSON or a checkpoint."""
    return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]


def config_hash(cfg: DictConfig | dict) -> str:
    """SHA-256 (16 hex) of the config without :data:`RUN_CONTROL_KEYS`."""
    d = to_container(cfg) if isinstance(cfg, DictConfig) else dict(cfg)
    d = {k: v for k, v in d.items() if k not in RUN_CONTROL_KEYS}
    blob = json.dumps(d, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def config_diff(a: dict, b: dict, prefix: str = "", skip_run_control: bool = True) -> list[str]:
    """Dotted keys whose values differ between two plain configs."""
    out = []
    for k in sorted(set(a) | set(b)):
        if skip_run_control and not prefix and k in RUN_CONTROL_KEYS:
            continue
        va, vb = a.get(k, "<missing>"), b.get(k, "<missing>")
        if isinstance(va, dict) and isinstance(vb, dict):
            out += config_diff(va, vb, f"{prefix}{k}.", skip_run_control)
        elif va != vb:
            out.append(f"{prefix}{k}: {va!r} -> {vb!r}")
    return out


# ------------------------------------------------------------------------------ validation
def _choice(name: str, value: Any, allowed: Sequence[str]) -> None:
    check_choice(name, value, allowed, error=ConfigError)


def _int(name: str, value: Any, lo: int = 0) -> None:
    check_int(name, value, lo=lo, error=ConfigError)


def _num(name: str, value: Any, lo: float | None = None, hi: float | None = None, open_lo: bool = False) -> None:
    check_number(name, value, lo=lo, hi=hi, open_lo=open_lo, error=ConfigError)


def task_names(cfg: DictConfig) -> list[str]:
    """Names of the Eq. 2 subtasks for ``fit.n_subtasks`` (T1 … Tn)."""
    return [f"T{j + 1}" for j in range(int(cfg.fit.n_subtasks))]


def validate_config(cfg: DictConfig) -> DictConfig:
    """Check every value (names the key, the value and what is allowed); returns ``cfg``."""
    from fitrl.collectors.task_selector import TASK_SELECTOR_MODES
    from fitrl.collectors.warmup import WARMUP_POLICIES, TwoPhaseWarmup
    from fitrl.models.networks import NETWORK_PRESETS
    from fitrl.transforms.controller import ACTION_MAPS

    _choice("algo", cfg.algo, ALGOS)
    _int("fit.n_subtasks", cfg.fit.n_subtasks, 1)
    rng = cfg.fit.range_mm
    if not isinstance(rng, (list, ListConfig)) or len(rng) != 2:
        raise ConfigError(f"fit.range_mm={rng!r}: expected [low, high] in mm")
    for v in rng:
        _num("fit.range_mm", v, -0.1, 0.1)
    if not rng[0] < rng[1]:
        raise ConfigError(f"fit.range_mm={list(rng)!r}: expected low < high")
    _choice("fit.dr_distribution", cfg.fit.dr_distribution, DR_DISTRIBUTIONS)
    _choice("fit.subtask_fits", cfg.fit.subtask_fits, SUBTASK_FITS)
    if cfg.algo == "dr" and cfg.fit.subtask_fits != "fixed":
        raise ConfigError(f"fit.subtask_fits={cfg.fit.subtask_fits!r} draws fits inside each subtask; algo=dr draws "
                          "them over the whole range (fit.dr_distribution): leave fit.subtask_fits=fixed")
    _num("fit.dr_sigma_mm", cfg.fit.dr_sigma_mm, 0.0, open_lo=True)
    names = task_names(cfg)
    tasks = list(cfg.tasks) if isinstance(cfg.tasks, (list, ListConfig)) else None
    if not tasks:
        raise ConfigError(f"tasks={cfg.tasks!r}: expected a non-empty list of {', '.join(names)}")
    unknown = [t for t in tasks if t not in names]
    if unknown:
        raise ConfigError(f"unknown task(s) {unknown} in tasks; allowed: {', '.join(names)}")
    if len(set(tasks)) != len(tasks):
        raise ConfigError(f"tasks={tasks}: duplicate task names")
    _choice("task", cfg.task, names)  # read by sac / mdrl only, but never accepted unchecked
    _int("seed", cfg.seed, 0)
    _int("total_steps", cfg.total_steps, 1)
    _int("warmup_steps", cfg.warmup_steps, 0)
    _num("utd", cfg.utd, 0.0, open_lo=True)
    _int("threads", cfg.threads, 1)
    _choice("env.vision", cfg.env.vision, VISION_KINDS)
    try:
        variation_config(cfg)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"env.variation / env.variation_overrides: {e}") from None
    _int("env.frames", cfg.env.frames, 1)
    try:
        episode_config(cfg)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"env.episode: {e}") from None
    c = cfg.controller
    _choice("controller.action_map", c.action_map, ACTION_MAPS)
    _num("controller.residual_fraction", c.residual_fraction, 0.0, 1.0, open_lo=True)
    if c.k_hat is not None:
        from fitrl.transforms.controller import check_gains

        if not isinstance(c.k_hat, (list, ListConfig)) or len(c.k_hat) != 10:
            raise ConfigError(f"controller.k_hat={c.k_hat!r}: expected 10 gains or null")
        try:
            check_gains(list(c.k_hat), "controller.k_hat")
        except ValueError as e:
            raise ConfigError(str(e)) from None
    n = cfg.network
    _choice("network.preset", n.preset, sorted(NETWORK_PRESETS))
    if n.batch_per_task is not None:
        _int("network.batch_per_task", n.batch_per_task, 1)
    _num("network.min_scale", n.min_scale, 0.0, open_lo=True)
    if not isinstance(n.critic_layer_norm, bool):
        raise ConfigError(f"network.critic_layer_norm={n.critic_layer_norm!r}: expected true or false")
    lo = cfg.loss
    _num("loss.gamma", lo.gamma, 0.0, 1.0)
    _num("loss.tau", lo.tau, 0.0, 1.0, open_lo=True)
    for k in ("lr_actor", "lr_critic", "lr_alpha", "alpha_init"):
        _num(f"loss.{k}", lo[k], 0.0, open_lo=True)
    if lo.target_entropy != "auto":
        _num("loss.target_entropy", lo.target_entropy)
    _choice("loss.loss_function", lo.loss_function, ("l1", "l2", "smooth_l1"))
    if not isinstance(lo.pcgrad, bool):
        raise ConfigError(f"loss.pcgrad={lo.pcgrad!r}: expected true or false")
    _choice("loss.pcgrad_reduction", lo.pcgrad_reduction, ("mean", "sum"))
    _choice("loss.pcgrad_scope", lo.pcgrad_scope, ("joint", "per_critic"))
    _int("loss.critic_warmup_updates", lo.critic_warmup_updates, 0)
    _choice("loss.adam_kernel", lo.adam_kernel, tuple(ADAM_KERNELS))
    _choice("loss.lstm_recurrence", lo.lstm_recurrence, tuple(LSTM_RECURRENCES))
    tau = cfg.actor_average.tau
    if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not 0.0 <= tau <= 1.0:
        raise ConfigError(f"actor_average.tau={tau!r}: expected a number in [0, 1] (0 = off)")
    b = cfg.buffer
    _int("buffer.capacity_per_task", b.capacity_per_task, 1)
    _choice("buffer.storage", b.storage, ("memmap", "lazy"))
    bpt = batch_per_task(cfg)
    if bpt > b.capacity_per_task:
        raise ConfigError(f"batch per task {bpt} (network.batch_per_task / preset {n.preset!r}) exceeds "
                          f"buffer.capacity_per_task={b.capacity_per_task}: a task buffer could never "
                          f"hold one mini-batch")
    _choice("selector.mode", cfg.selector.mode, TASK_SELECTOR_MODES)
    _choice("selector.warmup_mode", cfg.selector.warmup_mode, TASK_SELECTOR_MODES)
    _num("selector.ema", cfg.selector.ema, 0.0, 1.0, open_lo=True)
    n_tasks = len(cfg.tasks) if cfg.algo == "mtsac" else 1
    _num("selector.floor", cfg.selector.floor, 0.0, 1.0 / max(1, n_tasks), open_lo=True)
    if (cfg.selector.mode == "difficulty" and cfg.algo == "mtsac" and cfg.collection.mode == "parallel"
            and cfg.collection.parallel_tasks != "selector"):
        raise ConfigError("selector.mode=difficulty allocates env slots at each reset: set "
                          "collection.parallel_tasks=selector (round_robin slots never ask the selector)")
    co = cfg.collection
    _choice("collection.mode", co.mode, COLLECTION_MODES)
    _int("collection.num_envs", co.num_envs, 1)
    _int("collection.frames_per_env", co.frames_per_env, 1)
    _choice("collection.parallel_tasks", co.parallel_tasks, PARALLEL_TASKS)
    _num("collection.warmup_noise", co.warmup_noise, 0.0)
    _choice("collection.warmup_policy", co.warmup_policy, WARMUP_POLICIES)
    tp = co.warmup_two_phase
    try:  # the ranges are checked where they are used
        TwoPhaseWarmup(10, entry=tp.entry, inside=tp.inside, switch_mm=tp.switch_mm)
    except ValueError as e:
        raise ConfigError(f"collection.warmup_two_phase.{e}") from None
    _check_backend(cfg)
    e = cfg.eval
    _int("eval.interval", e.interval, 0)
    _int("eval.trials", e.trials, 0)
    _int("eval.seed", e.seed, 0)
    _int("eval.max_envs", e.max_envs, 1)
    if not isinstance(e.select_untrained, bool):
        raise ConfigError(f"eval.select_untrained={e.select_untrained!r}: expected true or false")
    if e.select not in SELECT_MODES:
        raise ConfigError(f"eval.select={e.select!r}: expected one of {', '.join(SELECT_MODES)}")
    for k in ("at_start", "online_too"):
        if not isinstance(e[k], bool):
            raise ConfigError(f"eval.{k}={e[k]!r}: expected true or false")
    _int("checkpoint.interval", cfg.checkpoint.interval, 0)
    _int("logger.log_interval", cfg.logger.log_interval, 1)
    for k in ("wandb", "progress"):
        if not isinstance(cfg.logger[k], bool):
            raise ConfigError(f"logger.{k}={cfg.logger[k]!r}: expected true or false")
    if cfg.name is not None and (not isinstance(cfg.name, str) or not cfg.name or "/" in cfg.name):
        raise ConfigError(f"name={cfg.name!r}: expected a folder name without '/' (or null)")
    return cfg


def _check_backend(cfg: DictConfig) -> None:
    """``collection.backend`` / ``workers`` / ``ray_address``; with ``ray``, what it can run (checked
    without starting Ray; the cluster's size is checked when it is joined, before anything is built)."""
    from fitrl.collectors.ray_collection import CPUS_PER_WORKER, check_address, import_ray

    co = cfg.collection
    _choice("collection.backend", co.backend, COLLECTION_BACKENDS)
    _int("collection.workers", co.workers, 1)
    try:
        check_address("collection.ray_address", co.ray_address)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if co.backend != "ray":
        return
    try:
        import_ray("collection.backend='ray'")
    except ImportError as e:
        raise ConfigError(str(e)) from None
    if co.mode != "parallel":
        raise ConfigError(f"collection.mode={co.mode!r} with collection.backend='ray': one robot, one episode at "
                          "a time has nothing to spread over workers; use collection.mode=parallel")
    n_tasks = len(cfg.tasks) if cfg.algo == "mtsac" else 1
    if co.parallel_tasks != "round_robin" and n_tasks > 1:
        raise ConfigError(f"collection.parallel_tasks={co.parallel_tasks!r} with collection.backend='ray': Eq. 18 "
                          "at every reset reads the learner's buffer counts, which stay on the learner; use "
                          "collection.parallel_tasks=round_robin (fixed slots, split over the workers)")
    w, n = int(co.workers), int(co.num_envs)
    if n % w:
        raise ConfigError(f"collection.workers={w}: collection.num_envs={n} must be a multiple of it (each worker "
                          f"steps num_envs / workers slots)")
    cpus = os.cpu_count() or 1
    if co.ray_address is None and w * CPUS_PER_WORKER > cpus:
        raise ConfigError(f"collection.workers={w}: a local Ray cluster (collection.ray_address=null) on this "
                          f"machine has {cpus} CPUs and the workers need {w * CPUS_PER_WORKER}; lower "
                          "collection.workers or join a bigger cluster (collection.ray_address=auto or host:port)")


def variation_config(cfg: DictConfig):
    """The :class:`~fitrl.envs.variation.VariationConfig` of ``env.variation`` (+ overrides)."""
    over = to_container(cfg.env.variation_overrides) if cfg.env.variation_overrides is not None else {}
    from fitrl.envs.variation import variation_from_name

    return variation_from_name(cfg.env.variation, over)


def episode_mm(cfg: DictConfig) -> dict[str, float | str]:
    """``env.episode`` as plain ``{"success_depth_mm": …, "start_gap_mm": …, "axial_reward_exempt": …}`` (what
    actor meta stores; lengths in mm)."""
    return {k: float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v
            for k, v in to_container(cfg.env.episode).items()}


def episode_config(cfg: DictConfig):
    """The :class:`~fitrl.envs.config.EpisodeConfig` of ``env.episode`` (ValueError naming a bad value)."""
    from fitrl.envs.config import EpisodeConfig

    return EpisodeConfig.from_mm(**episode_mm(cfg))


def batch_per_task(cfg: DictConfig) -> int:
    """Mini-batch per task: ``network.batch_per_task`` or the preset's."""
    from fitrl.models.networks import NETWORK_PRESETS

    if cfg.network.batch_per_task is not None:
        return int(cfg.network.batch_per_task)
    return int(NETWORK_PRESETS[cfg.network.preset]["batch_per_task"])
