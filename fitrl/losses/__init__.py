"""Losses: multi-task SAC (Eq. 19, 21) and PCGrad gradient surgery (Eq. 20)."""

from fitrl.losses.mtsac import MTSACLoss
from fitrl.losses.pcgrad import pcgrad, pcgrad_backward, pcgrad_order

__all__ = ["MTSACLoss", "pcgrad", "pcgrad_backward", "pcgrad_order"]
