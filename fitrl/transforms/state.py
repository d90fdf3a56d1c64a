"""The policy state (Eq. 12), its 5-frame stack (Eq. 16) and task encoding (Eq. 17) from TorchRL parts.

s̄_t = [flange displacement (6), depth estimate (1), F_P, M_P (6), V_P (4), vision valid (1),
previous gains k_{t−1} (10), elapsed control steps (1)], each normalised (forces by the failure
thresholds, vision by 60 px / 5°, gains and steps to [−1, 1] over Table 2's bounds and [0, T_max],
proprioception by 0.5 mm / 5 mm / 0.5°). The elapsed steps are not in the paper's state: T_max
ends an episode as a failure (docs/method.md §2.2), and a policy that cannot see the clock cannot tell a
slow insertion that will time out from one that will not (Pardo et al. 2018, *Time limits in
reinforcement learning*); leave ``("robot", "steps_f")`` out of ``entries`` for the paper's state.
Built as ``DTypeCastTransform`` (valid flag, step count → float) + ``CatTensors`` +
``ObservationNorm``; stacked once, in the env, by ``UnsqueezeTransform`` + ``CatFrames`` (newest
frame last); then
:class:`~fitrl.transforms.TaskEncoding` appends the one-hot to every frame. :class:`StateStack` is that
chain in one pass (``state_transforms(fused=True)``, the agent env's default): same keys, specs, values.

Examples:
    >>> spec = StateSpec()
    >>> spec.dim
    29
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs import CatFrames, CatTensors, DTypeCastTransform, ObservationNorm, Transform, UnsqueezeTransform

from fitrl.common.validate import check_int
from fitrl.transforms.controller import GAIN_HIGH, GAIN_LOW
from fitrl.transforms.task_encoding import TaskEncoding, encode_task

STATE_KEY = "state"
OBS_KEY = "observation"


@dataclass(frozen=True)
class StateSpec:
    """Which entries form s̄_t and how each is normalised: x_norm = (x − loc) / scale."""

    force_limit: tuple[float, ...] = (2.0, 2.0, 5.0, 0.2, 0.2, 0.2)
    vision_limit: tuple[float, ...] = (60.0, 60.0, 5.0, 5.0)
    lateral_scale: float = 0.5e-3
    depth_scale: float = 5e-3
    angle_scale_deg: float = 0.5
    max_steps: int = 150  # T_max, the scale of the elapsed-steps entry
    entries: tuple = field(default=(
        ("robot", "flange_disp"), ("robot", "depth_est"), ("force", "wrench_p"), ("vision", "features"),
        ("vision", "valid_f"), ("controller", "gains"), ("robot", "steps_f"),
    ))

    def loc_scale(self) -> tuple[torch.Tensor, torch.Tensor]:
        a = math.radians(self.angle_scale_deg)
        parts = {
            ("robot", "flange_disp"): (torch.zeros(6), torch.tensor([self.lateral_scale] * 2 + [self.depth_scale] + [a] * 3)),
            ("robot", "depth_est"): (torch.zeros(1), torch.tensor([self.depth_scale])),
            ("force", "wrench_p"): (torch.zeros(6), torch.tensor(self.force_limit)),
            ("vision", "features"): (torch.zeros(4), torch.tensor(self.vision_limit)),
            ("vision", "valid_f"): (torch.zeros(1), torch.ones(1)),
            ("controller", "gains"): ((GAIN_HIGH + GAIN_LOW) / 2, (GAIN_HIGH - GAIN_LOW) / 2),
            ("robot", "steps_f"): (torch.full((1,), self.max_steps / 2), torch.full((1,), self.max_steps / 2)),
        }
        unknown = [e for e in self.entries if e not in parts]
        if unknown:
            raise ValueError(f"unknown state entries {unknown}; allowed: {list(parts)}")
        locs, scales = zip(*(parts[e] for e in self.entries))
        return torch.cat(locs).float(), torch.cat(scales).float()

    @property
    def dim(self) -> int:
        return int(self.loc_scale()[0].numel())


def state_transforms(spec: StateSpec | None = None, frames: int = 5, num_tasks: int | None = None,
                     valid_key=("vision", "valid"), steps_key="step_count", fused: bool = False) -> list[Transform]:
    """Transforms that build ``"observation"`` = [m, D (+ n)] from the raw/derived keys.

    ``num_tasks=None`` leaves out the task encoding (single-task SAC, the distilled student).
    ``fused=True``: one :class:`StateStack` instead of the TorchRL chain (same keys, specs and values).
    """
    check_int("frames", frames, lo=1)
    spec = spec or StateSpec()
    if fused:
        return [StateStack(spec, frames, num_tasks, valid_key=valid_key, steps_key=steps_key)]
    loc, scale = spec.loc_scale()
    ts: list[Transform] = []
    if ("vision", "valid_f") in spec.entries:
        ts.append(DTypeCastTransform(torch.bool, torch.float32, in_keys=[valid_key], out_keys=[("vision", "valid_f")]))
    if ("robot", "steps_f") in spec.entries:
        ts.append(DTypeCastTransform(torch.int64, torch.float32, in_keys=[steps_key], out_keys=[("robot", "steps_f")]))
    ts += [
        CatTensors(in_keys=list(spec.entries), out_key=STATE_KEY, del_keys=False, sort=False),
        ObservationNorm(loc=loc, scale=scale, in_keys=[STATE_KEY], standard_normal=True),
        UnsqueezeTransform(-2, in_keys=[STATE_KEY], out_keys=[OBS_KEY]),
        CatFrames(N=frames, dim=-2, in_keys=[OBS_KEY], out_keys=[OBS_KEY]),
    ]
    if num_tasks is not None:
        ts.append(TaskEncoding(num_tasks, in_key=OBS_KEY))
    return ts


class StateStack(Transform):
    """The chain of :func:`state_transforms` in one pass (Eqs. 12, 16, 17): valid/step casts, s̄_t,
    its normalisation, the ``frames``-long stack (newest last, a reset fills it with its first frame)
    and the task one-hot on every frame.

    Same output keys, specs and values as ``DTypeCastTransform``s + ``CatTensors`` + ``ObservationNorm``
    + ``UnsqueezeTransform`` + ``CatFrames`` + :class:`~fitrl.transforms.TaskEncoding` (the same torch
    ops, float32; tests/test_agent_env_fast.py), without their per-key TensorDict traffic. The specs
    come from that chain itself.
    """

    def __init__(self, spec: StateSpec | None = None, frames: int = 5, num_tasks: int | None = None,
                 valid_key=("vision", "valid"), steps_key="step_count", task_key="task_id") -> None:
        check_int("frames", frames, lo=1)
        self.spec = spec or StateSpec()
        chain = state_transforms(self.spec, frames, num_tasks, valid_key=valid_key, steps_key=steps_key)
        out_keys = [k for t in chain for k in t.out_keys]
        super().__init__(in_keys=[], out_keys=list(dict.fromkeys(out_keys)))
        norm = next(t for t in chain if isinstance(t, ObservationNorm))
        self.register_buffer("loc", norm.loc.detach().clone())  # the chain's own (clamped) loc/scale
        self.register_buffer("scale", norm.scale.detach().clone())
        self.frames, self.num_tasks = frames, num_tasks
        self.valid_key, self.steps_key, self.task_key = valid_key, steps_key, task_key
        self._chain = tuple(chain)  # for transform_observation_spec only (a tuple: not a submodule)
        self._buffer: torch.Tensor | None = None  # [*B, frames, D], replaced (never written) each step
        self._eye = None if num_tasks is None else torch.eye(num_tasks)  # one-hot codes (float32)

    def _state(self, td: TensorDictBase) -> torch.Tensor:
        derived = {}
        if ("vision", "valid_f") in self.spec.entries:
            derived[("vision", "valid_f")] = td.get(self.valid_key).to(torch.float32)
        if ("robot", "steps_f") in self.spec.entries:
            derived[("robot", "steps_f")] = td.get(self.steps_key).to(torch.float32)
        for k, v in derived.items():
            td.set(k, v)
        parts = [derived[k] if k in derived else td.get(k) for k in self.spec.entries]
        state = (torch.cat(parts, dim=-1) - self.loc) / self.scale
        td.set(STATE_KEY, state)
        return state.unsqueeze(-2)

    def _encode(self, td: TensorDictBase, stack: torch.Tensor) -> TensorDictBase:
        if self.num_tasks is None:
            td.set(OBS_KEY, stack.clone())  # the buffer stays private
            return td
        task_id = td.get(self.task_key, None)
        if (task_id is None or task_id.dtype != torch.int64 or task_id.shape != stack.shape[:-2]
                or stack.dtype != self._eye.dtype or task_id.device.type != "cpu"):
            td.set(OBS_KEY, encode_task(stack, task_id, self.num_tasks))  # its checks and messages
            return td
        ids = task_id.numpy()
        if ids.size and not (0 <= ids.min() and ids.max() < self.num_tasks):
            encode_task(stack, task_id, self.num_tasks)  # raises, naming the bad ids
        # = encode_task: the one-hot rows of an identity matrix on every frame
        code = self._eye[task_id].unsqueeze(-2).expand(*stack.shape[:-1], self.num_tasks)
        td.set(OBS_KEY, torch.cat([stack, code], dim=-1))
        return td

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        frame = self._state(next_tensordict)
        buf = self._buffer
        if buf is None or buf.shape[:-2] != frame.shape[:-2] or buf.shape[-1] != frame.shape[-1]:
            buf = torch.zeros(*frame.shape[:-2], self.frames, frame.shape[-1], dtype=frame.dtype)  # CatFrames' pad
        buf = torch.cat([buf[..., 1:, :], frame], dim=-2)
        object.__setattr__(self, "_buffer", buf)  # a plain attribute (skips nn.Module's __setattr__)
        return self._encode(next_tensordict, buf)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        frame = self._state(tensordict_reset)
        fresh = frame.expand(*frame.shape[:-2], self.frames, frame.shape[-1])
        mask = None if tensordict is None else tensordict.get("_reset", None)
        buf = self._buffer
        if mask is None or buf is None or buf.shape != fresh.shape:
            self._buffer = fresh.clone()
        else:
            mask = mask.reshape(*fresh.shape[:-2], 1, 1)
            self._buffer = torch.where(mask, fresh, buf)
        return self._encode(tensordict_reset, self._buffer)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        for t in self._chain:
            observation_spec = t.transform_observation_spec(observation_spec)
        return observation_spec
