"""Polyak (exponential moving) average of the actor's weights, for evaluation and export.

SAC's deterministic policy can swing between evaluations (measured here: T1 success up to 50 points
apart 5k steps apart) while its critic keeps learning. Averaging the actor's weights along the
trajectory (Polyak & Juditsky 1992; for deep RL, Nikishin et al. 2018, "Improving stability in deep
reinforcement learning with weight averaging") smooths that out without touching the learning itself:
the *online* actor still collects data and receives the gradients; the average only is evaluated,
kept as the best / final actor and distilled. A thin wrapper over PyTorch's
:class:`torch.optim.swa_utils.AveragedModel` with its EMA rule; after every update::

    θ̄ ← (1 - τ) θ̄ + τ θ          (horizon ≈ 1/τ updates; the first update copies θ)

Examples:
    >>> import torch
    >>> net = torch.nn.Linear(2, 1)
    >>> avg = ActorAverage(net, tau=0.5)
    >>> avg.update()                      # first update: a copy
    >>> with torch.no_grad():
    ...     _ = net.weight.add_(2.0)
    >>> avg.update()
    >>> bool(torch.allclose(avg.module.weight, net.weight - 1.0))
    True
"""

from __future__ import annotations

from typing import Any

import torch
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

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
        self._avg = AveragedModel(online, multi_avg_fn=get_ema_multi_avg_fn(1.0 - self.tau), use_buffers=False)
        self._avg.requires_grad_(False)

    @property
    def module(self) -> torch.nn.Module:
        """The averaged network (the online one's architecture and ``state_dict`` keys)."""
        return self._avg.module

    @property
    def updates(self) -> int:
        return int(self._avg.n_averaged)

    def update(self) -> None:
        """One averaging step (call after each optimiser step)."""
        self._avg.update_parameters(self.online)

    def state_dict(self) -> dict[str, Any]:
        return {"averaged": {k: v.detach().clone() for k, v in self._avg.state_dict().items()}, "tau": self.tau,
                "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._avg.load_state_dict(state["averaged"])
