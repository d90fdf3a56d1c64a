"""One replay buffer per task (paper §3.3, RB_1 … RB_n), as a TorchRL ``ReplayBufferEnsemble``.

Built from TorchRL parts only: each task gets a :class:`~torchrl.data.TensorDictReplayBuffer` over a
:class:`~torchrl.data.LazyMemmapStorage` (or :class:`~torchrl.data.LazyTensorStorage`), and the
:class:`~torchrl.data.ReplayBufferEnsemble` routes writes by ``"task_id"`` (``routing_key``) and, with
``sample_from_all=True``, samples one mini-batch from every task: ``[n_tasks, batch_per_task]``.
A :class:`~torchrl.collectors.Collector` given ``replay_buffer=buffers`` fills the per-task buffers
directly. The distillation stage (§3.4) reloads the saved buffers from a run folder.

Memory per transition, measured with :func:`bytes_per_transition` for the FVFC-MTRL layout:
encoded stacked observation ``[5, 30 + 4]`` float32 stored for both ``s̃_t`` and ``s̃_{t+1}``
(680 + 680 B), action ``[10]`` float32 (40 B), ``task_id`` int64 at the root and under ``"next"``
(16 B), reward ``[1]`` float32 (4 B), done/terminated/truncated ``[1]`` bool (3 B) and the
``"index"`` int64 the buffer adds (8 B): **1,431 bytes**. 4 tasks × 100k transitions = 572 MB
(0.53 GiB, about 2.2 % of 24 GiB), so keeping every buffer, on memmap files or in RAM, is
comfortable; collector bookkeeping keys (``("collector", "traj_ids")``, step counts) add a few tens
of bytes. Measured on this 2-core CPU with 4 × 100k stored: sampling ``4 × 256`` takes ≈ 2 ms
(memmap and RAM alike), filling takes ≈ 3 s, saving or loading all four buffers ≈ 1.4 s.

Pitfalls (TorchRL 0.14.1): ``len(buffers)`` is the number of *tasks*, not of transitions (use
:func:`buffer_counts`); ``TensorDictReplayBuffer`` stores an ``"index"`` entry and sampled batches
carry ``("index", "buffer_ids")``/``("index", "index")``; ``dumps`` needs the parent folder to exist;
two memmap storages must not share a scratch folder (files would collide), hence one sub-folder
per task.

Example:
    >>> from tensordict import TensorDict
    >>> rbs = make_task_buffers(2, capacity_per_task=100, batch_size_per_task=4, storage="lazy", seed=0)
    >>> td = TensorDict({"observation": torch.randn(6, 5, 3), "task_id": torch.tensor([0, 1, 1, 0, 1, 1])}, [6])
    >>> _ = extend_by_task(rbs, td)
    >>> buffer_counts(rbs)
    [2, 4]
    >>> sample_all(rbs).shape
    torch.Size([2, 4])
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Literal

import torch
from tensordict import TensorDictBase
from torchrl.data import (
    LazyMemmapStorage,
    LazyTensorStorage,
    ReplayBufferEnsemble,
    TensorDictReplayBuffer,
)

__all__ = [
    "buffer_counts",
    "bytes_per_transition",
    "extend_by_task",
    "load_task_buffers",
    "make_task_buffers",
    "sample_all",
    "save_task_buffers",
]

StorageKind = Literal["memmap", "lazy"]
_META = "task_buffers.json"
_FORMAT = 1


def _member_storage(kind: str, capacity: int, scratch_dir: str | os.PathLike | None, j: int):
    if kind == "memmap":
        sub = None if scratch_dir is None else Path(scratch_dir) / f"task_{j}"
        return LazyMemmapStorage(capacity, scratch_dir=sub)
    if kind == "lazy":
        return LazyTensorStorage(capacity)
    raise ValueError(f"storage must be 'memmap' or 'lazy', got {kind!r}.")


def make_task_buffers(
    num_tasks: int,
    capacity_per_task: int,
    batch_size_per_task: int,
    *,
    storage: StorageKind = "memmap",
    scratch_dir: str | os.PathLike | None = None,
    seed: int | None = None,
    generator: torch.Generator | None = None,
    task_key: str = "task_id",
) -> ReplayBufferEnsemble:
    """Builds RB_1 … RB_n: a ``ReplayBufferEnsemble`` routed by ``task_key``, sampling all tasks.

    Args:
        num_tasks: ``n`` (>= 1).
        capacity_per_task: transitions each task's buffer holds (FIFO once full).
        batch_size_per_task: mini-batch per task (paper: 256); ``sample()`` returns
            ``[num_tasks, batch_size_per_task]``. Must not exceed the capacity.
        storage: ``"memmap"`` (files under ``scratch_dir/task_j``, temp files if ``None``) or
            ``"lazy"`` (RAM).
        scratch_dir: memmap folder; its ``task_j`` sub-folders must not already hold buffers.
        seed / generator: sampling RNG (``seed`` builds a fresh ``torch.Generator``).
        task_key: routing key, int64 ``[*B]`` or ``[*B, 1]`` with values in ``[0, n)``.
    """
    for name, v in (("num_tasks", num_tasks), ("capacity_per_task", capacity_per_task), ("batch_size_per_task", batch_size_per_task)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}.")
    if batch_size_per_task > capacity_per_task:
        raise ValueError(
            f"batch_size_per_task={batch_size_per_task} exceeds capacity_per_task="
            f"{capacity_per_task}: a task buffer can never hold a full mini-batch."
        )
    if seed is not None and generator is not None:
        raise ValueError("pass either seed or generator, not both.")
    if seed is not None:
        generator = torch.Generator().manual_seed(int(seed))
    members = [
        TensorDictReplayBuffer(
            storage=_member_storage(storage, capacity_per_task, scratch_dir, j),
            batch_size=batch_size_per_task,
        )
        for j in range(num_tasks)
    ]
    return ReplayBufferEnsemble(
        *members,
        routing_key=task_key,
        sample_from_all=True,
        batch_size=num_tasks * batch_size_per_task,
        generator=generator,
    )


def _members(buffers: ReplayBufferEnsemble) -> list[TensorDictReplayBuffer]:
    return [buffers[j] for j in range(len(buffers))]  # len(ensemble) == number of members


def buffer_counts(buffers: ReplayBufferEnsemble) -> list[int]:
    """N(RB_j) for every task j: the transitions currently stored (Eq. 18's counts)."""
    return [len(rb) for rb in _members(buffers)]


def extend_by_task(buffers: ReplayBufferEnsemble, td: TensorDictBase) -> TensorDictBase:
    """Writes a batch of transitions ``[*B]`` into their tasks' buffers.

    The ensemble routes by ``routing_key`` itself; this helper flattens the batch, normalises a
    ``[*B, 1]`` task id to ``[*B]`` int64 (so every stored row has the same layout) and checks the
    range with a clear message. Returns the ensemble's write metadata (``"buffer_ids"``, ``"index"``).
    """
    key = buffers.routing_key
    n = len(buffers)
    flat = td.reshape(-1)
    if key not in flat.keys(True):
        raise KeyError(f"transitions carry no {key!r} entry to route them by task.")
    tid = flat.get(key)
    if tid.ndim == 2 and tid.shape[-1] == 1:
        tid = tid.squeeze(-1)
    if tid.is_floating_point() or tid.dtype == torch.bool:
        raise TypeError(f"{key!r} must be an integer tensor, got {tid.dtype}.")
    if tid.numel() and (int(tid.min()) < 0 or int(tid.max()) >= n):
        bad = tid[(tid < 0) | (tid >= n)].unique().tolist()
        raise ValueError(f"task id(s) {bad} outside the allowed range [0, {n}).")
    flat = flat.clone(recurse=False)
    flat.set(key, tid.long())
    nxt = flat.get("next", None)
    if isinstance(nxt, TensorDictBase) and key in nxt.keys():
        ntid = nxt.get(key)
        if ntid.ndim == 2 and ntid.shape[-1] == 1:
            nxt = nxt.clone(recurse=False)
            nxt.set(key, ntid.squeeze(-1).long())
            flat.set("next", nxt)
    return buffers.extend(flat)


def sample_all(buffers: ReplayBufferEnsemble, batch_size_per_task: int | None = None) -> TensorDictBase:
    """Eq. 19's B_1 … B_n: one mini-batch from every task, a TensorDict ``[n, b]``.

    ``out.reshape(-1)`` gives one flat batch whose ``"task_id"`` says each row's task. Raises if a
    task's buffer is empty (sampling is with replacement, so a partly filled buffer is fine).
    """
    counts = buffer_counts(buffers)
    empty = [j for j, c in enumerate(counts) if c == 0]
    if empty:
        raise RuntimeError(
            f"cannot sample: task buffer(s) {empty} are empty (counts {counts}); collect at least "
            f"one transition for every task first."
        )
    if batch_size_per_task is None:
        return buffers.sample()
    caps = [rb.storage.max_size for rb in _members(buffers)]
    if batch_size_per_task > min(caps):
        raise ValueError(f"batch_size_per_task={batch_size_per_task} exceeds a task capacity {min(caps)}.")
    with warnings.catch_warnings():  # an explicit size overrides the constructor's one, as intended
        warnings.filterwarnings("ignore", message="Got conflicting batch_sizes")
        return buffers.sample(batch_size_per_task * len(counts))


def bytes_per_transition(buffers: ReplayBufferEnsemble) -> int:
    """Bytes one stored transition takes (every stored leaf), from the first filled task buffer."""
    for rb in _members(buffers):
        if len(rb):
            row = rb.storage._storage[0]
            return int(sum(v.numel() * v.element_size() for v in row.values(True, True)))
    raise RuntimeError("all task buffers are empty; the layout is known after the first write.")


def save_task_buffers(buffers: ReplayBufferEnsemble, path: str | os.PathLike) -> Path:
    """Saves every task buffer under ``path/task_j`` (TorchRL ``dumps``) plus ``task_buffers.json``.

    Parent folders are created (``dumps`` does not). Returns ``path``.
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    members = _members(buffers)
    kinds = {"memmap" if isinstance(rb.storage, LazyMemmapStorage) else "lazy" for rb in members}
    for j, rb in enumerate(members):
        if len(rb):  # an empty (never written) storage cannot be dumped; load leaves it empty
            rb.dumps(path / f"task_{j}")
    rng = buffers._rng  # the ensemble's sampling generator (shared by its members)
    if rng is not None:
        torch.save(rng.get_state(), path / "rng_state.pt")
    meta = {
        "format": _FORMAT,
        "num_tasks": len(members),
        "capacity_per_task": int(members[0].storage.max_size),
        "batch_size_per_task": int(members[0].batch_size),
        "storage": kinds.pop() if len(kinds) == 1 else "memmap",
        "task_key": buffers.routing_key if isinstance(buffers.routing_key, str) else list(buffers.routing_key),
        "counts": buffer_counts(buffers),
    }
    (path / _META).write_text(json.dumps(meta, indent=1))
    return path


def load_task_buffers(
    path: str | os.PathLike,
    *,
    storage: StorageKind | None = None,
    scratch_dir: str | os.PathLike | None = None,
    batch_size_per_task: int | None = None,
    seed: int | None = None,
) -> ReplayBufferEnsemble:
    """Rebuilds the ensemble saved by :func:`save_task_buffers` and loads its content.

    ``storage``/``batch_size_per_task`` default to the saved ones. The sampling RNG state is restored
    unless ``seed`` is given. ``scratch_dir`` must differ from ``path`` (the loaded memmaps are
    copies; the saved run folder is never written to).
    """
    path = Path(path)
    meta_file = path / _META
    if not meta_file.exists():
        raise FileNotFoundError(f"{meta_file} not found: not a folder written by save_task_buffers.")
    meta = json.loads(meta_file.read_text())
    if meta.get("format") != _FORMAT:
        raise ValueError(f"{meta_file}: buffer format {meta.get('format')!r}, this fitrl reads {_FORMAT}.")
    if scratch_dir is not None and Path(scratch_dir).absolute() == path.absolute():
        raise ValueError("scratch_dir must differ from the saved folder.")
    key = meta["task_key"]
    buffers = make_task_buffers(
        meta["num_tasks"],
        meta["capacity_per_task"],
        batch_size_per_task or meta["batch_size_per_task"],
        storage=storage or meta["storage"],
        scratch_dir=scratch_dir,
        seed=seed,
        task_key=key if isinstance(key, str) else tuple(key),
    )
    bsz = batch_size_per_task or meta["batch_size_per_task"]
    for j, rb in enumerate(_members(buffers)):
        if meta["counts"][j]:
            rb.loads(path / f"task_{j}")
        rb._batch_size = bsz  # loads() restores the saved batch size; honour an override
    if seed is None and (path / "rng_state.pt").exists():
        g = torch.Generator()
        g.set_state(torch.load(path / "rng_state.pt"))
        buffers.set_rng(g)
    counts = buffer_counts(buffers)
    if counts != meta["counts"]:
        raise RuntimeError(f"{path}: loaded counts {counts} differ from the saved {meta['counts']}.")
    return buffers
