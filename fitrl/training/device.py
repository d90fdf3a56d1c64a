"""The learner on its device (config key ``device``), collection and evaluation on the CPU.

As TorchRL's SAC recipe does, the networks, the loss, the optimisers and each sampled mini-batch live on
the learner's device (:func:`fitrl.training.config.learner_device`: ``cpu``, ``cuda``, or ``auto`` = cuda
where available); the env, the collector and the replay buffers stay on the CPU. TorchRL's ``Collector``
would keep a CPU copy of a device policy itself (``policy_device`` + ``update_policy_weights_()``), but the
collection policy here (:class:`~fitrl.collectors.schedule.CollectionPolicy`) carries the warm-up switch
the loop flips, so it wraps a CPU actor of its own instead: :class:`CpuMirror` keeps CPU copies of the
learner's actor (and of its Polyak average) and copies the learner's weights into them after each round of
updates, before the next batch is collected or an evaluation runs. On ``cpu`` it copies nothing: the
collector and the evaluations run the learner's own modules, so a CPU run's numbers are those of a run
without the key.

Example:
    >>> import torch
    >>> learner = torch.nn.Linear(2, 1)
    >>> mirror = CpuMirror(torch.device("cpu"), always=True)   # a copy even on the CPU (as on cuda)
    >>> cpu = mirror.cpu(learner)
    >>> with torch.no_grad():
    ...     _ = learner.weight.add_(1.0)
    >>> bool(torch.equal(cpu.weight, learner.weight)), mirror.sync(), bool(torch.equal(cpu.weight, learner.weight))
    (False, None, True)
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDictBase

__all__ = ["CpuMirror", "batch_to"]


class CpuMirror:
    """CPU stand-ins for learner modules on ``device`` (the modules themselves where ``device`` is the CPU).

    Args:
        device: the learner's device.
        always: copy even on the CPU (tests: the copying path without a GPU).
    """

    def __init__(self, device: torch.device, always: bool = False) -> None:
        self.device = torch.device(device)
        self.copies = bool(always) or self.device.type != "cpu"
        self._pairs: list[tuple[torch.nn.Module, torch.nn.Module]] = []

    def cpu(self, module: torch.nn.Module) -> torch.nn.Module:
        """The CPU module that acts for ``module``: ``module`` itself, or a CPU copy that :meth:`sync` refreshes."""
        if not self.copies:
            return module
        cpu = copy.deepcopy(module).to("cpu").requires_grad_(False)
        self._pairs.append((module, cpu))
        return cpu

    def sync(self) -> None:
        """Copy the learner modules' parameters and buffers into their CPU copies."""
        with torch.no_grad():
            for src, dst in self._pairs:
                dst.load_state_dict(src.state_dict())


def batch_to(batch: TensorDictBase, device: torch.device) -> TensorDictBase:
    """A sampled mini-batch (CPU replay buffers) on the learner's ``device``; on the CPU the batch itself."""
    return batch if device.type == "cpu" else batch.to(device, non_blocking=True)
