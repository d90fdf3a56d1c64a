"""Multi-teacher policy distillation training (paper §3.4, Eqs. 22–24, Fig. 8), on plain tensors.

Stage III of FVFC-MTRL-PD:

1. Label (Eq. 22): every stored task-encoded state s̃_t of RB_j gets the trained multi-task actor's
   Gaussian (μ, σ) for task j, π_j(s_t) = π_φ(TC_j(s_t)) — :func:`label_with_teacher`, or
   :func:`dataset_from_buffers` straight from the per-task replay buffers.
2. Strip (Eq. 23): s_t = TC_j^{-1}(s̃_t) (:func:`fitrl.transforms.task_encoding.strip_task_encoding`).
3. Train (Eq. 24): a fresh task-free student on (s_t → μ, σ) with KL(teacher ‖ student)
   (:class:`fitrl.losses.distill.DistillationLoss`), a held-out split, early stopping on the held-out KL,
   and the held-out MSE of μ and σ logged every epoch (the paper's Fig. 8) — :func:`train_student`.
   The best weights (lowest held-out KL) are restored at the end.

No environment interaction is needed (the paper's setting); a DAgger stage can reuse
:func:`label_with_teacher` on states visited by the student.

Examples:
    >>> import torch
    >>> from tensordict.nn import NormalParamExtractor, TensorDictModule
    >>> net = torch.nn.Sequential(torch.nn.Flatten(-2), torch.nn.Linear(5 * 4, 2 * 2), NormalParamExtractor())
    >>> student = TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"])
    >>> obs = torch.randn(256, 5, 4)
    >>> hist = train_student(student, obs, obs[:, -1, :2], torch.full((256, 2), 0.5),
    ...                      epochs=3, batch_size=64, lr=1e-2, val_fraction=0.25, patience=5, seed=0)
    >>> len(hist["val_kl"]), hist["n_val"]
    (3, 64)
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDict
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from torchrl.data import ReplayBufferEnsemble

from fitrl.losses.distill import DistillationLoss, gaussian_kl
from fitrl.transforms.task_encoding import encode_task, strip_task_encoding

__all__ = ["dataset_from_buffers", "label_with_teacher", "train_student"]


def _device_of(module: torch.nn.Module) -> torch.device:
    for p in module.parameters():
        return p.device
    return torch.device("cpu")


def _gaussian_params(
    net: TensorDictModule, td: TensorDict, loc_key: str = "loc", scale_key: str = "scale"
) -> tuple[torch.Tensor, torch.Tensor]:
    td = net.get_dist_params(td) if isinstance(net, ProbabilisticTensorDictSequential) else net(td)
    return td.get(loc_key), td.get(scale_key)


@torch.no_grad()
def label_with_teacher(
    actor: TensorDictModule,
    obs_encoded: torch.Tensor,
    task_id: torch.Tensor,
    num_tasks: int,
    *,
    encoded: bool = True,
    check: bool = True,
    batch_size: int = 4096,
    obs_key: str = "observation",
    task_key: str = "task_id",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Teacher labels π_j(s_t) = π_φ(TC_j(s_t)) (Eq. 22): the Gaussian (μ, σ) under each row's task.

    Args:
        actor: the trained multi-task actor (a ``ProbabilisticActor`` or a module writing
            ``"loc"``/``"scale"`` from ``obs_key``); run without gradients, in chunks.
        obs_encoded: ``[N, m, D + n]`` task-encoded states from the buffers (or ``[N, m, D]`` raw
            states with ``encoded=False``).
        task_id: ``[N]`` (or ``[N, 1]``) the buffer each row came from, in ``[0, n)``.
        num_tasks: ``n``.
        encoded: whether ``obs_encoded`` already carries the one-hot. Either way the actor sees
            ``TC_j`` of the stripped state with ``j = task_id`` (the buffer's task is the truth).
        check: with ``encoded=True``, raise if a row's stored one-hot disagrees with ``task_id``.
        batch_size: rows per forward pass.

    Returns:
        ``(loc, scale)``, each ``[N, A]``, on the input's device, detached.
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}.")
    task_id = torch.as_tensor(task_id, device=obs_encoded.device)
    if task_id.ndim == 2 and task_id.shape[-1] == 1:
        task_id = task_id.squeeze(-1)
    raw = strip_task_encoding(obs_encoded, num_tasks) if encoded else obs_encoded
    target = encode_task(raw, task_id, num_tasks)  # validates ids and shapes
    if encoded and check and not torch.equal(target, obs_encoded):
        bad = (target != obs_encoded).flatten(1).any(-1).nonzero().flatten()[:5].tolist()
        raise ValueError(
            f"stored task encodings disagree with task_id at rows {bad}…; were these states encoded "
            f"with another task (or num_tasks={num_tasks} wrong)?"
        )
    device = _device_of(actor)
    locs, scales = [], []
    for start in range(0, target.shape[0], batch_size):
        sl = slice(start, start + batch_size)
        td = TensorDict(
            {obs_key: target[sl].to(device), task_key: task_id[sl].to(device)},
            batch_size=[target[sl].shape[0]],
        )
        loc, scale = _gaussian_params(actor, td)
        locs.append(loc.detach().to(obs_encoded.device))
        scales.append(scale.detach().to(obs_encoded.device))
    return torch.cat(locs), torch.cat(scales)


@torch.no_grad()
def dataset_from_buffers(
    buffers: ReplayBufferEnsemble,
    actor: TensorDictModule,
    num_tasks: int,
    *,
    include_next: bool = False,
    batch_size: int = 4096,
    obs_key: str = "observation",
) -> dict[str, torch.Tensor]:
    """Builds the distillation set 𝒟 = {(s_t, π_φ(s̃_t))} from the per-task replay buffers (§3.4).

    Reads every stored ``obs_key`` of each task buffer j (and ``("next", obs_key)`` with
    ``include_next``), labels it with task j's teacher and strips the encoding (Eq. 23).
    Returns ``{"observation": [N, m, D], "teacher_loc": [N, A], "teacher_scale": [N, A],
    "task_id": [N]}``.
    """
    obs, tids = [], []
    for j in range(len(buffers)):  # len(ensemble) == number of task buffers
        rb = buffers[j]
        if not len(rb):
            continue
        stored = rb[:]
        parts = [stored.get(obs_key)]
        if include_next:
            parts.append(stored.get(("next", obs_key)))
        for part in parts:
            obs.append(torch.as_tensor(part).clone())
            tids.append(torch.full((part.shape[0],), j, dtype=torch.long))
    if not obs:
        raise RuntimeError("all task buffers are empty: nothing to distill.")
    obs_enc, task_id = torch.cat(obs), torch.cat(tids)
    loc, scale = label_with_teacher(actor, obs_enc, task_id, num_tasks, batch_size=batch_size, obs_key=obs_key)
    return {
        "observation": strip_task_encoding(obs_enc, num_tasks).contiguous(),
        "teacher_loc": loc,
        "teacher_scale": scale,
        "task_id": task_id,
    }


@torch.no_grad()
def _evaluate(
    student: TensorDictModule,
    obs: torch.Tensor,
    t_loc: torch.Tensor,
    t_scale: torch.Tensor,
    batch_size: int,
    min_scale: float,
) -> dict[str, torch.Tensor]:
    device = _device_of(student)
    in_keys = list(student.in_keys)
    key = in_keys[0] if len(in_keys) == 1 else "observation"
    kls, sq_loc, sq_scale = [], [], []
    for start in range(0, obs.shape[0], batch_size):
        sl = slice(start, start + batch_size)
        td = TensorDict({key: obs[sl].to(device)}, batch_size=[obs[sl].shape[0]])
        s_loc, s_scale = _gaussian_params(student, td)
        tl, ts = t_loc[sl].to(device), t_scale[sl].to(device)
        kls.append(gaussian_kl(tl, ts, s_loc, s_scale, min_scale=min_scale).cpu())
        sq_loc.append((s_loc - tl).pow(2).cpu())
        sq_scale.append((s_scale - ts).pow(2).cpu())
    return {"kl": torch.cat(kls), "sq_loc": torch.cat(sq_loc), "sq_scale": torch.cat(sq_scale)}


def train_student(
    student: TensorDictModule,
    obs: torch.Tensor,
    teacher_loc: torch.Tensor,
    teacher_scale: torch.Tensor,
    *,
    epochs: int = 100,
    batch_size: int = 256,
    lr: float = 3e-4,
    val_fraction: float = 0.1,
    patience: int = 10,
    seed: int = 0,
    min_delta: float = 0.0,
    weight_decay: float = 0.0,
    max_grad_norm: float | None = None,
    task_id: torch.Tensor | None = None,
    min_scale: float = 1e-6,
    logger_fn: Callable[[int, dict[str, float]], Any] | None = None,
) -> dict[str, Any]:
    """Distils (s_t → μ, σ) into ``student`` with the Eq. 24 KL; early stopping; best weights restored.

    Args:
        student: module writing ``"loc"``/``"scale"`` from ``"observation"`` (or a
            ``ProbabilisticActor`` around one); trained in place with Adam.
        obs: ``[N, m, D]`` task-free states s_t (already stripped).
        teacher_loc: ``[N, A]`` teacher Gaussian mean (pre-tanh).
        teacher_scale: ``[N, A]`` teacher Gaussian standard deviation (pre-tanh).
        epochs: maximum number of passes over the training split.
        batch_size: mini-batch size.
        lr: Adam learning rate.
        weight_decay: Adam weight decay.
        val_fraction: share of rows held out (random split, seeded; at least one row each side).
            Neighbouring transitions of one episode are correlated, so the held-out KL is an
            optimistic estimate of generalisation to unseen episodes.
        patience: stop after this many epochs without a held-out KL improvement larger than
            ``min_delta``.
        seed: seeds the split and the mini-batch order (initialise the student yourself).
        max_grad_norm: optional gradient-norm clip.
        task_id: optional ``[N]`` task of each row; adds ``"val_kl_per_task"`` to the history.
        logger_fn: called as ``logger_fn(epoch, metrics)`` after each epoch, metrics being floats
            ``train_kl``, ``val_kl``, ``val_mse_loc``, ``val_mse_scale`` (e.g. forward them to a
            ``torchrl.record.loggers`` logger with ``log_scalar``).

    Returns:
        History dict: per-epoch lists ``epoch``, ``train_kl``, ``val_kl``, ``val_mse_loc``,
        ``val_mse_scale`` (and ``val_kl_per_task`` lists when ``task_id`` is given), plus
        ``best_epoch``, ``best_val_kl``, ``stopped_early``, ``n_train``, ``n_val``.
    """
    n = obs.shape[0]
    if teacher_loc.shape[0] != n or teacher_scale.shape[0] != n:
        raise ValueError(
            f"obs ({n} rows), teacher_loc ({teacher_loc.shape[0]}) and teacher_scale "
            f"({teacher_scale.shape[0]}) must have the same number of rows."
        )
    if teacher_loc.shape != teacher_scale.shape:
        raise ValueError(f"teacher_loc {tuple(teacher_loc.shape)} and teacher_scale {tuple(teacher_scale.shape)} differ.")
    if not 0.0 < val_fraction < 1.0:
        raise ValueError(f"val_fraction must lie in (0, 1), got {val_fraction}.")
    if n < 2:
        raise ValueError(f"need at least 2 rows to split into train and held-out sets, got {n}.")
    if epochs < 1 or batch_size < 1 or patience < 1:
        raise ValueError(f"epochs, batch_size and patience must be >= 1, got {epochs}, {batch_size}, {patience}.")

    gen = torch.Generator().manual_seed(int(seed))
    perm = torch.randperm(n, generator=gen)
    n_val = min(n - 1, max(1, int(round(n * val_fraction))))
    val_idx, train_idx = perm[:n_val], perm[n_val:]
    o_tr, l_tr, s_tr = obs[train_idx], teacher_loc[train_idx], teacher_scale[train_idx]
    o_va, l_va, s_va = obs[val_idx], teacher_loc[val_idx], teacher_scale[val_idx]
    tid_va = None if task_id is None else torch.as_tensor(task_id).reshape(-1)[val_idx]

    loss_fn = DistillationLoss(student, min_scale=min_scale)
    params = [p for p in loss_fn.parameters() if p.requires_grad]
    optim = torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)
    device = _device_of(student)

    history: dict[str, Any] = {
        "epoch": [], "train_kl": [], "val_kl": [], "val_mse_loc": [], "val_mse_scale": [],
        "n_train": int(train_idx.numel()), "n_val": int(n_val), "stopped_early": False,
    }
    if tid_va is not None:
        history["val_kl_per_task"] = []
    best_kl, best_epoch, best_state, bad = math.inf, -1, copy.deepcopy(student.state_dict()), 0
    was_training = student.training
    for epoch in range(epochs):
        student.train()
        order = torch.randperm(o_tr.shape[0], generator=gen)
        total, count = 0.0, 0
        for start in range(0, order.numel(), batch_size):
            idx = order[start : start + batch_size]
            batch = TensorDict(
                observation=o_tr[idx].to(device),
                teacher_loc=l_tr[idx].to(device),
                teacher_scale=s_tr[idx].to(device),
                batch_size=[idx.numel()],
            )
            loss = loss_fn(batch)["loss_distill"]
            optim.zero_grad(set_to_none=True)
            loss.backward()
            if max_grad_norm is not None:
                torch.nn.utils.clip_grad_norm_(params, max_grad_norm)
            optim.step()
            total += float(loss.detach()) * idx.numel()
            count += idx.numel()
        student.eval()
        ev = _evaluate(student, o_va, l_va, s_va, max(batch_size, 1024), min_scale)
        metrics = {
            "train_kl": total / max(count, 1),
            "val_kl": float(ev["kl"].mean()),
            "val_mse_loc": float(ev["sq_loc"].mean()),
            "val_mse_scale": float(ev["sq_scale"].mean()),
        }
        history["epoch"].append(epoch)
        for k, v in metrics.items():
            history[k].append(v)
        if tid_va is not None:
            history["val_kl_per_task"].append(
                {int(j): float(ev["kl"][tid_va == j].mean()) for j in tid_va.unique().tolist()}
            )
        if logger_fn is not None:
            logger_fn(epoch, metrics)
        if metrics["val_kl"] < best_kl - min_delta:
            best_kl, best_epoch, bad = metrics["val_kl"], epoch, 0
            best_state = copy.deepcopy(student.state_dict())
        else:
            bad += 1
            if bad >= patience:
                history["stopped_early"] = epoch < epochs - 1
                break
    student.load_state_dict(best_state)  # best held-out KL
    student.train(was_training)
    history["best_epoch"], history["best_val_kl"] = best_epoch, best_kl
    return history
