"""Polyak (exponential moving) average of the actor's weights, for evaluation and export.

SAC's deterministic policy can swing between evaluations (measured here: T1 success up to 50 points
apart 5k steps apart) while its critic keeps learning. Averaging the actor's weights along the
trajectory (Polyak & Juditsky 1992; for deep RL, Nikishin et al. 2018, "Improving stability in deep
reinforcement learning with weight averaging") smooths that out without touching the learning itself:
the *online* actor still collects data and receives the gradients; the average only is evaluated,
kept as the best / final actor and distilled. After every update::

    θ̄ ← (1 - τ) θ̄ + τ θ          (horizon ≈ 1/τ updates)

Example:
    >>> import torch
    >>> net = torch.nn.Linear(2, 1)
    >>> avg = ActorAverage(net, tau=0.5)
    >>> with torch.no_grad():
    ...     _ = net.weight.add_(2.0)
    >>> avg.update()
    >>> bool(torch.allclose(avg.module.weight, net.weight - 1.0))
    True
"""

from __future__ import annotations

import copy
from typing import Any

import torch

__all__ = ["ActorAverage"]


class ActorAverage:
    """An averaged copy ``module`` of ``online`` (same architecture; no gradients).

    Args:
        online: the trained network (its parameters are read, never written).
        tau: averaging rate per :meth:`update`, in ``(0, 1]`` (1 = a plain copy).
    """

    def __init__(self, online: torch.nn.Module, tau: float) -> None:
        if not 0.0 < float(tau) <= 1.0:
            raise ValueError(f"tau={tau!r}: expected a float in (0, 1]")
        self.tau = float(tau)
        self.online = online
        self.module = copy.deepcopy(online)
        self.module.requires_grad_(False)
        self._src = [p for p in online.parameters()]
        self._dst = [p for p in self.module.parameters()]
        self.updates = 0

    @torch.no_grad()
    def update(self) -> None:
        """One averaging step (call after each optimiser step)."""
        torch._foreach_lerp_(self._dst, self._src, self.tau)
        self.updates += 1

    def state_dict(self) -> dict[str, Any]:
        return {"module": {k: v.detach().clone() for k, v in self.module.state_dict().items()},
                "tau": self.tau, "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.module.load_state_dict(state["module"])
        self.updates = int(state["updates"])
