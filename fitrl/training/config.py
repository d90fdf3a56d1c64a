"""Training configs: a schema (:class:`TrainConfig`) ← ``configs/default.yaml`` ← ``configs/<NAME>.yaml`` ← overrides.

:class:`TrainConfig` is an OmegaConf structured config (dataclasses) with every key of ``default.yaml`` and
its type; ``default.yaml`` sets every value. Merging a file or ``key=value`` overrides over it checks, key by
key and with strict types (:func:`fitrl.common.validate.apply_checked`): a key the schema does not define, a
value of the wrong type (``3`` for a bool, ``"a"`` for a number) or outside a ``Literal`` field's choices is
one :class:`ConfigError` line naming the full key and the value (the one open mapping is
``env.variation_overrides``, checked by :func:`fitrl.envs.variation.variation_from_dict`).
:func:`validate_config` then checks the ranges the schema declares and the rules between keys.
:func:`config_hash` hashes everything except the *run-control* keys (:data:`RUN_CONTROL_KEYS`: where the
run lives, how long it runs, where the learner runs, evaluation/checkpoint/log cadence), so ``--resume``
may extend ``total_steps`` (or move to another ``device``) but refuses a changed experiment unless
explicitly allowed. Numbers keep the type they were written with (``utd: 1`` stays an int), so the hash
of a config is the hash of its YAML values.

Examples:
    >>> cfg = load_config("tiny", ["algo=sac", "task=T2"])
    >>> cfg.algo, cfg.task
    ('sac', 'T2')
    >>> load_config(None, ["nope=1"])
    Traceback (most recent call last):
    ...
    fitrl.training.config.ConfigError: unknown config key 'nope' (from the overrides); see configs/default.yaml
    >>> load_config(None, ["eval.at_start=3"])
    Traceback (most recent call last):
    ...
    fitrl.training.config.ConfigError: eval.at_start=3: expected true or false (from the overrides)
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Literal, Optional, Sequence, Union

import torch
from omegaconf import MISSING, DictConfig, ListConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from fitrl.collectors.ray_collection import CPUS_PER_WORKER, check_address, import_ray
from fitrl.collectors.task_selector import TASK_SELECTOR_MODES
from fitrl.collectors.warmup import WARMUP_POLICIES, TwoPhaseWarmup
from fitrl.common.config_io import load_yaml
from fitrl.common.paths import config_dir as _config_dir
from fitrl.common.validate import Number, apply_checked, check_ranges, missing_keys, ranged
from fitrl.envs.config import AXIAL_REWARD_EXEMPT, EpisodeConfig
from fitrl.envs.margin import check_margin
from fitrl.envs.tolerances import chamfer_draw_of
from fitrl.envs.cells import CELL_NAMES, cell_sim_config, cell_values, cell_variation
from fitrl.envs.variation import FACTORS
from fitrl.models.networks import NETWORK_PRESETS
from fitrl.transforms.controller import ACTION_MAPS, check_gains
from fitrl.transforms.mdrl import CONTROLLER_LAWS, MDRL_CONTROLLERS

__all__ = [
    "ADAM_KERNELS",
    "ALGOS",
    "COLLECTION_MODES",
    "ConfigError",
    "DEVICES",
    "RUN_CONTROL_KEYS",
    "TrainConfig",
    "config_dir",
    "config_diff",
    "config_hash",
    "learner_device",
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
SUBTASK_FITS = ("fixed", "interval")  # = fitrl.envs.peg_env.SUBTASK_FITS (peg_env is not imported for a tuple)
VISION_KINDS = ("analytic", "rendered", "ground_truth")
VARIATIONS = ("none", "realistic", *FACTORS)
LOSS_FUNCTIONS = ("l1", "l2", "smooth_l1")
PCGRAD_REDUCTIONS = ("mean", "sum")
PCGRAD_SCOPES = ("joint", "per_critic")  # = fitrl.training.update.PCGRAD_SCOPES
STORAGES = ("memmap", "lazy")
#: how the best actor is picked from the training evaluations (fitrl.training.trainer.selection_key)
#: the modes that rank on eval.validation's cells (fitrl.training.validation), so need at least one
VALIDATION_SELECT_MODES = ("validation", "validation_worst")
SELECT_MODES = ("mean", "worst_task", *VALIDATION_SELECT_MODES)
#: loss.adam_kernel -> SACUpdater(fused_adam=...): None picks fused where the device supports it.
ADAM_KERNELS = {"auto": None, "fused": True, "per_parameter": False}
#: loss.lstm_recurrence -> MTSACLoss(compile_recurrence=...)
LSTM_RECURRENCES = {"compiled": True, "eager": False}
#: loss.update_path -> SACUpdater(update_path=...) (= fitrl.training.update.UPDATES): the PCGrad step's implementation
LOSS_UPDATES = ("auto", "reference", "fused")
#: where the learner (networks, loss, optimisers, sampled batches) runs; the env and collection stay on
#: the CPU (fitrl.training.device). auto: cuda where torch.cuda.is_available(), else cpu. Both devices run
#: loss.adam_kernel=fused (PyTorch's fused Adam: CPU and CUDA); loss.lstm_recurrence=compiled falls back to
#: eager with one warning where torch.compile fails on the device (fitrl.losses.grouped).
DEVICES = ("cpu", "cuda", "auto")
#: Keys that may differ between a checkpoint and a resumed run (not part of the config hash).
RUN_CONTROL_KEYS = ("name", "runs_dir", "total_steps", "threads", "device", "eval", "checkpoint", "logger")
_SEE = "configs/default.yaml"


class ConfigError(ValueError):
    """A bad config name, key or value (a ``ValueError``: the CLI prints it without a traceback)."""


# ------------------------------------------------------------------------------ the schema
# Every field is set by configs/default.yaml (MISSING here: one place for the defaults). ranged(lo, hi)
# declares the range validate_config checks; choices are Literal fields (checked at every merge).
@dataclass
class FitSchema:
    range_mm: List[Number] = ranged(-0.1, 0.1)
    n_subtasks: int = ranged(1)
    dr_distribution: Literal[DR_DISTRIBUTIONS] = MISSING  # type: ignore[valid-type]
    dr_sigma_mm: Number = ranged(0.0, open_lo=True)
    subtask_fits: Literal[SUBTASK_FITS] = MISSING  # type: ignore[valid-type]


@dataclass
class EpisodeSchema:  # ranges: fitrl.envs.config.EpisodeConfig
    success_depth_mm: Optional[Number] = MISSING  # null: the cell's (fitrl.envs.cells)
    start_gap_mm: Optional[Number] = MISSING
    axial_reward_exempt: Literal[AXIAL_REWARD_EXEMPT] = MISSING  # type: ignore[valid-type]


@dataclass
class EnvSchema:
    cell: Literal[CELL_NAMES] = MISSING  # type: ignore[valid-type]
    vision: Literal[VISION_KINDS] = MISSING  # type: ignore[valid-type]
    variation: Literal[VARIATIONS] = MISSING  # type: ignore[valid-type]
    variation_overrides: Dict[str, Any] = MISSING
    frames: int = ranged(1)
    episode: EpisodeSchema = field(default_factory=EpisodeSchema)
    hole_chamfer_draw_mm: Optional[List[Number]] = MISSING  # [low, high] or null (fitrl.envs.tolerances)


@dataclass
class RewardSchema:  # beyond Eq. 15 (fitrl.envs.margin); margin_start's range: validate_config
    margin_weight: Number = ranged(0.0)  # w >= 0 of the failure-margin term; 0 = Eq. 15 exactly
    margin_start: Number = MISSING  # m in [0, 1): the share of each F'_S bound from which the term pays


@dataclass
class ControllerSchema:
    law: Literal[tuple(CONTROLLER_LAWS)] = MISSING  # type: ignore[valid-type]  # fvfc | fbcc (fitrl.transforms.mdrl)
    k_hat: Optional[List[Number]] = MISSING
    action_map: Literal[ACTION_MAPS] = MISSING  # type: ignore[valid-type]
    residual_fraction: Number = ranged(0.0, 1.0, open_lo=True)


@dataclass
class MdrlSchema:
    controller: Literal[tuple(MDRL_CONTROLLERS)] = MISSING  # type: ignore[valid-type]  # fbcc | fvfc_kv0 (fitrl.transforms.mdrl)


@dataclass
class NetworkSchema:
    preset: Literal[tuple(sorted(NETWORK_PRESETS))] = MISSING  # type: ignore[valid-type]
    batch_per_task: Optional[int] = ranged(1)
    min_scale: Number = ranged(0.0, open_lo=True)
    critic_layer_norm: bool = MISSING


@dataclass
class LossSchema:
    gamma: Number = ranged(0.0, 1.0)
    tau: Number = ranged(0.0, 1.0, open_lo=True)
    lr_actor: Number = ranged(0.0, open_lo=True)
    lr_critic: Number = ranged(0.0, open_lo=True)
    lr_alpha: Number = ranged(0.0, open_lo=True)
    alpha_init: Number = ranged(0.0, open_lo=True)
    target_entropy: Union[Number, Literal["auto"]] = MISSING
    loss_function: Literal[LOSS_FUNCTIONS] = MISSING  # type: ignore[valid-type]
    pcgrad: bool = MISSING
    pcgrad_reduction: Literal[PCGRAD_REDUCTIONS] = MISSING  # type: ignore[valid-type]
    pcgrad_scope: Literal[PCGRAD_SCOPES] = MISSING  # type: ignore[valid-type]
    critic_warmup_updates: int = ranged(0)
    lstm_recurrence: Literal[tuple(LSTM_RECURRENCES)] = MISSING  # type: ignore[valid-type]
    adam_kernel: Literal[tuple(ADAM_KERNELS)] = MISSING  # type: ignore[valid-type]
    update_path: Literal[LOSS_UPDATES] = MISSING  # type: ignore[valid-type]


@dataclass
class ActorAverageSchema:
    tau: Number = ranged(0.0, 1.0)  # 0 = off


@dataclass
class BufferSchema:
    capacity_per_task: int = ranged(1)
    storage: Literal[STORAGES] = MISSING  # type: ignore[valid-type]


@dataclass
class SelectorSchema:
    mode: Literal[TASK_SELECTOR_MODES] = MISSING  # type: ignore[valid-type]
    warmup_mode: Literal[TASK_SELECTOR_MODES] = MISSING  # type: ignore[valid-type]
    floor: Number = MISSING  # in (0, 1/n]: validate_config
    ema: Number = ranged(0.0, 1.0, open_lo=True)


@dataclass
class TwoPhaseSchema:  # ranges: fitrl.collectors.warmup.TwoPhaseWarmup
    entry: List[Number] = MISSING
    inside: List[Number] = MISSING
    switch_mm: List[Number] = MISSING


@dataclass
class CollectionSchema:
    mode: Literal[COLLECTION_MODES] = MISSING  # type: ignore[valid-type]
    num_envs: int = ranged(1)
    frames_per_env: int = ranged(1)
    parallel_tasks: Literal[PARALLEL_TASKS] = MISSING  # type: ignore[valid-type]
    warmup_noise: Number = ranged(0.0)
    warmup_policy: Literal[WARMUP_POLICIES] = MISSING  # type: ignore[valid-type]
    warmup_two_phase: TwoPhaseSchema = field(default_factory=TwoPhaseSchema)
    backend: Literal[COLLECTION_BACKENDS] = MISSING  # type: ignore[valid-type]
    workers: int = ranged(1)
    ray_address: Optional[str] = MISSING  # null | auto | host:port (check_address)


@dataclass
class EvalSchema:
    interval: int = ranged(0)
    at_start: bool = MISSING
    online_too: bool = MISSING
    trials: int = ranged(0)
    validation_trials: Optional[int] = ranged(1)  # episodes per eval.validation cell; null = eval.trials
    keep_actors: bool = MISSING  # every evaluated actor as actors/step_N.pt (fitrl.models.saved_actor.weights_file)
    seed: int = ranged(0)
    select: Literal[SELECT_MODES] = MISSING  # type: ignore[valid-type]
    select_untrained: bool = MISSING
    max_envs: int = ranged(1)
    validation: List[Dict[str, Any]] = MISSING  # synthetic cells for eval.select=validation (fitrl.training.validation)


@dataclass
class CheckpointSchema:
    interval: int = ranged(0)


@dataclass
class LoggerSchema:
    wandb: bool = MISSING
    project: str = MISSING
    log_interval: int = ranged(1)
    progress: bool = MISSING


@dataclass
class TrainConfig:
    """The training config's keys and types (values: ``configs/default.yaml``, which documents each key)."""

    name: Optional[str] = MISSING
    runs_dir: str = MISSING
    algo: Literal[ALGOS] = MISSING  # type: ignore[valid-type]
    tasks: List[str] = MISSING
    task: str = MISSING
    seed: int = ranged(0)
    total_steps: int = ranged(1)
    warmup_steps: int = ranged(0)
    utd: Number = ranged(0.0, open_lo=True)
    threads: int = ranged(1)
    device: Literal[DEVICES] = MISSING  # type: ignore[valid-type]
    fit: FitSchema = field(default_factory=FitSchema)
    env: EnvSchema = field(default_factory=EnvSchema)
    reward: RewardSchema = field(default_factory=RewardSchema)
    controller: ControllerSchema = field(default_factory=ControllerSchema)
    mdrl: MdrlSchema = field(default_factory=MdrlSchema)
    network: NetworkSchema = field(default_factory=NetworkSchema)
    loss: LossSchema = field(default_factory=LossSchema)
    actor_average: ActorAverageSchema = field(default_factory=ActorAverageSchema)
    buffer: BufferSchema = field(default_factory=BufferSchema)
    selector: SelectorSchema = field(default_factory=SelectorSchema)
    collection: CollectionSchema = field(default_factory=CollectionSchema)
    eval: EvalSchema = field(default_factory=EvalSchema)
    checkpoint: CheckpointSchema = field(default_factory=CheckpointSchema)
    logger: LoggerSchema = field(default_factory=LoggerSchema)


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


def _apply(cfg: DictConfig, other: Any, what: str) -> DictConfig:
    """Merge ``other`` (a DictConfig or a plain mapping) into the :class:`TrainConfig` ``cfg`` in place."""
    plain = OmegaConf.to_container(other, resolve=False) if isinstance(other, (DictConfig, ListConfig)) else other
    if plain is None:  # an empty file
        return cfg
    if not isinstance(plain, dict):
        raise ConfigError(f"{what}: expected a mapping of key: value lines, got {type(plain).__name__}")
    return apply_checked(cfg, plain, TrainConfig, source=what, see=_SEE, error=ConfigError)


def _typed(cfg: DictConfig | dict, what: str = "the given config") -> DictConfig:
    """A :class:`TrainConfig` copy of ``cfg`` (a typed one is copied, anything else checked key by key)."""
    if isinstance(cfg, DictConfig) and OmegaConf.get_type(cfg) is TrainConfig:
        return copy.deepcopy(cfg)
    out = _apply(OmegaConf.structured(TrainConfig), cfg, what)
    missing = missing_keys(out)
    if missing:
        raise ConfigError(f"{what} sets no value for {', '.join(missing)}; see {_SEE}")
    return out


def parse_overrides(overrides: Sequence[str]) -> DictConfig:
    """``key=value`` strings as a DictConfig; anything else is a one-line :class:`ConfigError`."""
    bad = [o for o in overrides if "=" not in o]
    if bad:
        raise ConfigError(f"overrides must be key=value, got {bad}")
    try:
        return OmegaConf.from_dotlist(list(overrides))
    except OmegaConfBaseException as e:
        raise ConfigError(f"cannot parse overrides {list(overrides)}: {str(e).splitlines()[0]}") from None


def merge_overrides(cfg: DictConfig, overrides: Sequence[str]) -> DictConfig:
    """``key=value`` strings (OmegaConf dotlist) merged over a copy of ``cfg``, checked by the schema."""
    return _apply(_typed(cfg), parse_overrides(overrides), "the overrides")


def load_config(name: str | None = None, overrides: Sequence[str] = ()) -> DictConfig:
    """:class:`TrainConfig` ← ``default.yaml`` ← ``<name>.yaml`` (a name in :func:`config_dir` or a path) ←
    overrides: a typed config (``OmegaConf.get_type(cfg) is TrainConfig``)."""
    default = config_dir() / "default.yaml"
    cfg = _typed(load_yaml(default, error=ConfigError), f"config {default.name}")
    if name and name != "default":
        f = _config_file(name)
        _apply(cfg, load_yaml(f, error=ConfigError), f"config {f.name}")  # bad YAML: one line naming the file
    return _apply(cfg, parse_overrides(overrides), "the overrides")


def merge_saved(cfg: DictConfig, saved: dict) -> DictConfig:
    """A saved config's plain dict merged over ``cfg`` (checked by the schema; a key unknown today is a
    :class:`ConfigError`)."""
    return _apply(cfg, saved, "the saved config")


def load_saved_config(path: str | os.PathLike, overrides: Sequence[str] = ()) -> DictConfig:
    """A run folder's ``config.yaml`` merged over ``default.yaml`` (checked by the schema), then overrides."""
    cfg = load_config(None, [])
    _apply(cfg, OmegaConf.load(path), str(path))
    return _apply(cfg, parse_overrides(overrides), "the overrides")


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
def task_names(cfg: DictConfig) -> list[str]:
    """Names of the Eq. 2 subtasks for ``fit.n_subtasks`` (T1 … Tn)."""
    return [f"T{j + 1}" for j in range(int(cfg.fit.n_subtasks))]


def learner_device(name: str) -> torch.device:
    """The ``device`` key as a :class:`torch.device`: ``auto`` is ``cuda`` where ``torch.cuda.is_available()``,
    else ``cpu``; ``cuda`` on a machine without CUDA is a :class:`ConfigError`."""
    if name not in DEVICES:
        raise ConfigError(f"device={name!r}: expected one of {', '.join(DEVICES)}")
    cuda = torch.cuda.is_available()
    if name == "cuda" and not cuda:
        build = "this torch is built without CUDA" if torch.version.cuda is None else "no CUDA device is visible"
        raise ConfigError(f"device='cuda': {build}; use device=cpu or device=auto (cuda where available, else cpu)")
    return torch.device("cuda" if name == "cuda" or (name == "auto" and cuda) else "cpu")


def validate_config(cfg: DictConfig) -> DictConfig:
    """Types and choices (the schema, re-checked for a config not built by :func:`load_config`), the ranges
    the schema declares and the rules between keys; returns ``cfg``. Errors name the key and the value."""
    _check_rules(_typed(cfg))
    return cfg


def _check_rules(cfg: DictConfig) -> None:
    """The ranges of :class:`TrainConfig` and every rule that involves more than one key."""
    check_ranges(cfg, TrainConfig, error=ConfigError)
    rng = cfg.fit.range_mm
    if len(rng) != 2 or not rng[0] < rng[1]:
        raise ConfigError(f"fit.range_mm={list(rng)!r}: expected [low, high] in mm with low < high")
    if cfg.algo == "dr" and cfg.fit.subtask_fits != "fixed":
        raise ConfigError(f"fit.subtask_fits={cfg.fit.subtask_fits!r} draws fits inside each subtask; algo=dr draws "
                          "them over the whole range (fit.dr_distribution): leave fit.subtask_fits=fixed")
    names = task_names(cfg)
    tasks = list(cfg.tasks)
    if not tasks:
        raise ConfigError(f"tasks={tasks!r}: expected a non-empty list of {', '.join(names)}")
    unknown = [t for t in tasks if t not in names]
    if unknown:
        raise ConfigError(f"unknown task(s) {unknown} in tasks; allowed: {', '.join(names)}")
    if len(set(tasks)) != len(tasks):
        raise ConfigError(f"tasks={tasks}: duplicate task names")
    if cfg.task not in names:  # read by sac / mdrl only, but never accepted unchecked
        raise ConfigError(f"task={cfg.task!r}: expected one of {', '.join(names)}")
    try:
        variation_config(cfg)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"env.variation / env.variation_overrides: {e}") from None
    try:
        episode_config(cfg)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"env.episode: {e}") from None
    try:
        chamfer_draw_of(to_container(cfg.env.hole_chamfer_draw_mm) if cfg.env.hole_chamfer_draw_mm is not None else None)
    except ValueError as e:
        raise ConfigError(f"env.{e}") from None
    try:
        check_margin(float(cfg.reward.margin_weight), float(cfg.reward.margin_start))
    except ValueError as e:
        raise ConfigError(f"reward.{e}") from None
    if cfg.controller.law == "fbcc" and cfg.algo == "mdrl":
        raise ConfigError("controller.law='fbcc' applies to mtsac, sac and dr; algo=mdrl picks its law with "
                          "mdrl.controller (fbcc is its default): leave controller.law=fvfc")
    k_hat = cfg.controller.k_hat
    if k_hat is not None:
        if cfg.controller.law == "fbcc":
            raise ConfigError("controller.k_hat sets FVFC gains, which controller.law='fbcc' does not use (it "
                              "learns around FBCC's tuned gains, configs/gains/fbcc.yaml): leave controller.k_hat=null")
        if len(k_hat) != 10:
            raise ConfigError(f"controller.k_hat={list(k_hat)!r}: expected 10 gains or null")
        try:
            check_gains(list(k_hat), "controller.k_hat")
        except ValueError as e:
            raise ConfigError(str(e)) from None
        if cfg.algo == "mdrl" and cfg.mdrl.controller == "fbcc":
            raise ConfigError("controller.k_hat sets FVFC gains, which algo=mdrl with mdrl.controller=fbcc does not "
                              "use (it learns around FBCC's tuned gains, configs/gains/fbcc.yaml): leave "
                              "controller.k_hat=null, or set mdrl.controller=fvfc_kv0")
    bpt, cap = batch_per_task(cfg), cfg.buffer.capacity_per_task
    if bpt > cap:
        raise ConfigError(f"batch per task {bpt} (network.batch_per_task / preset {cfg.network.preset!r}) exceeds "
                          f"buffer.capacity_per_task={cap}: a task buffer could never hold one mini-batch")
    n_tasks = len(tasks) if cfg.algo == "mtsac" else 1
    if cfg.loss.update_path == "fused" and not (cfg.loss.pcgrad and n_tasks > 1):  # as SACUpdater, before any write
        raise ConfigError(f"loss.update_path='fused': it needs PCGrad over more than one task (loss.pcgrad=true, "
                          f"algo=mtsac with 2+ tasks; here loss.pcgrad={cfg.loss.pcgrad}, {n_tasks} training task"
                          f"{'s' if n_tasks > 1 else ''}); use loss.update_path=reference")
    floor = cfg.selector.floor
    if not 0.0 < floor <= 1.0 / n_tasks:
        raise ConfigError(f"selector.floor={floor!r}: expected a number in (0.0, {1.0 / n_tasks}] (1/n for the "
                          f"{n_tasks} training task{'s' if n_tasks > 1 else ''})")
    co = cfg.collection
    if (cfg.selector.mode == "difficulty" and cfg.algo == "mtsac" and co.mode == "parallel"
            and co.parallel_tasks != "selector"):
        raise ConfigError("selector.mode=difficulty allocates env slots at each reset: set "
                          "collection.parallel_tasks=selector (round_robin slots never ask the selector)")
    tp = co.warmup_two_phase
    try:  # the ranges are checked where they are used
        TwoPhaseWarmup(10, entry=list(tp.entry), inside=list(tp.inside), switch_mm=list(tp.switch_mm))
    except ValueError as e:
        raise ConfigError(f"collection.warmup_two_phase.{e}") from None
    _check_validation(cfg)
    _check_backend(cfg)
    learner_device(cfg.device)
    if cfg.name is not None and (not cfg.name or "/" in cfg.name):
        raise ConfigError(f"name={cfg.name!r}: expected a folder name without '/' (or null)")


def _check_validation(cfg: DictConfig) -> None:
    """``eval.validation`` cells (none equal to G1–G8 or a fit-sweep point) and ``eval.select=validation``."""
    from fitrl.training.validation import validation_tasks

    cells = to_container(cfg.eval.validation)
    try:
        validation_tasks(cells, default_chamfer=sim_config(cfg).geometry.chamfer)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if cfg.eval.select in VALIDATION_SELECT_MODES and not cells:
        raise ConfigError(f"eval.select={cfg.eval.select!r} ranks actors on eval.validation's cells: give at least one "
                          "(e.g. eval.validation='[{fit_mm: -0.045, chamfer_mm: 0.05}]'), or use eval.select=mean")


def _check_backend(cfg: DictConfig) -> None:
    """``collection.backend`` / ``workers`` / ``ray_address``; with ``ray``, what it can run (checked
    without starting Ray; the cluster's size is checked when it is joined, before anything is built)."""
    co = cfg.collection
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
    """The :class:`~fitrl.envs.variation.VariationConfig` of ``env.variation`` in cell ``env.cell`` (+ overrides)."""
    over = to_container(cfg.env.variation_overrides) if cfg.env.variation_overrides is not None else {}
    return cell_variation(str(cfg.env.cell), str(cfg.env.variation), over)


def episode_mm(cfg: DictConfig) -> dict[str, float | str]:
    """``env.episode`` as plain ``{"success_depth_mm": …, "start_gap_mm": …, "axial_reward_exempt": …}`` (what
    actor meta stores; lengths in mm), a null length replaced by the cell's (``env.cell``)."""
    cell = cell_values(str(cfg.env.cell))
    out = {}
    for k, v in to_container(cfg.env.episode).items():
        if v is None and k in cell:
            v = cell[k]
        out[k] = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v
    return out


def sim_config(cfg: DictConfig):
    """The :class:`~fitrl.envs.config.SimConfig` of cell ``env.cell`` with the episode geometry of ``env.episode``."""
    return cell_sim_config(str(cfg.env.cell), episode_mm(cfg))


def episode_config(cfg: DictConfig):
    """The :class:`~fitrl.envs.config.EpisodeConfig` of ``env.episode`` (ValueError naming a bad value)."""
    return EpisodeConfig.from_mm(**episode_mm(cfg))


def batch_per_task(cfg: DictConfig) -> int:
    """Mini-batch per task: ``network.batch_per_task`` or the preset's."""
    if cfg.network.batch_per_task is not None:
        return int(cfg.network.batch_per_task)
    return int(NETWORK_PRESETS[cfg.network.preset]["batch_per_task"])
