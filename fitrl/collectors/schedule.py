"""What the collector runs: the task schedule at every reset (Eq. 18) and the warm-up policy.

:class:`TaskSchedule` is an env transform whose only job happens *before* the base env resets: for
every slot that is about to reset it asks a chooser (the :class:`~fitrl.collectors.TaskSelector`
over the buffer counts) for the next episode's task and queues it on the base env
(:meth:`fitrl.envs.PegInHoleEnv.queue_reset`). Because it lives in the env, a stock
:class:`torchrl.collectors.Collector` keeps its own reset logic (``step_and_maybe_reset``) and the
paper's one-robot schedule — one episode at a time, task picked by Eq. 18 — needs no custom rollout
loop. (TorchRL filters reset inputs out of auto-resets, so a reset-time hook is the clean place.)

:class:`CollectionPolicy` is the actor, except while ``warming_up`` (set by the training loop) where
it is the k̂ policy: ``a = clip(σ ε, −1, 1)`` with ``a = 0`` mapping to the constant FVFC-CP gains
(Eq. 14), so the buffers start with sensible episodes (docs/learning.md, two-phase warm-up), or
another warm-up behaviour (e.g. :class:`~fitrl.collectors.warmup.TwoPhaseWarmup`). It writes only ``"action"`` either way, so
the collected batches keep one layout across the switch.

Both are written by hand (TorchRL has no reset-time task scheduler; its ``init_random_frames`` draws
uniform actions from the spec, which here would be a random gain schedule).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import Transform

__all__ = ["CollectionPolicy", "TaskSchedule"]


class TaskSchedule(Transform):
    """Env transform: before each (partial) reset, pick the next task of every resetting slot.

    Args:
        choose: ``() -> task id``; called once per resetting slot, in slot order.

    Examples:
        >>> from fitrl.transforms.agent_env import make_agent_env
        >>> from fitrl.envs import FitRange, decompose_fit_range
        >>> env = make_agent_env(decompose_fit_range(FitRange()), 1, vision="ground_truth",
        ...                      extra_transforms=[TaskSchedule(lambda: 2)], seed=0)
        >>> int(env.reset()["task_id"][0])
        2
    """

    def __init__(self, choose: Callable[[], int]) -> None:
        super().__init__(in_keys=[], out_keys=[])
        self.choose = choose
        self.enabled = True

    def _reset_env_preprocess(self, tensordict: TensorDictBase | None) -> TensorDictBase | None:
        if not self.enabled:
            return tensordict
        base = self.parent.base_env
        n = base.num_envs
        if tensordict is not None and "_reset" in tensordict.keys():
            ids = np.nonzero(tensordict.get("_reset").reshape(n).cpu().numpy())[0]
        else:
            ids = np.arange(n)
        if len(ids):
            tasks = base.slot_task.copy()
            for i in ids:
                tasks[i] = int(self.choose())
            base.queue_reset(ids, task_id=tasks)
        return tensordict

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return tensordict_reset


class CollectionPolicy(TensorDictModuleBase):
    """The stochastic actor, or while :attr:`warming_up` the warm-up behaviour: ``warmup`` when given,
    else k̂ + noise (see module doc).

    Args:
        actor: e.g. :func:`fitrl.models.networks.make_actor` (sampled; the collector sets RANDOM exploration).
        action_dim: size of ``"action"``.
        noise_std: σ of the warm-up noise around ``a = 0``.
        generator: RNG of the warm-up noise.
        warming_up: start in warm-up (the loop switches it off).
        warmup: the warm-up behaviour, ``tensordict -> action`` (with an ``in_keys`` attribute); ``None``:
            the k̂ policy with ``noise_std``.
    """

    def __init__(self, actor: TensorDictModuleBase, action_dim: int, noise_std: float = 0.1,
                 generator: torch.Generator | None = None,
                 warming_up: bool = True, warmup: Callable[[TensorDictBase], torch.Tensor] | None = None) -> None:
        super().__init__()
        self.actor = actor
        self.warmup = warmup
        extra = [k for k in getattr(warmup, "in_keys", ()) if k not in list(actor.in_keys)]
        self.in_keys = list(actor.in_keys) + extra
        self.out_keys = ["action"]
        self.action_dim = action_dim
        self.noise_std = float(noise_std)
        self.generator = generator
        # a registered buffer, not a Python attribute: TorchRL's weight updates (the Ray backend's
        # ``update_policy_weights_``) carry the module's tensors only, so the flag travels with them
        self.register_buffer("_warming_up", torch.tensor(bool(warming_up)))

    @property
    def warming_up(self) -> bool:
        """Play the warm-up behaviour (set by the training loop; kept in the ``_warming_up`` buffer)."""
        return bool(self._warming_up)

    @warming_up.setter
    def warming_up(self, value: bool) -> None:
        self._warming_up.fill_(bool(value))  # in place: views of the weights (TensorDict.from_module) see it

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.warming_up and self.warmup is not None:
            action = self.warmup(tensordict)
        elif self.warming_up:
            eps = torch.randn(*tensordict.batch_size, self.action_dim, generator=self.generator)
            action = (self.noise_std * eps).clamp(-1.0, 1.0)
        else:
            action = self.actor(tensordict.select(*self.in_keys)).get("action")
        tensordict.set("action", action.detach())
        return tensordict
