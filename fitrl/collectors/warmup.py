"""Warm-up behaviour: random two-phase k_F,z schedules (soft landing on the rim, then a stiff push).

The ``noise`` warm-up, k̂ plus small Gaussian noise (:class:`~fitrl.collectors.schedule.CollectionPolicy`),
and the actor that starts from its data never try what the rim of the interference subtasks needs:
the commanded descent Δz_ref = −50 µm per step against k_F,z·F_z settles at F_z* = 5e-5 / k_F,z, so only k_F,z ≳ 1e-5 (a_Fz ≳ +0.7 at ``residual_fraction`` 0.4) lands under the
5 N limit, while the inside of an interference fit wants k_F,z ≈ 0 (a_Fz = −1) to finish within T_max.
On the flange-height depth estimate (the robot's, in s̄_t), the rule "a_Fz = +1 until the estimate
reads 0.8 mm, −1 after" succeeds in 100 % of the episodes on all four subtasks; a switch at 0.6 or
1.0 mm in 82–100 %, at 0.2 or 1.5 mm in 28–100 % (``benchmarks/studies/oracle_schedule.py --depth observed``,
50 episodes per subtask; the estimate includes the cup's compression, so it reads ~0.6 mm while the
peg still sits on the rim).

:class:`TwoPhaseWarmup` draws, for every warm-up episode, an entry action, an inside action and a
switch depth (on the *observed* depth estimate, never the true depth) and plays
``a_Fz = entry`` until the estimate passes the switch, ``inside`` after it; every other action
component, and a_Fz on top, get the usual Gaussian noise. The buffers then start with soft-landing
episodes of many shapes, successes and failures, which off-policy SAC learns from. It is a prior on
the behaviour only: the actor, its loss and the state are unchanged.

Examples:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> w = TwoPhaseWarmup(10, entry=(1.0, 1.0), inside=(-1.0, -1.0), switch_mm=(0.8, 0.8), noise_std=0.0)
    >>> td = TensorDict({"step_count": torch.zeros(2, 1, dtype=torch.int64),
    ...                  ("robot", "depth_est"): torch.tensor([[0.1e-3], [1.0e-3]])}, [2])
    >>> w(td)[:, 2].tolist()
    [1.0, -1.0]
"""

from __future__ import annotations

from typing import Sequence

import torch
from tensordict import TensorDictBase

from fitrl.transforms.controller import GAIN_NAMES

__all__ = ["TwoPhaseWarmup", "WARMUP_POLICIES"]

#: ``collection.warmup_policy`` choices.
WARMUP_POLICIES = ("noise", "two_phase")

DEPTH_KEY = ("robot", "depth_est")
STEP_KEY = "step_count"


def _range(name: str, value: Sequence[float], lo: float, hi: float) -> tuple[float, float]:
    """``[low, high]`` with ``lo <= low <= high <= hi``, or a ValueError naming ``name`` and the value."""
    items = list(value) if hasattr(value, "__iter__") else [value]
    ok = len(items) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in items)
    if not ok or not lo <= items[0] <= items[1] <= hi:
        raise ValueError(f"{name}={items!r}: expected [low, high] with {lo} <= low <= high <= {hi}")
    return float(items[0]), float(items[1])


class TwoPhaseWarmup:
    """Per-episode random two-phase k_F,z schedule on the observed depth (see module doc).

    Args:
        action_dim: size of the action (10 for ``fvfc``, 6 for ``mdrl``; k_F,z is component 2 in both).
        entry: range of a_Fz before the switch (action units, within [−1, 1]).
        inside: range of a_Fz after the switch.
        switch_mm: range of the switch depth on ("robot", "depth_est"), in mm (≥ 0).
        noise_std: σ of the Gaussian noise on every component (as the ``noise`` warm-up).
        generator: RNG of the draws and the noise (checkpointed by the training loop).
    """

    in_keys = (STEP_KEY, DEPTH_KEY)

    def __init__(self, action_dim: int, entry: Sequence[float] = (0.5, 1.0), inside: Sequence[float] = (-1.0, -0.5),
                 switch_mm: Sequence[float] = (0.4, 1.2), noise_std: float = 0.1,
                 generator: torch.Generator | None = None) -> None:
        self.k_fz = GAIN_NAMES.index("k_Fz")
        if action_dim <= self.k_fz:
            raise ValueError(f"two_phase warm-up needs the k_Fz action component: action_dim={action_dim} "
                             f"must be > {self.k_fz}")
        if noise_std < 0:
            raise ValueError(f"noise_std={noise_std}: expected >= 0")
        self.action_dim = int(action_dim)
        self.entry = _range("entry", entry, -1.0, 1.0)
        self.inside = _range("inside", inside, -1.0, 1.0)
        self.switch_m = tuple(x * 1e-3 for x in _range("switch_mm", switch_mm, 0.0, float("inf")))
        self.noise_std = float(noise_std)
        self.generator = generator
        self._params: torch.Tensor | None = None  # [N, 3]: entry, inside, switch (m)

    def _draw(self, n: int) -> torch.Tensor:
        u = torch.rand(n, 3, generator=self.generator)
        lo = torch.tensor([self.entry[0], self.inside[0], self.switch_m[0]])
        hi = torch.tensor([self.entry[1], self.inside[1], self.switch_m[1]])
        return lo + u * (hi - lo)

    def __call__(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The warm-up action ``[*batch, action_dim]`` for the current observations."""
        shape = tensordict.batch_size
        depth = tensordict.get(DEPTH_KEY).reshape(-1)
        new = tensordict.get(STEP_KEY).reshape(-1) == 0
        n = depth.shape[0]
        if self._params is None or self._params.shape[0] != n:
            self._params = self._draw(n)
        elif bool(new.any()):
            self._params[new] = self._draw(int(new.sum()))
        p = self._params
        a_fz = torch.where(depth < p[:, 2], p[:, 0], p[:, 1])
        eps = torch.randn(n, self.action_dim, generator=self.generator)
        action = self.noise_std * eps
        action[:, self.k_fz] += a_fz
        return action.clamp(-1.0, 1.0).reshape(*shape, self.action_dim)
