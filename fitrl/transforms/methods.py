"""The methods of the paper's comparison (§4) as (controller, vision, policy) recipes.

Constant-gain baselines need no training: ``fvfc-cp`` (the FVFC with constant gains k̂) and ``fbcc``
(feature-based compliance control after [9], :mod:`fitrl.transforms.fbcc`, with the tuned gains of
``configs/gains/fbcc.yaml``). Learned methods load their actor from a run folder
(:mod:`fitrl.models.saved_actor`).

Tuned gains: ``configs/gains/<baseline>.yaml`` (written by ``benchmarks/tools/gain_search.py --method
<baseline> --write-gains``) holds ``gains: {name: value}`` and the search budget that produced them
(``search: {evaluated_sets, trials_per_set, ...}``). Found like the training configs:
``$FITRL_CONFIG_DIR``, else the repository's ``configs/``, else the copy shipped in the wheel.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
import yaml

from fitrl.common.paths import config_dir as _config_dir

from fitrl.transforms.controller import DEFAULT_K_HAT, FVFCController
from fitrl.transforms.fbcc import FBCC_GAIN_NAMES, check_fbcc_gains
from fitrl.transforms.mdrl import CONTROLLER_LAWS, MDRL_CONTROLLERS, check_controller_law, check_mdrl_controller

CONSTANT_METHODS = ("fvfc-cp", "fbcc")
LEARNED_METHODS = ("mdrl", "fvfc-strl", "fvfc-mtrl", "fvfc-mtrl-pd", "dr")
METHODS = CONSTANT_METHODS + LEARNED_METHODS
#: Constant baselines whose gains come from a tuned gains file, and the names of those gains.
TUNED_BASELINES = {"fbcc": FBCC_GAIN_NAMES}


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


def gains_file(baseline: str) -> Path:
    """``<configs>/gains/<baseline>.yaml`` (the file need not exist)."""
    return _config_dir() / "gains" / f"{baseline}.yaml"


def load_gains_file(baseline: str) -> dict:
    """The parsed gains file of a tuned baseline; a clear error naming it when there is none."""
    if baseline not in TUNED_BASELINES:
        raise ValueError(f"baseline={baseline!r}: no tuned gains are defined for it; tuned baselines: "
                         f"{', '.join(TUNED_BASELINES)}")
    path = gains_file(baseline)
    if not path.is_file():
        raise FileNotFoundError(f"baseline={baseline!r} has no tuned gains file {path}: write it with "
                                f"python -m benchmarks.tools.gain_search --method {baseline} --write-gains")
    data = yaml.safe_load(path.read_text())
    names = TUNED_BASELINES[baseline]
    gains = data.get("gains") if isinstance(data, dict) else None
    if not isinstance(gains, dict) or sorted(gains) != sorted(names):
        raise ValueError(f"{path}: expected 'gains' with exactly {', '.join(names)}, got "
                         f"{sorted(gains) if isinstance(gains, dict) else gains!r}")
    return data


def tuned_gains(baseline: str) -> torch.Tensor:
    """The tuned constant gains of ``baseline`` from its gains file, checked against their bounds."""
    data = load_gains_file(baseline)
    g = torch.tensor([float(data["gains"][n]) for n in TUNED_BASELINES[baseline]], dtype=torch.float32)
    return check_fbcc_gains(g, f"{gains_file(baseline)} gains")


def method_spec(name: str, k_hat: torch.Tensor | None = None, fbcc_gains: torch.Tensor | None = None,
                mdrl_controller: str = "fbcc", law: str = "fvfc") -> MethodSpec:
    """The recipe of method ``name``; ``fbcc`` reads its tuned gains file unless ``fbcc_gains`` is given.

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
    """
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; allowed: {', '.join(METHODS)}")
    check_controller_law(law, "law")

    def fbcc() -> torch.Tensor:
        return tuned_gains("fbcc") if fbcc_gains is None else check_fbcc_gains(fbcc_gains)

    if law == "fbcc" and name in LEARNED_METHODS and name != "mdrl":
        return MethodSpec(name, CONTROLLER_LAWS["fbcc"], fbcc(), task_encoding=name == "fvfc-mtrl", learned=True)
    k_hat = DEFAULT_K_HAT if k_hat is None else torch.as_tensor(k_hat, dtype=torch.float32)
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
