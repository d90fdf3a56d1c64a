"""Run folders and the library entry of ``fitrl train``.

:func:`new_run` creates a run folder (never over an existing one), :func:`resume_run` reloads one and
checks the config hash and fitrl version, :func:`restart_run` moves a run folder aside (never deletes
it) so that the same run can start again, :func:`run_train` does one of them and then
:func:`~fitrl.training.loop.train` (what ``fitrl train`` and ``fitrl run`` call). One process at a time
writes a run folder: :func:`run_train` holds its lock (:mod:`fitrl.common.lock`) from the first write
to the end, and a second one exits at once naming the holder's PID.

Nothing read from a run folder can run code: configs are YAML (OmegaConf's safe loader), logs and
metadata JSON / CSV text, checkpoints ``torch.load(weights_only=True)``, replay buffers raw bytes
(:mod:`fitrl.collectors.replay`). :func:`resume_run` parses every file a resume reads before anything
is built or written, so a damaged one is one error naming it.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any, Callable

from omegaconf import DictConfig, OmegaConf

import fitrl
from fitrl.common.io import first_bad_jsonl_line, read_json_object, write_json_atomic, write_text_atomic
from fitrl.common.lock import LOCK_NAME, check_free, hold
from fitrl.training.checkpoint import check_compatible, load_checkpoint, restart_advice
from fitrl.training.config import (
    ConfigError,
    config_hash,
    load_config,
    load_saved_config,
    to_container,
    validate_config,
)
from fitrl.training.loop import train

__all__ = ["check_run_files", "default_run_name", "new_run", "plan_new_run", "restart_run", "resume_run", "run_train"]


def default_run_name(cfg: DictConfig, config_name: str | None = None) -> str:
    task = f"-{cfg.task}" if cfg.algo in ("sac", "mdrl") else ""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return f"{config_name or 'default'}-{cfg.algo}{task}-s{cfg.seed}-{stamp}"


def plan_new_run(cfg: DictConfig, run_dir: str | Path | None = None, config_name: str | None = None) -> Path:
    """Validate ``cfg`` and return its new run folder (``run_dir``, or ``runs_dir/name``); refuses a folder
    that exists and holds anything but a lock file, or that another process holds. Reads only."""
    validate_config(cfg)
    if run_dir is None:
        name = cfg.name or default_run_name(cfg, config_name)
        run_dir = Path(cfg.runs_dir) / name
    run_dir = Path(run_dir)
    check_free(run_dir)
    if run_dir.exists() and (not run_dir.is_dir() or any(p.name != LOCK_NAME for p in run_dir.iterdir())):
        if (run_dir / "checkpoints" / "last.pt").exists():
            raise ConfigError(f"run folder {run_dir} already exists: continue it with `fitrl train --resume "
                              f"{run_dir}`, start it again with `fitrl train --restart {run_dir}`, or pick "
                              "another name=… / --run-dir")
        raise ConfigError(f"run folder {run_dir} already exists and holds no checkpoint (killed before its first "
                          f"one?): {restart_advice(run_dir)}, or pick another name=… / --run-dir")
    return run_dir


def new_run(cfg: DictConfig, run_dir: str | Path | None = None, config_name: str | None = None) -> Path:
    """Validate ``cfg`` and create its run folder (error if it exists, :func:`plan_new_run`); writes
    ``config.yaml`` and ``run.json`` under the folder's lock."""
    run_dir = plan_new_run(cfg, run_dir, config_name)
    run_dir.mkdir(parents=True, exist_ok=True)
    with hold(run_dir):
        plan_new_run(cfg, run_dir, config_name)  # again, under the lock: another process may have been first
        write_text_atomic(run_dir / "config.yaml", OmegaConf.to_yaml(cfg))
        write_json_atomic(run_dir / "run.json", {"fitrl_version": fitrl.__version__, "config_hash": config_hash(cfg),
                                                 "config_name": config_name or "default",
                                                 "created": datetime.now().isoformat(timespec="seconds")})
    return run_dir


def _saved_config(path: Path, overrides: Sequence[str], advice: str) -> DictConfig:
    """``load_saved_config`` with a damaged or foreign ``config.yaml`` as one error naming it."""
    if not path.is_file():
        raise ConfigError(f"{path} not found: {advice}")
    try:
        path.read_bytes().decode("utf-8")
        return load_saved_config(path, overrides)
    except ConfigError as e:
        if str(path) in str(e):  # a bad key / value of the saved file itself
            raise ConfigError(f"{e}: {advice}") from None
        raise  # a bad override: the message names it
    except Exception as e:  # noqa: BLE001 - YAML syntax, binary content, not a mapping
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise ConfigError(f"{path} is not a readable fitrl config ({first}): {advice}") from None


def _is_csv_row(row: str) -> bool:
    """``step,value`` with a numeric step (TorchRL's ``CSVLogger`` rows)."""
    parts = row.split(",")
    if len(parts) != 2:
        return False
    try:
        step, _ = float(parts[0]), float(parts[1])
    except ValueError:
        return False
    return math.isfinite(step)


def check_run_files(run_dir: str | Path) -> None:
    """Parse every file of ``run_dir`` that a resume reads as text before it writes anything.

    ``actor_meta.json`` (JSON object), ``logs/**/*.csv`` (``step,value`` rows, what ``trim_logs``
    rewrites) and ``logs/eval*.jsonl`` (one JSON object per line). A file that is not what it should be
    (damaged, or a planted pickle) is a :class:`ConfigError` naming it; nothing is unpickled or run.
    """
    run_dir = Path(run_dir)
    fix = f"put back a good copy, or {restart_advice(run_dir)}"

    def text(f: Path) -> str:
        try:
            return f.read_bytes().decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError(f"{f} is not a text file (damaged?): {fix}") from None

    meta = run_dir / "actor_meta.json"
    if meta.exists():
        read_json_object(meta, fix, error=ConfigError)
    logs = run_dir / "logs"
    for f in sorted(logs.rglob("*.csv")) if logs.is_dir() else ():
        for row in text(f).splitlines():
            if row and not _is_csv_row(row):
                raise ConfigError(f"{f}: row {row[:40]!r} is not 'step,value' (damaged?): {fix}")
    for f in sorted(logs.glob("eval*.jsonl")) if logs.is_dir() else ():
        k = first_bad_jsonl_line(text(f))
        if k is not None:
            raise ConfigError(f"{f}: line {k} is not a JSON object (damaged?): {fix}")


def resume_run(run_dir: str | Path, overrides: Sequence[str] = (), allow_config_change: bool = False
               ) -> tuple[DictConfig, dict[str, Any]]:
    """Config (``run_dir/config.yaml`` + overrides) and last checkpoint of a run, checked for resume.

    Overrides of run-control keys (``total_steps``, ``eval.*``, …) are always allowed; any other change
    needs ``allow_config_change``. Nothing in the folder is written here; every file the resume reads
    as text is parsed first (:func:`check_run_files`), the checkpoint is loaded with
    ``weights_only=True`` and the replay buffers are checked (sizes, CRC-32) when they are restored.

    What a resume reproduces (measured in ``tests/test_resume.py``): it continues from the
    checkpoint's step with the networks, target networks, α_j, Adam states, actor average, PCGrad and
    task-selector RNGs, the global torch / numpy / python RNGs, the update credit, the best evaluation
    and the replay buffers (contents, FIFO cursors, sampling RNG) exactly as saved. Relative to the
    uninterrupted run, these are **equal**: the final step and update counts, the per-task buffer
    counts, the evaluation and checkpoint steps (multiples of their intervals) with their update
    counts, every buffer row stored before the checkpoint, and every CSV / ``eval.jsonl`` row up to
    the checkpoint's step (rows after it are trimmed, then logged again). These are **not**
    checkpointed, so they **differ**: the env (MuJoCo state, frame stacks, per-episode variation, its
    RNG) — a resume starts fresh episodes, seeded ``seed + 1_000_003 × resumes`` — and the episodes in
    flight at the checkpoint are dropped (their transitions stay in the buffers; they count as no
    completed episode), so the transitions collected after the checkpoint, the updates made on them,
    the final weights, the evaluation scores and the episode counts differ (relative L2 distance of
    the final actor: 0.0045 on configs/tiny.yaml, 112 steps past a checkpoint at 128; the issue saw
    0.07 on a longer run); the log cadence (a line every ``logger.log_interval`` updates)
    restarts at the checkpoint, so CSV rows after it fall on other steps unless the checkpoint step was
    a log step; timings differ. A resume is itself deterministic: two resumes from one checkpoint give
    bit-identical weights, optimiser and selector states, buffers, logs (timings aside) and summaries.
    The CSV folder is ``logs/<run folder name>``: resume a folder under the name it was created with.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"cannot resume: run folder {run_dir} does not exist")
    if not (run_dir / "config.yaml").exists():
        raise ConfigError(f"cannot resume: {run_dir} is not a run folder (no config.yaml): give the folder "
                          "`fitrl train` printed, or start a new run")
    state = load_checkpoint(run_dir, "last")
    cfg = _saved_config(run_dir / "config.yaml", overrides, f"put back a good copy, or {restart_advice(run_dir)} "
                        "with --config NAME")
    validate_config(cfg)
    check_compatible(state, to_container(cfg), allow_config_change)
    check_run_files(run_dir)
    return cfg, state


def _aside_name(run_dir: Path) -> Path:
    stamp = int(time.time())
    stale = run_dir.with_name(f"{run_dir.name}.stale-{stamp}")
    k = 1
    while stale.exists():
        stale, k = run_dir.with_name(f"{run_dir.name}.stale-{stamp}-{k}"), k + 1
    return stale


def restart_run(run_dir: str | Path, overrides: Sequence[str] = (), config: str | None = None,
                echo: Callable[[str], Any] = print) -> tuple[DictConfig, Path]:
    """Move ``run_dir`` aside to ``<name>.stale-<time>`` (nothing is deleted) to start it again.

    The new run's config is ``run_dir/config.yaml`` (or ``config``, a config name, when given), with
    ``overrides`` (any key: it is a new run). It is validated before the folder is moved. Returns the
    config and where the old folder went; :func:`run_train` then creates ``run_dir`` afresh.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"--restart {run_dir}: no such run folder (start a new run with "
                                f"--run-dir {run_dir})")
    if config is not None:
        cfg = load_config(config, list(overrides))
    else:
        cfg = _saved_config(run_dir / "config.yaml", overrides,
                            f"give the config to start {run_dir} again from with --config NAME")
    validate_config(cfg)
    with hold(run_dir):  # never move a folder another process is writing
        stale = _aside_name(run_dir)
        os.replace(run_dir, stale)
        (stale / LOCK_NAME).unlink(missing_ok=True)
    echo(f"moved {run_dir} aside to {stale}; starting it again")
    return cfg, stale


def _config_name(run_dir: Path) -> str | None:
    """``config_name`` recorded in a run's ``run.json`` (``None`` if absent or unreadable)."""
    try:
        name = json.loads((run_dir / "run.json").read_bytes().decode("utf-8")).get("config_name")
    except (OSError, ValueError, AttributeError):
        return None
    return name if isinstance(name, str) else None


def run_train(overrides=(), config: str | None = None, resume: str | None = None, run_dir: str | None = None,
              allow_config_change: bool = False, echo=print, restart: str | None = None) -> dict:
    """Library entry point of ``fitrl train`` (same arguments as the CLI); returns the summary.

    One of: a new run (``config`` / ``run_dir``), ``resume=RUN_DIR`` (continue from its last
    checkpoint) or ``restart=RUN_DIR`` (move the folder aside and start that run again, see
    :func:`restart_run`).
    """
    if restart is not None:
        if resume is not None or run_dir is not None:
            raise ConfigError(f"--restart {restart} names the run folder: drop --resume / --run-dir")
        check_free(restart)
        old = _config_name(Path(restart))
        cfg, _ = restart_run(restart, list(overrides), config=config, echo=echo)
        return _train_new(cfg, restart, Path(config).stem if config else old, echo)
    if resume is not None:
        if config is not None or run_dir is not None:
            raise ConfigError("--resume takes the config from the run folder: drop --config / --run-dir")
        check_free(resume)  # before reading: a folder being written is refused, not reported damaged
        last = _stat(Path(resume) / "checkpoints" / "last.pt")
        cfg, state = resume_run(resume, list(overrides), allow_config_change)
        with hold(resume):
            if _stat(Path(resume) / "checkpoints" / "last.pt") != last:
                raise ConfigError(f"{Path(resume) / 'checkpoints' / 'last.pt'} changed while this resume started "
                                  "(another process wrote it): run the command again")
            if overrides:  # validated above: persist the new run-control values (or allowed changes)
                tmp = Path(resume) / "config.yaml.tmp"
                tmp.write_text(OmegaConf.to_yaml(cfg))
                os.replace(tmp, Path(resume) / "config.yaml")
            return train(cfg, resume, state, echo=echo)
    cfg = load_config(config, list(overrides))
    return _train_new(cfg, run_dir, Path(config).stem if config else None, echo)


def _stat(f: Path) -> tuple[int, int, int] | None:
    try:
        st = f.stat()
    except FileNotFoundError:
        return None
    return st.st_ino, st.st_size, st.st_mtime_ns


def _train_new(cfg: DictConfig, run_dir: str | Path | None, config_name: str | None, echo: Callable) -> dict:
    """A new run folder (:func:`new_run`) and its training, both under the folder's lock."""
    path = plan_new_run(cfg, run_dir, config_name)  # reads only: a refused folder is left as it was
    path.mkdir(parents=True, exist_ok=True)
    with hold(path):
        new_run(cfg, path, config_name)
        return train(cfg, path, echo=echo)
