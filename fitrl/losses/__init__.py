"""Losses: multi-task SAC (Eq. 19, 21) and PCGrad gradient surgery (Eq. 20)."""

from fitrl.losses.mtsac import MTSACLoss, TaskGradients
from fitrl.losses.pcgrad import pcgrad, pcgrad_backward, pcgrad_order, write_flat_grad

__all__ = ["MTSACLoss", "TaskGradients", "pcgrad", "pcgrad_backward", "pcgrad_order", "write_flat_grad"]
