"""A single-robot Gymnasium env over the same simulator (``gymnasium.make("fitrl/PegInHole-v0")``).

Observation: a flat float32 vector [F'_S (6), flange displacement (6), depth estimate (1),
V_P from ground truth (4)]; action: the flange pose increment (m, rad) within the step limits.

Example:
    >>> import gymnasium as gym, fitrl.envs  # registers the id
    >>> env = gym.make("fitrl/PegInHole-v0", fit_mm=-0.03)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (17,)
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict

from fitrl.envs.config import SimConfig
from fitrl.envs.peg_env import PegInHoleEnv
from fitrl.envs.tasks import Task
from fitrl.envs.variation import VariationConfig

OBS_KEYS = (("sensor", "wrench_comp"), ("robot", "flange_disp"), ("robot", "depth_est"), ("privileged", "vision_gt"))


class PegInHoleGymEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, fit_mm: float = -0.03, max_offset_mm: float = 0.3, max_tilt_deg: float = 0.5,
                 variation: str = "none", config: SimConfig | None = None) -> None:
        task = Task(f"f{fit_mm:+.3f}", fit_mm * 1e-3, max_offset=max_offset_mm * 1e-3, max_tilt_deg=max_tilt_deg)
        self._env = PegInHoleEnv([task], num_envs=1, config=config, variation=VariationConfig.from_name(variation))
        lim = self._env._step_limit.astype(np.float32)
        self.action_space = gym.spaces.Box(-lim, lim, dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(17,), dtype=np.float32)
        self._td: TensorDict | None = None

    def _obs(self, td: TensorDict) -> np.ndarray:
        return torch.cat([td[k][0].reshape(-1) for k in OBS_KEYS]).numpy().astype(np.float32)

    def _info(self, td: TensorDict) -> dict:
        return {
            "success": bool(td["info", "success"][0]), "failure_code": int(td["info", "failure_code"][0]),
            "physics_fault": bool(td["info", "physics_fault"][0]), "depth": float(td["privileged", "depth"][0]),
            "episode_seed": int(td["episode_seed"][0]),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.set_seed(seed)
        self._td = self._env.reset()
        return self._obs(self._td), self._info(self._td)

    def step(self, action):
        a = torch.as_tensor(np.asarray(action, dtype=np.float32).reshape(1, 6))
        self._td.set("action", a)
        nxt = self._env.step(self._td)["next"]
        self._td = nxt
        return (self._obs(nxt), float(nxt["reward"][0, 0]), bool(nxt["terminated"][0, 0]),
                bool(nxt["truncated"][0, 0]), self._info(nxt))
