"""The methods of the paper's comparison (§4) as (controller, vision, policy) recipes.

Constant-gain baselines need no training: ``fvfc-cp`` (the FVFC with constant gains k̂) and ``fbcc``
(feature-based compliance control after [9], :mod:`fitrl.transforms.fbcc`, with the tuned gains of
``configs/gains/fbcc.yaml``). Learned methods load their actor from a run folder
(:mod:`fitrl.models.saved_actor`).

Tuned gains are the cell's own (:mod:`fitrl.transforms.cell_gains`): :func:`method_spec` takes the cell, and
a constant method evaluated in ``realistic-v1`` runs with the gains searched there, not the default cell's.
"""

from __future__ import annotations

from dataclasses import dataclass
import torch

from fitrl.transforms.cell_gains import DEFAULT_CELL, TUNED_BASELINES, gains_cell, gains_file, load_gains_file, tuned_gains
from fitrl.transforms.controller import FVFCController
from fitrl.transforms.fbcc import check_fbcc_gains
from fitrl.transforms.mdrl import CONTROLLER_LAWS, MDRL_CONTROLLERS, check_controller_law, check_mdrl_controller

CONSTANT_METHODS = ("fvfc-cp", "fbcc")
LEARNED_METHODS = ("mdrl", "fvfc-strl", "fvfc-mtrl", "fvfc-mtrl-pd", "dr")
METHODS = CONSTANT_METHODS + LEARNED_METHODS
__all__ = ["CONSTANT_METHODS", "LEARNED_METHODS", "METHODS", "MethodSpec", "TUNED_BASELINES", "gains_cell",
           "gains_file", "load_gains_file", "method_spec", "tuned_gains"]


@dataclass(frozen=True)
class MethodSpec:
    name: str
    controller_mode: str  # fvfc | mdrl | constant | fbcc | fbcc_rl
    k_hat: torch.Tensor  # the controller's constant gains (FBCC, MDRL on FBCC: its own vector, FBCC_GAIN_NAMES)
    task_encoding: bool = False
    learned: bool = False

    def make_controller(self, **kwargs) -> FVFCController:
        """The method's controller transform (``mode="fbcc"`` gives the FBCC transform)."""
        return FVFCController(mode=self.controller_mode, k_hat=self.k_hat, **kwargs)


def method_spec(name: str, k_hat: torch.Tensor | None = None, fbcc_gains: torch.Tensor | None = None,
                mdrl_controller: str = "fbcc", law: str = "fvfc", cell: str = DEFAULT_CELL) -> MethodSpec:
    """The recipe of method ``name`` in ``cell``: k̂ and FBCC's gains are the cell's tuned ones
    (:func:`~fitrl.transforms.cell_gains.tuned_gains`) unless ``k_hat`` / ``fbcc_gains`` are given.

    ``mdrl_controller`` (:data:`~fitrl.transforms.mdrl.MDRL_CONTROLLERS`, read for ``mdrl`` only): ``fbcc``
    (MDRL after [16]: a 9-D action on FBCC's gains around the tuned set, mode ``fbcc_rl``) or ``fvfc_kv0``
    (the FVFC with k_V = 0, mode ``mdrl``, 6-D action on k̂[:6]).

    ``law`` (:data:`~fitrl.transforms.mdrl.CONTROLLER_LAWS`, read for the other learned methods): ``fvfc``
    (the paper) or ``fbcc`` (beyond the paper: their residual drives FBCC's gains as MDRL's does, mode
    ``fbcc_rl``; ``k_hat`` is then not used).

    Examples:
        >>> method_spec("fvfc-mtrl").controller_mode
        'fvfc'
        >>> spec = method_spec("fvfc-mtrl", law="fbcc")
        >>> spec.controller_mode, spec.k_hat.shape[0], spec.task_encoding
        ('fbcc_rl', 9, True)
        >>> from fitrl.transforms.controller import K_HAT_V1
        >>> bool(torch.allclose(method_spec("fvfc-cp", cell="realistic-v1").k_hat, K_HAT_V1))
        True
    """
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; allowed: {', '.join(METHODS)}")
    check_controller_law(law, "law")

    def fbcc() -> torch.Tensor:
        return tuned_gains("fbcc", cell) if fbcc_gains is None else check_fbcc_gains(fbcc_gains)

    if law == "fbcc" and name in LEARNED_METHODS and name != "mdrl":
        return MethodSpec(name, CONTROLLER_LAWS["fbcc"], fbcc(), task_encoding=name == "fvfc-mtrl", learned=True)
    k_hat = tuned_gains("fvfc-cp", cell) if k_hat is None else torch.as_tensor(k_hat, dtype=torch.float32)
    if name == "fvfc-cp":
        return MethodSpec(name, "constant", k_hat)
    if name == "fbcc":
        return MethodSpec(name, "fbcc", fbcc())
    if name == "mdrl":
        if check_mdrl_controller(mdrl_controller) == "fbcc":
            return MethodSpec(name, MDRL_CONTROLLERS["fbcc"], fbcc(), learned=True)
        return MethodSpec(name, "mdrl", torch.cat([k_hat[:6], torch.zeros(4)]), learned=True)
    if name == "fvfc-mtrl":
        return MethodSpec(name, "fvfc", k_hat, task_encoding=True, learned=True)
    return MethodSpec(name, "fvfc", k_hat, learned=True)
