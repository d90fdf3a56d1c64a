"""Trained actors on disk: ``runs/<name>/actor.pt`` (+ ``actor_best.pt``, + ``actors/step_<N>.pt`` with
``eval.keep_actors``) and ``actor_meta.json``.

``actor*.pt`` is the actor's ``state_dict`` (load with ``weights_only=True``); ``actor_meta.json`` says
how to rebuild the actor and the env it acts in::

    {"format": 1, "fitrl_version", "algo", "method", "obs_shape": [m, D], "action_dim",
     "network": {make_actor kwargs}, "task_encoding": bool, "num_tasks",
     "train_tasks": [names], "eval_tasks": [names], "fit": {"range_mm", "n_subtasks"},
     "controller": {"mode", "k_hat": [10] ([9] FBCC gains for mode fbcc_rl), "action_map",
                    "residual_fraction", "mdrl_controller" (algo mdrl only: fbcc | fvfc_kv0)},
     "env": {"vision", "variation", "variation_overrides", "frames"},
     "weights": {"final": {"file", "step"}, "best": {"file", "step", "mean_success"},
                 "step:N": {"file", "step", "mean_success"} (each kept evaluation's actor)},
     "buffers": "buffers/step_…" (saved replay buffers, for distillation), "run_dir"}

The env and controller the meta describes, and the actor as a policy, are built by
:mod:`fitrl.episodes.policy_env`.

Examples:
    >>> import tempfile
    >>> meta = {"format": 1, "fitrl_version": fitrl.__version__, "obs_shape": [3, 17], "action_dim": 6, "network": {}}
    >>> run = tempfile.mkdtemp()                                      # `fitrl train` writes runs/<name>/
    >>> save_actor(run, build_actor(meta), meta, "best", step=0).name  # here: random weights
    'actor_best.pt'
    >>> actor, meta = load_actor(run, which="best")
    >>> meta["weights"]["best"]
    {'file': 'actor_best.pt', 'step': 0}
    >>> weights_file("step:15008"), weights_file("final")
    ('actors/step_000000015008.pt', 'actor.pt')
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path
from typing import Any, Sequence

import torch

import fitrl
from fitrl.common.io import read_json_object, save_torch_atomic, write_json_atomic
from fitrl.models.networks import make_actor

__all__ = [
    "META_FILE",
    "WEIGHT_FILES",
    "build_actor",
    "load_actor",
    "load_tensor_file",
    "read_meta",
    "read_task_agnostic_meta",
    "save_actor",
    "task_agnostic_problems",
    "weights_file",
]

META_FILE = "actor_meta.json"
WEIGHT_FILES = {"final": "actor.pt", "best": "actor_best.pt"}
_FORMAT = 1
_WHICH = "'final', 'best' or 'step:N' (N: an evaluated step of a run trained with eval.keep_actors=true)"


def weights_file(which: str) -> str:
    """The file (relative to the run folder) that holds the actor ``which`` names: ``final`` (``actor.pt``),
    ``best`` (``actor_best.pt``) or ``step:N``, the actor evaluated at env step N (``actors/step_<N>.pt``, kept
    with ``eval.keep_actors``); anything else is a ``ValueError`` naming it."""
    if which in WEIGHT_FILES:
        return WEIGHT_FILES[which]
    head, _, n = str(which).partition(":")
    if head == "step" and n.isdigit():
        return f"actors/step_{int(n):012d}.pt"
    raise ValueError(f"which={which!r}: expected {_WHICH}")


def save_actor(run_dir: str | os.PathLike, actor: torch.nn.Module, meta: dict, which: str = "final",
               **info: Any) -> Path:
    """Write ``actor.pt`` (``which="final"``), ``actor_best.pt`` or ``actors/step_<N>.pt`` (``"step:N"``,
    :func:`weights_file`) and update ``actor_meta.json``.

    ``info`` (e.g. ``step=…``, ``mean_success=…``) is recorded under ``meta["weights"][which]``.
    """
    run_dir = Path(run_dir)
    f = run_dir / weights_file(which)
    f.parent.mkdir(parents=True, exist_ok=True)
    save_torch_atomic({k: v.detach().clone() for k, v in actor.state_dict().items()}, f)
    meta_file = run_dir / META_FILE
    cur = (read_json_object(meta_file, "move it aside; it is rewritten from the run's config")
           if meta_file.exists() else dict(meta))
    cur.update({k: v for k, v in meta.items() if k != "weights"})
    cur.setdefault("weights", {})[which] = {"file": f.relative_to(run_dir).as_posix(), **info}
    write_json_atomic(meta_file, cur)
    return f


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return text[0] if text else type(e).__name__


def load_tensor_file(f: str | os.PathLike, advice: str, error: type[Exception] = ValueError) -> Any:
    """``torch.load(f, weights_only=True)``: tensors and plain python values only, never code.

    A file that holds anything else (a pickled object: loading it could run code) or is damaged
    (truncated, not a ``torch.save`` file) is an ``error`` naming ``f``, what is wrong and ``advice``
    (what to do); the file is never unpickled with ``weights_only=False``.
    """
    f = Path(f)
    if not f.is_file():
        raise FileNotFoundError(f"{f} not found{' (it is a folder)' if f.is_dir() else ''}: {advice}")
    try:
        return torch.load(f, weights_only=True, map_location="cpu")
    except pickle.UnpicklingError:
        raise error(f"{f} holds more than tensors and plain values (or is damaged): refused unread, since "
                    f"unpickling it could run code; {advice}") from None
    except Exception as e:  # noqa: BLE001 - truncated / foreign file: torch raises OSError, RuntimeError, EOFError
        raise error(f"{f} is damaged (truncated?) and cannot be read ({_first_line(e)}): {advice}") from None


def read_meta(run_dir: str | os.PathLike) -> dict:
    """``run_dir/actor_meta.json`` (JSON only), checked for the format this fitrl writes."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run folder {run_dir} does not exist")
    f = run_dir / META_FILE
    if not f.exists():
        raise FileNotFoundError(f"{f} not found: {run_dir} holds no trained actor (train one with `fitrl train` "
                                "and let it finish, or give the run folder that holds actor_meta.json)")
    meta = read_json_object(f, "it is written by `fitrl train` / `fitrl distill`; restore it from that run")
    if meta.get("format") != _FORMAT:
        raise ValueError(f"{f}: actor format {meta.get('format')!r}, this fitrl reads {_FORMAT}")
    return meta


def read_task_agnostic_meta(run_dir: str | os.PathLike) -> dict:
    """:func:`read_meta`, refusing a task-encoded actor (a teacher needs a task id, so it cannot play a
    Table 6 group or a fit it was not trained on)."""
    meta = read_meta(run_dir)
    if meta["task_encoding"]:
        raise ValueError(f"{run_dir} holds a task-encoded actor ({meta.get('method')!r}, a teacher); give a "
                         f"task-agnostic one (a student, DR or STRL)")
    return meta


def task_agnostic_problems(run_dirs: Sequence[str | os.PathLike]) -> list[str]:
    """Why each of ``run_dirs`` cannot play a group or a fit sweep (:func:`read_task_agnostic_meta`'s
    errors, one ``"--run 'DIR': why"`` line per bad folder); empty if all can."""
    problems = []
    for run in run_dirs:
        try:
            read_task_agnostic_meta(run)
        except (OSError, ValueError) as e:
            problems.append(f"--run {str(run)!r}: {e}")
    return problems


def build_actor(meta: dict) -> torch.nn.Module:
    """A fresh actor with the architecture ``meta`` describes (random weights)."""
    net = dict(meta["network"])
    if "mlp_hidden" in net:
        net["mlp_hidden"] = tuple(net["mlp_hidden"])
    return make_actor(tuple(meta["obs_shape"]), int(meta["action_dim"]), **net)


def load_actor(run_dir: str | os.PathLike, which: str = "final") -> tuple[torch.nn.Module, dict]:
    """Rebuild the actor saved by ``fitrl train`` in ``run_dir``: returns ``(actor, meta)``.

    ``which``: ``"final"`` (``actor.pt``, the end of training), ``"best"`` (``actor_best.pt``, the
    actor ``eval.select`` kept) or ``"step:N"`` (the actor evaluated at step N, :func:`weights_file`).
    Raises on a version or format mismatch.
    """
    meta = read_meta(run_dir)
    name = weights_file(which)
    if meta.get("fitrl_version") != fitrl.__version__:
        raise ValueError(f"{run_dir}: actor written by fitrl {meta.get('fitrl_version')}, this is fitrl "
                         f"{fitrl.__version__}")
    f = Path(run_dir) / name
    if which in WEIGHT_FILES:
        other = "final" if which == "best" else "best"
        advice = (f"use the other weights (--which {other}: {WEIGHT_FILES[other]}) or restore {f.name} from the run "
                  "that wrote it")
    else:
        kept = sorted(int(k[5:]) for k in meta.get("weights", {}) if k.startswith("step:"))
        advice = (f"the run kept the actors of steps {kept}" if kept else
                  "the run kept no evaluated actors (train with eval.keep_actors=true)")
    if not f.exists():
        raise FileNotFoundError(f"{f} not found (which={which!r}): {advice}")
    actor = build_actor(meta)
    weights = load_tensor_file(f, advice)
    try:
        actor.load_state_dict(weights)
    except Exception as e:  # noqa: BLE001 - wrong keys or shapes: not this meta's network
        raise ValueError(f"{f} does not fit the network {META_FILE} describes ({_first_line(e)}): "
                         f"{advice}") from None
    actor.eval()
    return actor, meta
