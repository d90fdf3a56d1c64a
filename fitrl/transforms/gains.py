"""The FVFC's gain vector k_t (paper Eq. 14, Table 2): names, bounds and the action map's options.

One small module that both the FVFC (:mod:`fitrl.transforms.controller`) and MDRL's FBCC-gain controller
(:mod:`fitrl.transforms.mdrl`) read, so neither imports the other's module for its constants.

Examples:
    >>> GAIN_NAMES[2], round(float(GAIN_HIGH[2]), 9)
    ('k_Fz', 3e-05)
"""

from __future__ import annotations

import torch
from torchrl.data import Bounded, Composite, TensorSpec

GAIN_NAMES = ("k_Fx", "k_Fy", "k_Fz", "k_Mx", "k_My", "k_Mz", "k_Vx", "k_Vy", "k_Valpha", "k_Vbeta")

#: Table 2 bounds on k_t (m/N, m/N, m/N, rad/Nm ×3, 1 ×4).
GAIN_LOW = torch.tensor([-1e-5, -1e-5, 0.0, -3.5e-2, -3.5e-2, -3.5e-2, -1e-2, -1e-2, -1e-2, -1e-2])
GAIN_HIGH = torch.tensor([6e-5, 6e-5, 3e-5, 3.5e-2, 3.5e-2, 3.5e-2, 6e-2, 6e-2, 3e-2, 3e-2])

#: Eq. 14's residual share r of every trained config (``controller.residual_fraction`` of
#: configs/default.yaml, tests/test_controller.py): a ∈ [−1, 1] spans k̂ ± r · (Table 2 half-range).
DEFAULT_RESIDUAL_FRACTION = 0.4

#: Eq. 14's maps of an action a ∈ [−1, 1] to gains: ``residual`` (k̂ + a · r · half-range) | ``bounds``
ACTION_MAPS = ("residual", "bounds")


def unit_action_spec(action_spec: TensorSpec, action_dim: int) -> TensorSpec:
    """The actor's action a ∈ [−1, 1]^d (Eq. 14's input) in place of the env's pose increment spec.

    A :class:`~torchrl.data.Composite` keeps its other entries and has its ``"action"`` replaced;
    ``action_dim`` 0 (a fixed-gain controller) still declares one dummy entry, as TorchRL needs one.

    Examples:
        >>> from torchrl.data import Unbounded
        >>> unit_action_spec(Unbounded(shape=(4, 6)), 10).shape
        torch.Size([4, 10])
    """
    if isinstance(action_spec, Composite):
        action_spec = action_spec.clone()
        action_spec["action"] = unit_action_spec(action_spec["action"], action_dim)
        return action_spec
    shape = action_spec.shape[:-1] + (max(action_dim, 1),)
    return Bounded(-1.0, 1.0, shape=shape, dtype=torch.float32, device=action_spec.device)


__all__ = ["ACTION_MAPS", "DEFAULT_RESIDUAL_FRACTION", "GAIN_HIGH", "GAIN_LOW", "GAIN_NAMES", "unit_action_spec"]
