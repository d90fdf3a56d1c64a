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
(memmap and RAM alike), filling takes ≈ 3 s, saving all four buffers ≈ 1 s and loading them ≈ 1.6 s
(memmap) to 1.9 s (RAM), size and CRC-32 checks included.

Pitfalls (TorchRL 0.14.1): ``len(buffers)`` is the number of *tasks*, not of transitions (use
:func:`buffer_counts`); ``TensorDictReplayBuffer`` stores an ``"index"`` entry and sampled batches
carry ``("index", "buffer_ids")``/``("index", "index")``; two memmap storages must not share a scratch
folder (files would collide), hence one sub-folder per task.

Saved folder (format 2, :func:`save_task_buffers`): **no pickle anywhere**, so resuming or distilling
a run folder never runs code from it. TorchRL's ``ReplayBuffer.dumps``/``loads`` is not used: its
``loads`` calls ``pickle.load`` on ``prefetch.pkl`` and ``torch.load`` (no ``weights_only``) on
``transform.t``. Instead::

    task_buffers.json        format, layout, counts, per task: write cursor/count and every stored
                             leaf's key, dtype, shape, byte size and CRC-32; the sampling RNG state
    task_j/leaf_<i>.bin      the raw little-endian bytes of leaf i of task j, rows in storage order

The loader opens only ``task_buffers.json`` (``json``) and the ``task_j/leaf_<i>.bin`` names it
derives itself (raw bytes → ``torch.frombuffer``); every other file in the folder is ignored. Sizes
and checksums are checked, so a truncated or damaged file is a ``ValueError`` naming it.

Examples:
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

import base64
import json
import os
import sys
import warnings
import zlib
from pathlib import Path
from typing import Any, Literal

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import (
    LazyMemmapStorage,
    LazyTensorStorage,
    ReplayBufferEnsemble,
    TensorDictReplayBuffer,
)

from fitrl.common.validate import check_int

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
_FORMAT = 2  # 1: TorchRL dumps (pickled prefetch state), refused since it could run code on load
# Every dtype a saved leaf may have, by name (the loader never resolves names any other way).
_DTYPES = {str(d).removeprefix("torch."): d for d in (
    torch.bool, torch.uint8, torch.int8, torch.int16, torch.int32, torch.int64, torch.float16,
    torch.bfloat16, torch.float32, torch.float64, torch.complex64, torch.complex128)}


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
        seed: seeds a fresh ``torch.Generator`` for sampling.
        generator: the sampling RNG itself (instead of ``seed``).
        task_key: routing key, int64 ``[*B]`` or ``[*B, 1]`` with values in ``[0, n)``.
    """
    check_int("num_tasks", num_tasks, lo=1)
    check_int("capacity_per_task", capacity_per_task, lo=1)
    check_int("batch_size_per_task", batch_size_per_task, lo=1)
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
    check_int("batch_size_per_task", batch_size_per_task, lo=1)
    if batch_size_per_task > min(caps):
        raise ValueError(f"batch_size_per_task={batch_size_per_task} exceeds a task capacity {min(caps)}.")
    with warnings.catch_warnings():  # an explicit size overrides the constructor's one, as intended
        warnings.filterwarnings("ignore", message="Got conflicting batch_sizes")
        return buffers.sample(batch_size_per_task * len(counts))


def bytes_per_transition(buffers: ReplayBufferEnsemble) -> int:
    """Bytes one stored transition takes (every stored leaf), from the first filled task buffer."""
    for rb in _members(buffers):
        if len(rb):
            row = rb.storage[0]  # public Storage indexing: storage slot 0, no sampling, no transform
            return int(sum(v.numel() * v.element_size() for v in row.values(True, True)))
    raise RuntimeError("all task buffers are empty; the layout is known after the first write.")


# ------------------------------------------------------------------------------------ save / load
def _sampling_rng_state(buffers: ReplayBufferEnsemble) -> tuple[torch.Tensor, str] | None:
    """The ensemble's sampling generator state and device (``None``: it samples from the global RNG).

    TorchRL 0.14.1 has ``ReplayBuffer.set_rng`` and the ``generator=`` argument (pytorch/rl#2379)
    but no public getter for the generator; ``state_dict()`` is the public way to read it: its
    ``"_rng"`` entry, ``(state, device)``, is what TorchRL's own ``load_state_dict`` restores. The
    dict holds references to the stored tensors, not copies, so this is cheap (< 1 ms at 4 × 100k).
    """
    rng = buffers.state_dict().get("_rng")
    if rng is None:
        return None
    state, device = rng
    return state, str(device)


def _leaf_file(j: int, i: int) -> str:
    return f"task_{j}/leaf_{i}.bin"


def _raw_bytes(t: torch.Tensor):
    """A contiguous CPU tensor's bytes as a numpy uint8 view (works for bool/bfloat16 too)."""
    return t.detach().cpu().contiguous().reshape(-1).view(torch.uint8).numpy()


def _write_leaf(file: Path, t: torch.Tensor) -> tuple[int, int]:
    raw = _raw_bytes(t)
    with open(file, "wb") as fh:
        fh.write(memoryview(raw))
    return int(raw.nbytes), zlib.crc32(memoryview(raw))


def save_task_buffers(buffers: ReplayBufferEnsemble, path: str | os.PathLike) -> Path:
    """Saves every task buffer under ``path`` as raw tensor files plus ``task_buffers.json``.

    No pickle is written (see the module doc for the layout). Each task's stored rows are saved in
    storage order with the write cursor, so a loaded buffer holds the same slots and, with the
    restored sampling RNG, draws the same mini-batches. Parent folders are created. The live memmap
    files of ``buffers`` (their scratch folders) are read, never moved; ``path`` must not be or lie
    inside one of them. Returns ``path``.
    """
    path = Path(path)
    members = _members(buffers)
    for j, rb in enumerate(members):
        scratch = getattr(rb.storage, "scratch_dir", None)  # LazyMemmapStorage's public attribute
        if scratch is not None and _overlaps(Path(scratch), path):
            raise ValueError(f"cannot save into {path}: it overlaps task {j}'s live memmap folder {scratch}.")
    path.mkdir(parents=True, exist_ok=True)
    (path / _META).unlink(missing_ok=True)  # a half-rewritten folder then reads as "not saved"
    kinds = {"memmap" if isinstance(rb.storage, LazyMemmapStorage) else "lazy" for rb in members}
    tasks = []
    for j, rb in enumerate(members):
        sampler_state = rb.sampler.state_dict()
        if sampler_state:  # RandomSampler (what make_task_buffers builds) is stateless
            raise NotImplementedError(f"task {j}: sampler {type(rb.sampler).__name__} has state; not saved.")
        writer_state = rb.writer.state_dict()
        cursor, write_count = writer_state.get("_cursor"), writer_state.get("_write_count")
        if set(writer_state) - {"_cursor", "_write_count"} or not all(
                isinstance(v, int) for v in (cursor, write_count)):
            raise NotImplementedError(f"task {j}: writer state {sorted(writer_state)} is not saved.")
        count = len(rb)
        leaves: list[dict[str, Any]] = []
        if count:
            (path / f"task_{j}").mkdir(exist_ok=True)
            rows = rb.storage[:]  # slots 0 … count-1 in storage order (public Storage indexing)
            for i, (key, value) in enumerate(rows.items(include_nested=True, leaves_only=True)):
                key = (key,) if isinstance(key, str) else tuple(key)
                if not isinstance(value, torch.Tensor) or str(value.dtype).removeprefix("torch.") not in _DTYPES:
                    raise TypeError(f"task {j}: stored entry {key} is a {type(value).__name__} "
                                    f"({getattr(value, 'dtype', '-')}); only plain tensors are saved.")
                nbytes, crc = _write_leaf(path / _leaf_file(j, i), value)
                leaves.append({"key": list(key), "dtype": str(value.dtype).removeprefix("torch."),
                               "shape": list(value.shape), "file": _leaf_file(j, i), "nbytes": nbytes,
                               "crc32": crc})
        tasks.append({"count": count, "cursor": int(cursor), "write_count": int(write_count), "leaves": leaves})
    rng = _sampling_rng_state(buffers)
    meta = {
        "format": _FORMAT,
        "byteorder": sys.byteorder,
        "num_tasks": len(members),
        "capacity_per_task": int(members[0].storage.max_size),
        "batch_size_per_task": int(members[0].batch_size),
        "storage": kinds.pop() if len(kinds) == 1 else "memmap",
        "task_key": buffers.routing_key if isinstance(buffers.routing_key, str) else list(buffers.routing_key),
        "counts": buffer_counts(buffers),
        "rng": None if rng is None else {
            "device": rng[1], "state": base64.b64encode(_raw_bytes(rng[0]).tobytes()).decode("ascii")},
        "tasks": tasks,
    }
    tmp = path / (_META + ".tmp")
    tmp.write_text(json.dumps(meta, indent=1))
    os.replace(tmp, path / _META)
    return path


def _overlaps(a: Path, b: Path) -> bool:
    """Whether folders ``a`` and ``b`` are the same or one lies inside the other."""
    a, b = a.absolute().resolve(), b.absolute().resolve()
    return a == b or a in b.parents or b in a.parents


def _bad(file: Path, what: str) -> ValueError:
    return ValueError(f"{file}: {what}; this folder was not written by fitrl's save_task_buffers (format "
                      f"{_FORMAT}) or is damaged. Resume from an intact checkpoint or start a new run.")


def _read_meta(meta_file: Path) -> dict[str, Any]:
    if meta_file.is_symlink() or not meta_file.is_file():
        raise _bad(meta_file, "not a regular file")
    try:
        meta = json.loads(meta_file.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise _bad(meta_file, f"not valid JSON ({e})") from None
    if not isinstance(meta, dict):
        raise _bad(meta_file, "not a JSON object")
    fmt = meta.get("format")
    if fmt == 1:
        raise ValueError(
            f"{meta_file}: replay buffers saved in format 1 (TorchRL ReplayBuffer.dumps, with pickled "
            f"state that could run code when loaded); this fitrl reads only format {_FORMAT} and will not "
            f"open it. Start a new run, or, only if you trust this folder, load it with the older fitrl "
            f"that wrote it and save it again with this version's save_task_buffers.")
    if fmt != _FORMAT:
        raise _bad(meta_file, f"buffer format {fmt!r}, this fitrl reads {_FORMAT}")
    if meta.get("byteorder") != sys.byteorder:
        raise _bad(meta_file, f"byte order {meta.get('byteorder')!r}, this machine is {sys.byteorder!r}")
    try:
        n = check_int("num_tasks", meta.get("num_tasks"), lo=1)
        cap = check_int("capacity_per_task", meta.get("capacity_per_task"), lo=1)
        check_int("batch_size_per_task", meta.get("batch_size_per_task"), lo=1, hi=cap)
        counts = meta.get("counts")
        if not isinstance(counts, list) or len(counts) != n:
            raise ValueError(f"counts={counts!r}: expected a list of {n} integers")
        for c in counts:
            check_int("counts[j]", c, lo=0, hi=cap)
        if meta.get("storage") not in ("memmap", "lazy"):
            raise ValueError(f"storage={meta.get('storage')!r}: expected one of memmap, lazy")
        key = meta.get("task_key")
        if not (isinstance(key, str) or (isinstance(key, list) and key and all(isinstance(k, str) for k in key))):
            raise ValueError(f"task_key={key!r}: expected a string or a list of strings")
        tasks = meta.get("tasks")
        if not isinstance(tasks, list) or len(tasks) != n or not all(isinstance(t, dict) for t in tasks):
            raise ValueError(f"tasks: expected a list of {n} objects")
        for j, t in enumerate(tasks):
            if t.get("count") != counts[j]:
                raise ValueError(f"tasks[{j}].count={t.get('count')!r}: expected {counts[j]} (counts[{j}])")
            check_int(f"tasks[{j}].cursor", t.get("cursor"), lo=0, hi=cap - 1)
            check_int(f"tasks[{j}].write_count", t.get("write_count"), lo=counts[j])
            leaves = t.get("leaves")
            if not isinstance(leaves, list) or (counts[j] > 0) != bool(leaves):
                raise ValueError(f"tasks[{j}].leaves: expected a non-empty list exactly when count > 0")
            for i, leaf in enumerate(leaves):
                _check_leaf(leaf, j, i, counts[j])
        rng = meta.get("rng")
        if rng is not None and not (isinstance(rng, dict) and isinstance(rng.get("state"), str)
                                    and isinstance(rng.get("device"), str)):
            raise ValueError(f"rng={rng!r}: expected null or {{device, state}}")
    except (ValueError, TypeError) as e:  # TypeError: e.g. a list where a name was expected
        raise _bad(meta_file, str(e)) from None
    return meta


def _check_leaf(leaf: Any, j: int, i: int, count: int) -> None:
    where = f"tasks[{j}].leaves[{i}]"
    if not isinstance(leaf, dict):
        raise ValueError(f"{where}: expected an object")  # noqa: TRY004 - reported as a damaged file
    key = leaf.get("key")
    if not (isinstance(key, list) and key and all(isinstance(k, str) and k for k in key)):
        raise ValueError(f"{where}.key={key!r}: expected a list of non-empty strings")
    if leaf.get("dtype") not in _DTYPES:
        raise ValueError(f"{where}.dtype={leaf.get('dtype')!r}: expected one of {', '.join(_DTYPES)}")
    shape = leaf.get("shape")
    if not (isinstance(shape, list) and shape and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                                                      for s in shape)) or shape[0] != count:
        raise ValueError(f"{where}.shape={shape!r}: expected non-negative integers starting with {count}")
    if leaf.get("file") != _leaf_file(j, i):
        raise ValueError(f"{where}.file={leaf.get('file')!r}: expected {_leaf_file(j, i)!r}")
    numel = 1
    for s in shape:
        numel *= s
    nbytes = numel * _DTYPES[leaf["dtype"]].itemsize
    if leaf.get("nbytes") != nbytes:
        raise ValueError(f"{where}.nbytes={leaf.get('nbytes')!r}: expected {nbytes} for shape {shape}")
    check_int(f"{where}.crc32", leaf.get("crc32"), lo=0, hi=2**32 - 1)


def _read_leaf(path: Path, leaf: dict[str, Any]) -> torch.Tensor:
    """One leaf from its raw file: only bytes are read, checked against the manifest's size and CRC."""
    file = path / leaf["file"]  # a name this module derived itself (checked in _check_leaf)
    dtype, shape, nbytes = _DTYPES[leaf["dtype"]], leaf["shape"], leaf["nbytes"]
    if file.is_symlink() or not file.is_file():
        raise _bad(file, "missing, or not a regular file")
    size = file.stat().st_size
    if size != nbytes:
        raise _bad(file, f"{size} bytes, expected {nbytes} (truncated or replaced)")
    out = torch.empty(shape, dtype=dtype)
    buf = memoryview(_raw_bytes(out))  # the bytes of ``out`` itself: read straight into the tensor
    with open(file, "rb") as fh:
        got = fh.readinto(buf) if nbytes else 0
    if got != nbytes:
        raise _bad(file, f"read {got} of {nbytes} bytes")
    if zlib.crc32(buf) != leaf["crc32"]:
        raise _bad(file, "checksum (CRC-32) mismatch: the content changed after it was saved")
    return out


def _read_task(path: Path, j: int, task: dict[str, Any]) -> TensorDict:
    td = TensorDict({}, batch_size=[task["count"]])
    seen = set()
    for leaf in task["leaves"]:
        key = tuple(leaf["key"])
        if key in seen:
            raise _bad(path / _META, f"tasks[{j}]: entry {key} listed twice")
        seen.add(key)
        value = _read_leaf(path, leaf)
        try:
            td.set(key if len(key) > 1 else key[0], value)
        except Exception as e:  # noqa: BLE001 - e.g. a key that is both a leaf and a sub-tree
            raise _bad(path / _META, f"tasks[{j}]: cannot place entry {key} ({e})") from None
    return td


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
    unless ``seed`` is given. ``scratch_dir`` must not overlap ``path`` (the loaded memmaps are
    copies; the saved run folder is never written to). Nothing in the folder is unpickled: a
    damaged, truncated or foreign file raises a ``ValueError`` naming it; a folder in the old
    format 1 is refused (see the message).
    """
    path = Path(path)
    meta_file = path / _META
    if not meta_file.exists():
        raise FileNotFoundError(f"{meta_file} not found: not a folder written by save_task_buffers.")
    meta = _read_meta(meta_file)
    if batch_size_per_task is not None:
        check_int("batch_size_per_task", batch_size_per_task, lo=1)
    if scratch_dir is not None and _overlaps(Path(scratch_dir), path):  # memmaps go to scratch_dir/task_j
        raise ValueError(f"scratch_dir={scratch_dir}: must not overlap the saved folder {path} (the loaded "
                         f"buffers are copies; the run folder is never written to).")
    key = meta["task_key"]
    bsz = batch_size_per_task or meta["batch_size_per_task"]
    buffers = make_task_buffers(
        meta["num_tasks"],
        meta["capacity_per_task"],
        bsz,
        storage=storage or meta["storage"],
        scratch_dir=scratch_dir,
        seed=seed,
        task_key=key if isinstance(key, str) else tuple(key),
    )
    for j, (rb, task) in enumerate(zip(_members(buffers), meta["tasks"])):
        if task["count"]:
            rb.extend(_read_task(path, j, task))  # slots 0 … count-1, as saved
        # the FIFO write position (and total writes) as saved, through the writer's public state API
        rb.writer.load_state_dict({"_cursor": task["cursor"], "_write_count": task["write_count"]})
    if seed is None and meta["rng"] is not None:
        try:
            state = torch.frombuffer(bytearray(base64.b64decode(meta["rng"]["state"], validate=True)),
                                     dtype=torch.uint8)
            g = torch.Generator(device=meta["rng"]["device"])
            g.set_state(state)
        except Exception as e:  # noqa: BLE001 - bad base64, unknown device, wrong state size
            raise _bad(meta_file, f"unusable sampling RNG state ({e})") from None
        buffers.set_rng(g)
    counts = buffer_counts(buffers)
    if counts != meta["counts"]:
        raise RuntimeError(f"{path}: loaded counts {counts} differ from the saved {meta['counts']}.")
    return buffers
