"""Training logs through ``torchrl.record.loggers``: CSV always, wandb (offline by default) optionally.

Scalar names (x axis: collected env steps)::

    episode/{return,success,length}_<task>   completed training episodes since the last log
    episode/count_<task>, buffer/<task>, selector/<task>   transitions stored, times picked (Eq. 18)
    loss/{actor,critic,alpha}, loss/entropy, loss/critic_<task>, loss/actor_<task>, alpha/<task>
    pcgrad/conflict_{actor,critic}           fraction of task pairs with g_i · g_j < 0 (Eq. 20)
    speed/{env_steps_per_s,updates_per_s,collect_steps_per_s,update_ms}
    eval/{success,reward,steps}_<task>, eval/mean_success

The CSV files are TorchRL's ``CSVLogger`` layout: ``logs/<exp>/scalars/<name>.csv`` with ``step,value``
rows. Evaluations are also appended to ``logs/eval.jsonl`` (one JSON object per evaluation).
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from pathlib import Path
from typing import Any, Sequence

import torch
from tensordict import TensorDictBase
from torchrl.record.loggers import CSVLogger

__all__ = ["EpisodeStats", "RunLogger", "trim_logs"]


def _wandb_mode() -> str | None:
    """``offline`` unless ``WANDB_MODE`` says ``online``; ``None`` when wandb is disabled."""
    mode = os.environ.get("WANDB_MODE", "offline").lower()
    if mode in ("disabled", "off", "false", "0"):
        return None
    return "online" if mode in ("online", "run") else "offline"


class RunLogger:
    """CSV + optional wandb; ``log(dict, step)`` writes every scalar to each backend.

    Args:
        log_dir: the CSV root (``runs/<name>/logs``).
        exp_name: experiment name (the CSV sub-folder and the wandb run name).
        wandb_dir: wandb ``save_dir``; ``None`` disables wandb.
        wandb_id: resume this wandb run (a resumed training run passes the saved id).
        config: logged as hyper-parameters.
    """

    def __init__(self, log_dir: str | os.PathLike, exp_name: str, *, wandb_dir: str | os.PathLike | None = None,
                 wandb_id: str | None = None, project: str = "fitrl", config: dict | None = None) -> None:
        self.csv = CSVLogger(exp_name=exp_name, log_dir=str(log_dir))
        self.wandb = None
        mode = _wandb_mode() if wandb_dir is not None else None
        if mode is not None:
            from torchrl.record.loggers.wandb import WandbLogger

            self.wandb = WandbLogger(exp_name=exp_name, offline=mode == "offline", save_dir=str(wandb_dir),
                                     id=wandb_id, project=project, config=config or {},
                                     log_env_packages=False)
        if config is not None:
            self.csv.log_hparams(_flat(config))

    @property
    def wandb_id(self) -> str | None:
        if self.wandb is None:
            return None
        return getattr(self.wandb.experiment, "id", None)

    def log(self, metrics: dict[str, float], step: int) -> None:
        for k, v in metrics.items():
            self.csv.log_scalar(k, float(v), step=int(step))
        if self.wandb is not None and metrics:
            self.wandb.log_metrics({k: float(v) for k, v in metrics.items()}, step=int(step))

    def close(self) -> None:
        if self.wandb is not None:
            try:
                self.wandb.experiment.finish()
            except Exception:  # noqa: BLE001 - closing a logger must never fail a run
                pass


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def trim_logs(log_dir: str | os.PathLike, step: int) -> None:
    """Drop CSV rows and ``eval*.jsonl`` lines logged after ``step`` (a resumed run re-logs them)."""
    root = Path(log_dir)
    if not root.exists():
        return
    for f in root.rglob("*.csv"):
        rows = f.read_text().splitlines()
        keep = [r for r in rows if r and _row_step(r) <= step]
        if len(keep) != len(rows):
            f.write_text("".join(r + "\n" for r in keep))
    for ev in sorted(root.glob("eval*.jsonl")):
        lines = [ln for ln in ev.read_text().splitlines() if ln.strip()]
        keep = [ln for ln in lines if json.loads(ln).get("step", 0) <= step]
        if len(keep) != len(lines):
            ev.write_text("".join(ln + "\n" for ln in keep))


def _row_step(row: str) -> float:
    try:
        return float(row.split(",", 1)[0])
    except ValueError:
        return float("-inf")


class EpisodeStats:
    """Per-task return, success and length of the episodes completed in collected batches."""

    def __init__(self, task_names: Sequence[str]) -> None:
        self.names = list(task_names)
        self.last: list[tuple[int, float]] = []
        self.reset()
        self.total = [0] * len(self.names)

    def reset(self) -> None:
        self.acc: dict[str, list[list[float]]] = defaultdict(lambda: [[] for _ in self.names])

    def add(self, data: TensorDictBase) -> int:
        """Record the completed episodes of a flat batch; returns how many completed."""
        done = data.get(("next", "done")).reshape(-1)
        if not bool(done.any()):
            self.last = []
            return 0
        tid = data.get("task_id").reshape(-1)[done].tolist()
        ret = data.get(("next", "episode_reward")).reshape(-1)[done].tolist()
        length = data.get(("next", "step_count")).reshape(-1)[done].tolist()
        succ = data.get(("next", "info", "success")).reshape(-1)[done].float().tolist()
        self.last = list(zip(tid, succ))  # this batch's finished episodes: (task id, success)
        for j, r, n, s in zip(tid, ret, length, succ):
            self.acc["return"][j].append(r)
            self.acc["length"][j].append(n)
            self.acc["success"][j].append(s)
            self.total[j] += 1
        return len(tid)

    def metrics(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for key, per_task in self.acc.items():
            for name, vals in zip(self.names, per_task):
                if vals:
                    out[f"episode/{key}_{name}"] = sum(vals) / len(vals)
        for name, n in zip(self.names, self.total):
            out[f"episode/count_{name}"] = n
        return out

    def recent(self) -> tuple[float | None, float | None]:
        """(mean return, mean success) over all tasks since the last reset, for the progress bar."""
        r = [v for vals in self.acc["return"] for v in vals] if "return" in self.acc else []
        s = [v for vals in self.acc["success"] for v in vals] if "success" in self.acc else []
        return (sum(r) / len(r) if r else None, sum(s) / len(s) if s else None)


def stats_to_metrics(names: Sequence[str], task_names: Sequence[str], stats: list[torch.Tensor]) -> dict[str, float]:
    """Average a list of :meth:`SACUpdater.update` vectors (one host sync) into named scalars."""
    if not stats:
        return {}
    mean = torch.stack(stats).mean(0).tolist()
    out: dict[str, Any] = {}
    rename = {"loss_actor": "loss/actor", "loss_critic": "loss/critic", "loss_alpha": "loss/alpha",
              "entropy": "loss/entropy", "conflict_actor": "pcgrad/conflict_actor",
              "conflict_critic": "pcgrad/conflict_critic"}
    for name, v in zip(names, mean):
        if name in rename:
            out[rename[name]] = v
        else:
            kind, j = name.rsplit("_", 1)
            t = task_names[int(j)]
            out[{"alpha": f"alpha/{t}", "loss_critic": f"loss/critic_{t}", "loss_actor": f"loss/actor_{t}"}[kind]] = v
    return out
