"""Force at the insertion point as a transform (paper Eqs. 4–5, reconstructed in docs/method.md §3.2).

Per step: mean-filter the raw F/T reading over the last ``window`` control steps, remove the tool's
weight (Eq. 4: F'_S), and transport the wrench from O_S to O_P, the centre of the peg's inserted
region (Eq. 5): F_P = F'_S, M_P = M'_S − r_SP × F'_S with r_SP = (0, 0, −L), L = sensor lever −
depth/2. Writes ``("force", "wrench_s")`` (F'_S, filtered), ``("force", "wrench_p")`` ([F_P, M_P], the
signal the controller and the state read) and ``("force", "wrench_p_raw")``: the same Eqs. 4–5 on the
newest reading alone (no mean filter), for the raw force metrics of :mod:`fitrl.episodes.rollout`.

The window: ``window`` = 3 control steps (15 ms at 200 Hz) by default. The paper names mean filtering
without its length; a short window keeps the controller's delay at one step (the mean lags by
(window − 1)/2 steps) while it divides white sensor noise by √window.

Examples:
    >>> from fitrl.envs import PegInHoleEnv, FitRange, decompose_fit_range
    >>> from torchrl.envs import TransformedEnv
    >>> base = PegInHoleEnv(decompose_fit_range(FitRange()), num_envs=2, seed=0)
    >>> env = TransformedEnv(base, InsertionPointForce.from_env(base))
    >>> env.reset()["force", "wrench_p"].shape
    torch.Size([2, 6])
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from fitrl.envs.kinematics import rot_xyz
from fitrl.envs.wrench import gravity_compensate, insertion_point_lever, wrench_at_insertion_point


class InsertionPointForce(Transform):
    """Mean filter + gravity compensation + transport to O_P (Eqs. 4–5)."""

    def __init__(self, peg_mass: float, sensor_lever: float = 40e-3, peg_height: float = 5e-3, window: int = 3,
                 wrench_key=("sensor", "wrench"), out_prefix: str = "force") -> None:
        if window < 1:
            raise ValueError(f"mean-filter window must be >= 1, got {window}")
        if not peg_mass > 0:
            raise ValueError(f"peg_mass must be > 0 kg, got {peg_mass}")
        super().__init__(in_keys=[wrench_key], out_keys=[(out_prefix, "wrench_s"), (out_prefix, "wrench_p"),
                                                         (out_prefix, "wrench_p_raw")])
        self.peg_mass, self.sensor_lever, self.peg_height, self.window = peg_mass, sensor_lever, peg_height, window
        self.wrench_key, self.out_prefix = wrench_key, out_prefix
        self._history: torch.Tensor | None = None  # [N, window, 6]

    @classmethod
    def from_env(cls, env, window: int = 3) -> "InsertionPointForce":
        cfg = env.config
        return cls(float(env.sim.slot_cell[0].peg_mass), cfg.cup.sensor_lever, cfg.geometry.peg_height, window)

    def compute(self, filtered: torch.Tensor, raw: torch.Tensor, flange_pose: torch.Tensor,
                depth_est: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(F'_S filtered, [F_P, M_P] filtered, [F_P, M_P] of the raw reading), float32 ``[*B, 6]`` (Eqs. 4–5).

        ``filtered``/``raw``/``flange_pose`` ``[*B, 6]``, ``depth_est`` ``[*B, 1]``; computed in float64 in
        one numpy pass over both readings.
        """
        shape = raw.shape
        pose = flange_pose.detach().reshape(-1, 6).cpu().numpy().astype(np.float64)
        rot = rot_xyz(pose[:, 3:6])
        depth = depth_est.detach().reshape(-1).cpu().numpy().astype(np.float64)
        lever = insertion_point_lever(self.sensor_lever, depth, self.peg_height)
        both = np.stack([filtered.detach().reshape(-1, 6).cpu().numpy(), raw.detach().reshape(-1, 6).cpu().numpy()])
        w_s = gravity_compensate(both.astype(np.float64), self.peg_mass, self.sensor_lever - 0.5 * self.peg_height, rot)
        w_p = wrench_at_insertion_point(w_s, lever).astype(np.float32)
        out = (w_s[0].astype(np.float32), w_p[0], w_p[1])
        return tuple(torch.from_numpy(np.ascontiguousarray(x)).reshape(shape) for x in out)

    def _process(self, td: TensorDictBase, raw: torch.Tensor) -> TensorDictBase:
        w_s, w_p, w_raw = self.compute(self._history.mean(dim=-2), raw, td.get(("robot", "flange_pose")),
                                       td.get(("robot", "depth_est")))
        td.set((self.out_prefix, "wrench_s"), w_s)
        td.set((self.out_prefix, "wrench_p"), w_p)
        td.set((self.out_prefix, "wrench_p_raw"), w_raw)
        return td

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        raw = next_tensordict.get(self.wrench_key)
        if self._history is None or self._history.shape[0] != raw.shape[0]:
            self._history = raw.unsqueeze(-2).expand(*raw.shape[:-1], self.window, 6).clone()
        else:
            # a plain attribute (nn.Module's __setattr__ costs more than the update itself)
            object.__setattr__(self, "_history", torch.cat([self._history[..., 1:, :], raw.unsqueeze(-2)], dim=-2))
        return self._process(next_tensordict, raw)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        raw = tensordict_reset.get(self.wrench_key)
        fresh = raw.unsqueeze(-2).expand(*raw.shape[:-1], self.window, 6).clone()
        if (self._history is not None and tensordict is not None and "_reset" in tensordict.keys()
                and self._history.shape == fresh.shape):
            mask = tensordict.get("_reset").reshape(-1, 1, 1)
            self._history = torch.where(mask, fresh, self._history)
        else:
            self._history = fresh
        return self._process(tensordict_reset, raw)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        n = observation_spec.shape
        observation_spec[(self.out_prefix, "wrench_s")] = Unbounded(shape=(*n, 6), dtype=torch.float32)
        observation_spec[(self.out_prefix, "wrench_p")] = Unbounded(shape=(*n, 6), dtype=torch.float32)
        observation_spec[(self.out_prefix, "wrench_p_raw")] = Unbounded(shape=(*n, 6), dtype=torch.float32)
        return observation_spec
