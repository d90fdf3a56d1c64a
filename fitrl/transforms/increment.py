"""Pose-increment helpers shared by the controllers (FVFC, FBCC): per-step clamp and O_P → O_R transfer.

A controller computes its pose increment at O_P (the centre of the peg's inserted region, docs/method.md
§3.1); the robot moves the flange origin O_R (the cup pivot) ``l`` metres above O_P on the peg axis.

Examples:
    >>> import torch
    >>> inc = clamp_increment(torch.tensor([[3e-4, 0, 0, 0, 0, 0.1]]), 1e-4, 0.2)
    >>> [round(v, 6) for v in inc[0].tolist()]
    [0.0001, 0.0, 0.0, 0.0, 0.0, 0.003491]
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch


@functools.lru_cache(maxsize=64)
def _limits(max_translation: float, max_rotation_deg: float, device: torch.device,
            dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    lim_t, lim_r = max_translation, math.radians(max_rotation_deg)
    lim = torch.tensor([lim_t] * 3 + [lim_r] * 3, device=device, dtype=dtype)
    return lim, -lim


@functools.lru_cache(maxsize=64)
def _limits_np(max_translation: float, max_rotation_deg: float, dtype: np.dtype) -> tuple[np.ndarray, np.ndarray]:
    lim = np.array([max_translation] * 3 + [math.radians(max_rotation_deg)] * 3, dtype=dtype)
    neg = -lim
    lim.flags.writeable = neg.flags.writeable = False
    return lim, neg


def clamp_increment(inc: torch.Tensor, max_translation: float, max_rotation_deg: float) -> torch.Tensor:
    """Clamp each component of ``[..., 6]`` (m, m, m, rad, rad, rad) to ±max_translation / ±max_rotation
    (a tensor, or an ndarray with the same numbers)."""
    if isinstance(inc, np.ndarray):
        hi, lo = _limits_np(float(max_translation), float(max_rotation_deg), inc.dtype)
        return np.maximum(np.minimum(inc, hi), lo)
    hi, lo = _limits(float(max_translation), float(max_rotation_deg), inc.device, inc.dtype)
    return torch.maximum(torch.minimum(inc, hi), lo)


def increment_at_flange(inc_p: torch.Tensor, lever_pr: torch.Tensor) -> torch.Tensor:
    """Move a pose increment from O_P to O_R, ``lever_pr`` [N] metres above O_P on the peg axis:
    Δp_R = Δp_P + Δθ × (0, 0, l) = Δp_P + (l·Δβ, −l·Δα, 0) for small angles (tensors or ndarrays)."""
    out = inc_p.copy() if isinstance(inc_p, np.ndarray) else inc_p.clone()
    out[..., 0] = inc_p[..., 0] + lever_pr * inc_p[..., 4]
    out[..., 1] = inc_p[..., 1] - lever_pr * inc_p[..., 3]
    return out
