"""Task one-hot encoding of stacked observations (paper Eqs. 16–17) and its inverse (Eq. 23).

The multi-task actor and critics see the augmented state

    s̃_t = TC_j(s_t) = [s̄_{t-m+1}, c_j, s̄_{t-m+2}, c_j, …, s̄_t, c_j]        (Eq. 16)
    c_j = one_hot(j, n)                                                    (Eq. 17)

With the stacked observation stored as a ``[*B, m, D]`` tensor (newest frame last), appending
``c_j`` to *every* frame gives ``[*B, m, D + n]``; flattening the last two dimensions yields exactly
the paper's interleaved layout. Distillation removes the encoding again (Eq. 23,
``s_t = TC_j^{-1}(s̃_t)``), which is slicing off the last ``n`` entries of each frame.

TorchRL has no transform that interleaves a one-hot per frame, so both are written here as
:class:`torchrl.envs.Transform` subclasses (hand-written, docs/method.md §3.7):

* in a :class:`~torchrl.envs.TransformedEnv` they act on reset and step outputs and update the
  observation spec (so :func:`~torchrl.envs.utils.check_env_specs` passes);
* in a replay buffer, ``forward`` is applied to each sampled batch, to ``in_keys`` **and** to the
  matching ``("next", key)`` entries when present; with ``invert_on_write=True`` the inverse is applied
  on ``extend`` through ``_inv_call`` (the buffer's ``Compose`` calls a child's ``_inv_call``, never its
  ``inv``).

Examples:
    >>> import torch
    >>> obs = torch.zeros(2, 5, 3)                      # [B, m, D]
    >>> enc = encode_task(obs, torch.tensor([0, 2]), num_tasks=4)
    >>> enc.shape
    torch.Size([2, 5, 7])
    >>> enc[1, -1].tolist()
    [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    >>> torch.equal(strip_task_encoding(enc, 4), obs)
    True
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Bounded, Composite, TensorSpec, Unbounded
from torchrl.envs.transforms import Transform

from fitrl.common.validate import check_int

__all__ = [
    "TaskEncoding",
    "TaskStrip",
    "decode_task_id",
    "encode_task",
    "strip_task_encoding",
]


def _check_num_tasks(num_tasks: int) -> int:
    return check_int("num_tasks", num_tasks, lo=1)


def _check_obs(obs: torch.Tensor, name: str = "observation") -> None:
    if obs.ndim < 2:
        raise ValueError(
            f"{name} must have shape [*B, m, D] (stacked frames, newest last), got shape "
            f"{tuple(obs.shape)}."
        )


def _task_ids(task_id: torch.Tensor | int, obs: torch.Tensor, num_tasks: int) -> torch.Tensor:
    """Validates ``task_id`` against ``obs`` ([*B, m, D]) and returns an int64 tensor of shape [*B]."""
    task_id = torch.as_tensor(task_id, device=obs.device)
    if task_id.is_floating_point() or task_id.dtype in (torch.bool, torch.complex64, torch.complex128):
        raise TypeError(f"task_id must be an integer tensor, got dtype {task_id.dtype}.")
    batch_shape = obs.shape[:-2]
    if task_id.ndim == len(batch_shape) + 1 and task_id.shape[-1] == 1:
        task_id = task_id.squeeze(-1)  # accept [*B, 1]
    if task_id.shape != batch_shape:
        try:
            task_id = task_id.expand(batch_shape)
        except RuntimeError:
            raise ValueError(
                f"task_id shape {tuple(task_id.shape)} does not match the observation batch shape "
                f"{tuple(batch_shape)} (observation shape {tuple(obs.shape)}); expected [*B] or "
                f"[*B, 1]."
            ) from None
    if task_id.numel():
        lo, hi = int(task_id.min()), int(task_id.max())
        if lo < 0 or hi >= num_tasks:
            bad = task_id[(task_id < 0) | (task_id >= num_tasks)].unique().tolist()
            raise ValueError(f"task_id {bad} outside the allowed range [0, {num_tasks}).")
    return task_id.long()


def encode_task(
    obs: torch.Tensor, task_id: torch.Tensor | int, num_tasks: int, *, frame_dim: int | None = None
) -> torch.Tensor:
    """Eqs. 16–17: append the one-hot ``c_j`` of each sample's task to every frame.

    Args:
        obs: stacked observation ``[*B, m, D]``.
        task_id: integer task ids ``[*B]`` (or ``[*B, 1]``, or a scalar broadcast to the batch),
            each in ``[0, num_tasks)``.
        num_tasks: ``n``, the length of the one-hot.
        frame_dim: if given, the expected ``D``; a different last dimension raises.

    Returns:
        ``[*B, m, D + n]``: ``[s̄_{t-m+1}, c_j, …, s̄_t, c_j]`` frame by frame, same dtype as ``obs``.
    """
    _check_num_tasks(num_tasks)
    _check_obs(obs)
    if frame_dim is not None and obs.shape[-1] != frame_dim:
        raise ValueError(
            f"expected frames of size D={frame_dim}, got last dimension {obs.shape[-1]} "
            f"(observation shape {tuple(obs.shape)})."
        )
    ids = _task_ids(task_id, obs, num_tasks)
    one_hot = torch.nn.functional.one_hot(ids, num_tasks).to(obs.dtype)  # [*B, n]
    one_hot = one_hot.unsqueeze(-2).expand(*obs.shape[:-1], num_tasks)  # [*B, m, n]
    return torch.cat([obs, one_hot], dim=-1)


def _check_encoded(obs: torch.Tensor, num_tasks: int) -> None:
    _check_num_tasks(num_tasks)
    _check_obs(obs, "encoded observation")
    if obs.shape[-1] <= num_tasks:
        raise ValueError(
            f"encoded observation frames must be longer than num_tasks={num_tasks} "
            f"(D + n with D >= 1), got last dimension {obs.shape[-1]}."
        )


def _check_one_hot(code: torch.Tensor, num_tasks: int) -> None:
    ok = ((code == 0) | (code == 1)).all() and (code.sum(-1) == 1).all()
    if not bool(ok):
        raise ValueError(
            f"the last {num_tasks} entries of each frame are not a one-hot task code; is this "
            f"observation task-encoded with num_tasks={num_tasks}?"
        )


def strip_task_encoding(obs: torch.Tensor, num_tasks: int, *, validate: bool = False) -> torch.Tensor:
    """Eq. 23: ``s_t = TC_j^{-1}(s̃_t)``, removing the last ``num_tasks`` entries of every frame.

    Args:
        obs: encoded observation ``[*B, m, D + n]``.
        num_tasks: ``n``.
        validate: also check that the removed entries are a one-hot (costs one reduction).

    Returns:
        ``[*B, m, D]`` (a view of ``obs``).
    """
    _check_encoded(obs, num_tasks)
    if validate:
        _check_one_hot(obs[..., -num_tasks:], num_tasks)
    return obs[..., :-num_tasks]


def decode_task_id(obs: torch.Tensor, num_tasks: int, *, validate: bool = True) -> torch.Tensor:
    """Reads the task id ``[*B]`` back from an encoded observation ``[*B, m, D + n]``."""
    _check_encoded(obs, num_tasks)
    code = obs[..., -num_tasks:]
    if validate:
        _check_one_hot(code, num_tasks)
    return code[..., -1, :].argmax(-1)


def _encoded_spec(spec: TensorSpec, num_tasks: int, encode: bool, key: NestedKey) -> TensorSpec:
    if spec.shape is None or len(spec.shape) < 2:
        raise ValueError(f"spec of {key!r} must have shape [*B, m, D], got {spec.shape}.")
    d = spec.shape[-1]
    if not encode and d <= num_tasks:
        raise ValueError(
            f"spec of {key!r} has frames of size {d}, not longer than num_tasks={num_tasks}."
        )
    shape = torch.Size((*spec.shape[:-1], d + num_tasks if encode else d - num_tasks))
    if isinstance(spec, Bounded):
        low, high = spec.space.low, spec.space.high
        if encode:
            pad = torch.zeros(*low.shape[:-1], num_tasks, dtype=low.dtype, device=low.device)
            low, high = torch.cat([low, pad], -1), torch.cat([high, pad + 1], -1)
        else:
            low, high = low[..., :-num_tasks], high[..., :-num_tasks]
        return Bounded(low=low, high=high, shape=shape, dtype=spec.dtype, device=spec.device)
    return Unbounded(shape=shape, dtype=spec.dtype, device=spec.device)


class _TaskCodeTransform(Transform):
    """Shared machinery of :class:`TaskEncoding` and :class:`TaskStrip`."""

    _encode: bool

    def __init__(
        self,
        num_tasks: int,
        in_keys: Sequence[NestedKey] | NestedKey = "observation",
        out_keys: Sequence[NestedKey] | NestedKey | None = None,
        task_key: NestedKey = "task_id",
        *,
        invert_on_write: bool = False,
        validate: bool = False,
    ) -> None:
        self.num_tasks = _check_num_tasks(num_tasks)
        in_keys = [in_keys] if isinstance(in_keys, (str, tuple)) else list(in_keys)
        if out_keys is None:
            out_keys = list(in_keys)
        out_keys = [out_keys] if isinstance(out_keys, (str, tuple)) else list(out_keys)
        if len(out_keys) != len(in_keys):
            raise ValueError(f"in_keys {in_keys} and out_keys {out_keys} differ in length.")
        super().__init__(
            in_keys=in_keys,
            out_keys=out_keys,
            in_keys_inv=list(in_keys) if invert_on_write else [],
            out_keys_inv=list(out_keys) if invert_on_write else [],
        )
        self.task_key = task_key
        self.invert_on_write = invert_on_write
        self.validate = validate

    # --- the two directions ------------------------------------------------------------------
    def _encode_td(self, td: TensorDictBase, obs: torch.Tensor, task_root: TensorDictBase) -> torch.Tensor:
        task_id = td.get(self.task_key, None)
        if task_id is None:
            task_id = task_root.get(self.task_key, None)
        if task_id is None:
            raise KeyError(
                f"{type(self).__name__}: task key {self.task_key!r} not found; the env (or the "
                f"stored transition) must carry the task id next to the observation."
            )
        return encode_task(obs, task_id, self.num_tasks)

    def _code_or_strip(self, forward: bool, td: TensorDictBase, obs: torch.Tensor, root: TensorDictBase) -> torch.Tensor:
        if forward == self._encode:
            return self._encode_td(td, obs, root)
        return strip_task_encoding(obs, self.num_tasks, validate=self.validate)

    def _transform_keys(
        self,
        tensordict: TensorDictBase,
        src: Sequence[NestedKey],
        dst: Sequence[NestedKey],
        forward: bool,
        with_next: bool,
    ) -> TensorDictBase:
        pairs: list[tuple[TensorDictBase, NestedKey, NestedKey]] = []
        for s, d in zip(src, dst):
            pairs.append((tensordict, s, d))
        if with_next:
            nxt = tensordict.get("next", None)
            if isinstance(nxt, TensorDictBase):
                pairs += [(nxt, s, d) for s, d in zip(src, dst)]
        for i, (td, s, d) in enumerate(pairs):
            obs = td.get(s, None)
            if obs is None:
                if i < len(src) and not self.missing_tolerance:
                    raise KeyError(f"{type(self).__name__}: {s!r} not found in {tensordict}")
                continue
            td.set(d, self._code_or_strip(forward, td, obs, tensordict))
        return tensordict

    # --- env side ------------------------------------------------------------------------------
    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._transform_keys(next_tensordict, self.in_keys, self.out_keys, True, False)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    # --- replay-buffer side (sample: forward; extend: _inv_call) ------------------------------
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._transform_keys(tensordict, self.in_keys, self.out_keys, True, True)

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        if not self.invert_on_write:
            return tensordict
        nxt = tensordict.get("next", None)
        if isinstance(nxt, TensorDictBase):  # inv() clones the root only: do not write into the caller's "next"
            tensordict.set("next", nxt.clone(recurse=False))
        return self._transform_keys(tensordict, self.out_keys, self.in_keys, False, True)

    # --- specs ---------------------------------------------------------------------------------
    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        keys = observation_spec.keys(True, True)
        if self._encode and self.task_key not in keys:
            raise KeyError(
                f"TaskEncoding: task key {self.task_key!r} is not in the observation spec "
                f"(keys: {list(keys)}); the env must emit the task id."
            )
        for in_key, out_key in zip(self.in_keys, self.out_keys):
            if in_key not in keys:
                raise KeyError(f"{type(self).__name__}: {in_key!r} is not in the observation spec.")
            observation_spec[out_key] = _encoded_spec(
                observation_spec[in_key], self.num_tasks, self._encode, in_key
            )
        return observation_spec

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(num_tasks={self.num_tasks}, in_keys={self.in_keys}, "
            f"out_keys={self.out_keys}, task_key={self.task_key!r})"
        )


class TaskEncoding(_TaskCodeTransform):
    """Eqs. 16–17 as a transform: ``[*B, m, D] -> [*B, m, D + n]`` with ``c_j`` on every frame.

    Args:
        num_tasks: ``n``.
        in_key: stacked observation key (also ``("next", in_key)`` in a buffer batch).
        task_key: integer task id key, ``[*B]`` or ``[*B, 1]``; read from the same (sub-)tensordict
            as the observation, else from the root (a transition's ``"task_id"`` serves its
            ``("next", "observation")`` too).
        out_key: where to write the encoding (default: overwrite ``in_key``).
        invert_on_write: in a replay buffer, strip the encoding on ``extend`` (store ``s_t``) and
            re-encode on ``sample``; saves ``m·n`` floats per observation.

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"observation": torch.zeros(2, 3, 17), "task_id": torch.tensor([0, 2])}, [2])
        >>> out = TaskEncoding(4)(td)          # in an env: TransformedEnv(base_env, TaskEncoding(4))
        >>> out["observation"].shape, out["observation"][1, 0, -4:].tolist()
        (torch.Size([2, 3, 21]), [0.0, 0.0, 1.0, 0.0])
    """

    _encode = True

    def __init__(
        self,
        num_tasks: int,
        in_key: NestedKey = "observation",
        task_key: NestedKey = "task_id",
        out_key: NestedKey | None = None,
        *,
        invert_on_write: bool = False,
    ) -> None:
        super().__init__(
            num_tasks, in_key, out_key, task_key, invert_on_write=invert_on_write, validate=False
        )


class TaskStrip(_TaskCodeTransform):
    """Eq. 23 as a transform: ``[*B, m, D + n] -> [*B, m, D]``, dropping ``c_j`` from every frame.

    Use it on a teacher-encoded env to run the task-agnostic student, or as a buffer transform so
    that sampled batches come out stripped (``("next", in_key)`` too).

    Args:
        num_tasks: ``n``.
        in_key: encoded observation key.
        task_key: task id key, used only by the inverse (``invert_on_write=True``: encode on
            ``extend``, so raw transitions are stored encoded as in the paper).
        out_key: where to write the stripped observation (default: overwrite ``in_key``).
        validate: check that the stripped entries are a one-hot (one reduction per call).

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"observation": encode_task(torch.zeros(3, 5, 4), torch.tensor([0, 1, 2]), 3)}, [3])
        >>> TaskStrip(3)(td)["observation"].shape
        torch.Size([3, 5, 4])
    """

    _encode = False

    def __init__(
        self,
        num_tasks: int,
        in_key: NestedKey = "observation",
        task_key: NestedKey = "task_id",
        out_key: NestedKey | None = None,
        *,
        invert_on_write: bool = False,
        validate: bool = False,
    ) -> None:
        super().__init__(
            num_tasks, in_key, out_key, task_key, invert_on_write=invert_on_write, validate=validate
        )
