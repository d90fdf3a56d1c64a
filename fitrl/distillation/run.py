"""``fitrl distill RUN_DIR``: multi-teacher policy distillation (paper §3.4, Eqs. 22–24).

Loads the MTRL run's saved per-task replay buffers and its actor (the teachers: the shared actor under
each task's one-hot), labels every stored state with its task's teacher (μ, σ), strips the task
encoding (Eq. 23) and trains a fresh, task-agnostic student (deeper/wider LSTM, no task input) with
KL(teacher ‖ student) (Eq. 24), a held-out split and early stopping. Per-epoch held-out MSE of μ
and σ (Fig. 8) goes to CSV (always) and wandb. Optional DAgger: the student acts on every subtask,
the teachers label the visited states, the student retrains on the union.

The student is written to ``RUN_DIR/<out>/`` (default ``student``) in the :mod:`fitrl.models.saved_actor` format, so
``fitrl evaluate --method fvfc-mtrl-pd --run RUN_DIR/student`` loads it. A relative ``out`` is resolved
against the run folder (not the working directory), an absolute one is used as given
(:func:`student_dir`). Nothing existing is overwritten: an ``out`` folder that exists and is not
empty is refused before anything is read.
"""

from __future__ import annotations

import json
import time
from contextlib import ExitStack
from pathlib import Path

import torch

import fitrl
from fitrl.collectors.replay import load_task_buffers
from fitrl.distillation.trainer import dataset_from_buffers, label_with_teacher, train_student
from fitrl.models.networks import make_actor, network_kwargs
from fitrl.common.io import write_json_atomic
from fitrl.common.lock import check_free, hold
from fitrl.episodes import actor_policy, episode_keys, episode_seed, make_policy_env, policy_tasks, rollout_steps
from fitrl.models.saved_actor import load_actor, save_actor
from fitrl.training.kept import resolve_which
from fitrl.training.logs import RunLogger
from fitrl.transforms.task_encoding import strip_task_encoding

#: The student: deeper and wider than the default teacher (paper §3.4), still cheap to run.
STUDENT_NETWORK = {"extractor": "lstm", "lstm_hidden": 64, "lstm_layers": 3, "mlp_hidden": (256, 256)}


def student_dir(run_dir: str | Path, out: str | Path = "student") -> Path:
    """Where :func:`distill` writes: ``run_dir / out`` (an absolute ``out`` as given), checked to be new.

    Raises ``ValueError`` for an empty ``out`` or one that is the run folder (or holds it), and
    ``FileExistsError`` for a folder that exists and is not empty (an earlier student, say).
    """
    run_dir = Path(run_dir)
    if not str(out).strip():
        raise ValueError(f"--out={str(out)!r}: expected a folder name, e.g. --out student2 (resolved against "
                         f"the run folder {run_dir})")
    out_dir = run_dir / out
    if out_dir.resolve() == run_dir.resolve() or out_dir.resolve() in run_dir.resolve().parents:
        raise ValueError(f"--out {out}: resolves to {out_dir}, the teacher run folder {run_dir} itself or a folder "
                         "above it (--out is resolved against the run folder): name a new sub-folder, e.g. "
                         "--out student2")
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        what = "a student from an earlier `fitrl distill`" if (out_dir / "actor.pt").exists() else "files"
        raise FileExistsError(f"--out {out}: {out_dir} already exists and holds {what} (the teacher run "
                              f"{run_dir} is untouched): pass another --out NAME (resolved against the run "
                              f"folder), or move {out_dir} aside")
    return out_dir


def _check_teacher(run_dir: Path, meta: dict) -> None:
    if meta.get("method") == "fvfc-mtrl-pd" or meta.get("algo") == "distilled":
        teacher = meta.get("teacher_run")
        raise ValueError(f"{run_dir} holds a distilled student, not an MTRL teacher: give the MTRL run folder"
                         + (f" ({teacher})" if teacher else ""))
    if not meta.get("task_encoding"):
        raise ValueError(f"{run_dir} holds a {meta.get('algo')!r} actor without task input; distillation needs "
                         "the multi-task (mtsac) teacher")
    if not meta.get("buffers") or not (run_dir / meta["buffers"]).exists():
        raise FileNotFoundError(f"{run_dir}: no saved replay buffers ({meta.get('buffers')!r}); run `fitrl train` "
                                "to the end with an mtsac config")


def dagger_states(student, teacher, meta: dict, episodes_per_task: int, seed: int) -> dict:
    """Roll the student out on every training subtask; label the visited states with the teachers.

    ``episodes_per_task`` seeded episodes per subtask (trial ``k`` of task ``j``:
    ``episode_seed(seed, episode_keys(tasks)[j], k)``),
    batched in one env and run with :func:`fitrl.episodes.rollout_steps`; every state a slot
    acted on before its episode ended is kept, with its task id.

    Examples:
        Untrained teacher and student, and a teacher meta written by hand (``load_actor`` reads a real one):

        >>> from fitrl.models.saved_actor import build_actor
        >>> from fitrl.transforms.controller import DEFAULT_K_HAT
        >>> meta = {"algo": "mtsac", "fit": {"range_mm": [-0.04, 0.04], "n_subtasks": 4},
        ...         "train_tasks": ["T1", "T2", "T3", "T4"], "eval_tasks": ["T1", "T4"],
        ...         "task_encoding": True, "num_tasks": 4,
        ...         "controller": {"mode": "fvfc", "k_hat": DEFAULT_K_HAT.tolist(), "action_map": "residual",
        ...                        "residual_fraction": 0.2},
        ...         "env": {"vision": "analytic", "variation": "none", "frames": 3},
        ...         "obs_shape": [3, 33], "action_dim": 10, "network": {}}
        >>> teacher, student = build_actor(meta), build_actor(dict(meta, obs_shape=[3, 29]))  # 29 + 4 one-hot
        >>> extra = dagger_states(student, teacher, meta, episodes_per_task=1, seed=100)
        >>> sorted(extra), extra["observation"].shape[1:], extra["teacher_loc"].shape[1:]
        (['observation', 'task_id', 'teacher_loc', 'teacher_scale'], torch.Size([3, 29]), torch.Size([10]))
    """
    tasks = policy_tasks(meta, "train")
    n = len(tasks) * episodes_per_task
    env = make_policy_env(meta, tasks, n, seed=seed, slot_tasks=[j for j in range(len(tasks))
                                                                  for _ in range(episodes_per_task)])
    ids = [j for j in range(len(tasks)) for _ in range(episodes_per_task)]
    keys = episode_keys(tasks)
    env.base_env.queue_reset(task_id=ids, episode_seed=[episode_seed(seed, keys[j], k) for j in range(len(tasks))
                                                         for k in range(episodes_per_task)])
    num_tasks = int(meta["num_tasks"])
    pol_meta = dict(meta, obs_shape=[meta["obs_shape"][0], meta["obs_shape"][1] - num_tasks])
    policy = actor_policy(student, pol_meta)

    def student_acts(td):  # the student sees the observation without the task encoding (Eq. 23)
        stripped = td.clone()
        stripped.set("observation", strip_task_encoding(td["observation"], num_tasks))
        return td.set("action", policy(stripped)["action"])

    obs, tid = [], []
    for s in rollout_steps(env, student_acts):
        live = torch.from_numpy(s.live)
        obs.append(s.td["observation"][live].clone())
        tid.append(s.td["task_id"][live].clone())
    obs_enc, task_id = torch.cat(obs), torch.cat(tid)
    loc, scale = label_with_teacher(teacher, obs_enc, task_id, num_tasks)
    return {"observation": strip_task_encoding(obs_enc, num_tasks), "teacher_loc": loc, "teacher_scale": scale,
            "task_id": task_id}


def distill(run_dir: str | Path, out: str = "student", epochs: int = 60, batch_size: int = 512, lr: float = 1e-3,
            patience: int = 8, val_fraction: float = 0.1, seed: int = 0, dagger_rounds: int = 0,
            dagger_episodes: int = 25, network: dict | None = None, teacher: str = "best",
            max_samples: int | None = None) -> dict:
    """Run the distillation stage; returns the summary written to ``<out>/distill.json``.

    ``teacher`` names the teachers' actor: ``best``, ``final``, ``step:N`` or ``kept:MODE``, the step
    ``eval.select=MODE`` would have kept (:func:`fitrl.training.kept.resolve_which`; the summary's
    ``teacher`` is the weights it read, ``teacher_asked`` what was given).

    The teacher run folder is held (:mod:`fitrl.common.lock`) from the first write to the end: a
    second distillation, or a training still writing the teachers, is refused naming its PID."""
    with ExitStack() as lock:
        return _distill(lock, Path(run_dir), out, epochs, batch_size, lr, patience, val_fraction, seed,
                        dagger_rounds, dagger_episodes, network, teacher, max_samples)


def _distill(lock: ExitStack, run_dir: Path, out: str, epochs: int, batch_size: int, lr: float, patience: int,
             val_fraction: float, seed: int, dagger_rounds: int, dagger_episodes: int, network: dict | None,
             teacher: str, max_samples: int | None) -> dict:
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run folder {run_dir} does not exist")
    check_free(run_dir)
    out_dir = student_dir(run_dir, out)
    asked, teacher = teacher, resolve_which(run_dir, teacher)  # kept:MODE -> the weights of that key's step
    teacher_actor, meta = load_actor(run_dir, teacher)
    _check_teacher(run_dir, meta)
    lock.enter_context(hold(run_dir))  # read-only checks passed: from here on this process writes
    student_dir(run_dir, out)  # again, under the lock
    torch.manual_seed(seed)
    t0 = time.time()
    buffers = load_task_buffers(run_dir / meta["buffers"], storage="lazy")
    num_tasks = int(meta["num_tasks"])
    data = dataset_from_buffers(buffers, teacher_actor, num_tasks)
    if max_samples is not None and data["observation"].shape[0] > max_samples:
        keep = torch.randperm(data["observation"].shape[0], generator=torch.Generator().manual_seed(seed))[:max_samples]
        data = {k: v[keep] for k, v in data.items()}
    m, d_enc = meta["obs_shape"]
    student_net = dict(STUDENT_NETWORK if network is None else network)
    student = make_actor((m, d_enc - num_tasks), int(meta["action_dim"]), **network_kwargs(student_net))
    out_dir.mkdir(parents=True, exist_ok=True)
    logger = RunLogger(out_dir / "logs", "distill", wandb_dir=out_dir, config={"teacher": str(run_dir), **student_net})
    epoch_offset = [0]

    def log(epoch: int, metrics: dict) -> None:
        logger.log({f"distill/{k}": v for k, v in metrics.items() if isinstance(v, (int, float))},
                   epoch_offset[0] + epoch)

    histories = []
    hist = train_student(student, data["observation"], data["teacher_loc"], data["teacher_scale"], epochs=epochs,
                         batch_size=batch_size, lr=lr, val_fraction=val_fraction, patience=patience, seed=seed,
                         task_id=data["task_id"], logger_fn=log)
    histories.append(hist)
    for r in range(dagger_rounds):
        extra = dagger_states(student, teacher_actor, meta, dagger_episodes, seed + 100 + r)
        data = {k: torch.cat([data[k], extra[k]]) for k in data}
        epoch_offset[0] += len(hist["epoch"])
        hist = train_student(student, data["observation"], data["teacher_loc"], data["teacher_scale"],
                             epochs=epochs, batch_size=batch_size, lr=lr, val_fraction=val_fraction,
                             patience=patience, seed=seed + r + 1, task_id=data["task_id"], logger_fn=log)
        histories.append(hist)
    logger.close()
    student_meta = {
        **{k: v for k, v in meta.items() if k not in ("weights", "buffers")},
        "algo": "distilled", "method": "fvfc-mtrl-pd", "obs_shape": [m, d_enc - num_tasks], "task_encoding": False,
        "network": {k: list(v) if isinstance(v, tuple) else v for k, v in student_net.items()},
        "teacher_run": str(run_dir), "teacher_weights": teacher, "fitrl_version": fitrl.__version__,
        **({"teacher_asked": asked} if asked != teacher else {}),  # kept:MODE, as given
    }
    save_actor(out_dir, student, student_meta, "final", samples=int(data["observation"].shape[0]))
    save_actor(out_dir, student, student_meta, "best", samples=int(data["observation"].shape[0]))
    summary = {
        "samples": int(data["observation"].shape[0]), "dagger_rounds": dagger_rounds,
        "best_val_kl": [float(h["best_val_kl"]) for h in histories],
        "val_mse_loc": [float(h["val_mse_loc"][h["best_epoch"]]) for h in histories],
        "val_mse_scale": [float(h["val_mse_scale"][h["best_epoch"]]) for h in histories],
        "seconds": round(time.time() - t0, 1), "student_dir": str(out_dir), "teacher": teacher,
        **({"teacher_asked": asked} if asked != teacher else {}),
        "histories": histories,
    }
    write_json_atomic(out_dir / "distill.json", json.loads(json.dumps(summary, default=float)))
    return summary
