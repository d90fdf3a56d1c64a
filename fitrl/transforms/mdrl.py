"""MDRL after Gai et al. [16]: SAC on the gains of FBCC's force controller (paper §4), as an action transform.

[16] (Gai, Guo, Wu, Chen, *Model-driven reinforcement learning and action dimension extension method for
efficient asymmetric assembly*, ICRA 2022) is "a model-driven RL control algorithm which combines STRL
with a well-designed force controller"; the force controller is FBCC [9] (the same authors,
:mod:`fitrl.transforms.fbcc`). Here the policy's action is the residual on FBCC's nine gains
(:data:`~fitrl.transforms.fbcc.FBCC_GAIN_NAMES`) around the tuned constant set ``k̂_FBCC``
(``configs/gains/fbcc.yaml``), with the FVFC's Eq. 14 map carried into FBCC's gain box:

* ``action_map="residual"`` — k_t = k̂_FBCC + a·r·(FBCC_HIGH − FBCC_LOW)/2, clipped into the box;
* ``action_map="bounds"`` — a = 0 ↦ k̂_FBCC, a = −1 ↦ FBCC_LOW, a = +1 ↦ FBCC_HIGH (two slopes).

The law applied with k_t is FBCC's (Eqs. F1–F6 of :mod:`fitrl.transforms.fbcc`), every step with the
gains the policy chose, so the policy learns FBCC's gains per step (including the search/insertion
phase depth d_ins). The state's k_{t−1} slot (Eq. 12, 10 entries normalised over Table 2's bounds)
records k_t by :func:`state_gains`: each FBCC gain rescaled from FBCC's box onto that slot's Table 2
box (k_F, k_M, k_C share Table 2's boxes, so they are stored as they are; d_ins goes to the k_V,α slot),
the last slot at its box's midpoint (0 after normalisation).

``mdrl.controller`` of the training config picks the law (:data:`MDRL_CONTROLLERS`): ``fbcc`` (this
module, controller mode ``fbcc_rl``, 9-D action) or ``fvfc_kv0`` (fitrl ≤ 0.3's MDRL: the FVFC with
k_V = 0, controller mode ``mdrl``, 6-D action). A run records the mode in ``actor_meta.json``, so
:func:`fitrl.episodes.controller_from_meta` rebuilds the controller the actor was trained with.

Examples:
    >>> import torch
    >>> from fitrl.transforms.fbcc import FBCC_PRIOR
    >>> k = fbcc_gains_from_action(torch.zeros(1, 9), FBCC_PRIOR)
    >>> torch.equal(k, FBCC_PRIOR.expand(1, 9))
    True
"""

from __future__ import annotations

from typing import Any, Sequence

import torch
from tensordict import TensorDictBase

from fitrl.transforms.gains import ACTION_MAPS, DEFAULT_RESIDUAL_FRACTION, GAIN_HIGH, GAIN_LOW
from fitrl.transforms.fbcc import FBCC_GAIN_NAMES, FBCC_HIGH, FBCC_LOW, FBCCController

__all__ = ["CONTROLLER_LAWS", "FBCC_RL_MODE", "FBCCGainController", "MDRL_CONTROLLERS", "check_controller_law",
           "check_mdrl_controller",
           "fbcc_gains_from_action", "mdrl_controller_of", "state_gains"]

#: Controller mode (``actor_meta.json``'s ``controller.mode``) of MDRL on FBCC's gains.
FBCC_RL_MODE = "fbcc_rl"
#: ``mdrl.controller`` → controller mode: FBCC's gains (after [16]) or the FVFC with k_V = 0.
MDRL_CONTROLLERS = {"fbcc": FBCC_RL_MODE, "fvfc_kv0": "mdrl"}
#: ``controller.law`` → controller mode of the other learned methods (MTRL, STRL, DR): the FVFC (Eqs. 7–9,
#: the paper) or, beyond the paper, the same residual on FBCC's gains (this module's controller).
CONTROLLER_LAWS = {"fvfc": "fvfc", "fbcc": FBCC_RL_MODE}


def check_controller_law(name: str, key: str = "controller.law") -> str:
    """``name`` if it is one of :data:`CONTROLLER_LAWS`, else a one-line ValueError naming ``key``."""
    if name not in CONTROLLER_LAWS:
        raise ValueError(f"{key}={name!r}: expected one of {', '.join(CONTROLLER_LAWS)}")
    return name


def check_mdrl_controller(name: str, key: str = "mdrl.controller") -> str:
    """``name`` if it is one of :data:`MDRL_CONTROLLERS`, else a one-line ValueError naming ``key``."""
    if name not in MDRL_CONTROLLERS:
        raise ValueError(f"{key}={name!r}: expected one of {', '.join(MDRL_CONTROLLERS)}")
    return name


def mdrl_controller_of(controller: dict) -> str:
    """Which :data:`MDRL_CONTROLLERS` law an MDRL run's ``actor_meta.json`` ``controller`` entry records
    (runs older than ``mdrl.controller`` name none: their mode ``mdrl`` is ``fvfc_kv0``)."""
    if "mdrl_controller" in controller:
        return check_mdrl_controller(str(controller["mdrl_controller"]), "actor_meta.json controller.mdrl_controller")
    by_mode = {mode: name for name, mode in MDRL_CONTROLLERS.items()}
    if controller.get("mode") not in by_mode:
        raise ValueError(f"actor_meta.json controller.mode={controller.get('mode')!r} is no MDRL controller; "
                         f"expected one of {', '.join(by_mode)}")
    return by_mode[controller["mode"]]


def fbcc_gains_from_action(action: torch.Tensor, k_hat: torch.Tensor, action_map: str = "residual",
                           residual_fraction: float = DEFAULT_RESIDUAL_FRACTION) -> torch.Tensor:
    """Eq. 14 in FBCC's gain box: k_t ``[N, 9]`` from the action a ∈ [−1, 1]^9 around ``k_hat`` (module doc)."""
    lo, hi = FBCC_LOW.to(action.device), FBCC_HIGH.to(action.device)
    k_hat = k_hat.to(action.device, torch.float32)
    a = action.clamp(-1.0, 1.0)
    if action_map == "bounds":
        k = torch.where(a >= 0, k_hat + a * (hi - k_hat), k_hat + a * (k_hat - lo))
    elif action_map == "residual":
        k = k_hat + a * (residual_fraction * 0.5 * (hi - lo))
    else:
        raise ValueError(f"unknown action_map {action_map!r}; allowed: {', '.join(ACTION_MAPS)}")
    return torch.minimum(torch.maximum(k, lo), hi)


def state_gains(gains: torch.Tensor) -> torch.Tensor:
    """FBCC gains ``[N, 9]`` in the state's k_{t−1} layout ``[N, 10]`` (module doc): gain i rescaled from
    [FBCC_LOW_i, FBCC_HIGH_i] onto [GAIN_LOW_i, GAIN_HIGH_i]; slot 9 at its box's midpoint."""
    lo, hi = FBCC_LOW.to(gains.device), FBCC_HIGH.to(gains.device)
    glo, ghi = GAIN_LOW.to(gains.device), GAIN_HIGH.to(gains.device)
    n = len(FBCC_GAIN_NAMES)
    same = (lo == glo[:n]) & (hi == ghi[:n])
    mapped = glo[:n] + (gains - lo) / (hi - lo) * (ghi[:n] - glo[:n])
    first = torch.where(same, gains, mapped)
    last = ((glo[n:] + ghi[n:]) / 2).expand(*gains.shape[:-1], 10 - n)
    return torch.cat([first, last], dim=-1).to(torch.float32)


class FBCCGainController(FBCCController):
    """FBCC's law (Eqs. F1–F6) with per-step gains k_t = map(a_t) around the tuned set (MDRL after [16]).

    Same keys as :class:`~fitrl.transforms.fbcc.FBCCController`; the policy's action ``[N, 9]`` is read
    from the step input and ``("controller", "gains")`` holds :func:`state_gains` of the applied k_t
    (k̂ at reset).

    Args:
        gains: k̂_FBCC ``[9]`` (:data:`~fitrl.transforms.fbcc.FBCC_GAIN_NAMES`), inside FBCC's box.
        action_map: ``residual`` | ``bounds`` (module doc).
        residual_fraction: the residual share r, in (0, 1].
        **kwargs: the other :class:`~fitrl.transforms.fbcc.FBCCController` arguments.
    """

    action_dim = len(FBCC_GAIN_NAMES)

    def __init__(self, gains: torch.Tensor | Sequence[float] | None = None, action_map: str = "residual",
                 residual_fraction: float = DEFAULT_RESIDUAL_FRACTION, **kwargs: Any) -> None:
        if action_map not in ACTION_MAPS:
            raise ValueError(f"unknown action_map {action_map!r}; allowed: {', '.join(ACTION_MAPS)}")
        if not 0 < residual_fraction <= 1:
            raise ValueError(f"residual_fraction must be in (0, 1], got {residual_fraction}")
        super().__init__(gains, **kwargs)
        self.action_map, self.residual_fraction = action_map, float(residual_fraction)

    @property
    def mode(self) -> str:
        return FBCC_RL_MODE

    def gains(self, action: torch.Tensor) -> torch.Tensor:
        """k_t ``[N, 9]`` for the policy action ``[N, 9]``."""
        return fbcc_gains_from_action(action, self.k_hat, self.action_map, self.residual_fraction)

    def _step_gains(self, tensordict: TensorDictBase) -> torch.Tensor:
        action = tensordict.get("action", None)
        if action is None:
            return self._gains(tensordict.batch_size)
        if action.shape[-1] != self.action_dim:
            raise ValueError(f"{self.mode} controller expects a {self.action_dim}-D gain action, "
                             f"got shape {tuple(action.shape)}")
        if not bool(torch.isfinite(action).all()):
            raise ValueError("policy action contains NaN/Inf")
        return self.gains(action)

    def _state_gains(self, gains: torch.Tensor) -> torch.Tensor:
        return state_gains(gains)
