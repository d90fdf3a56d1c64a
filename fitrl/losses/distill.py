"""Multi-teacher policy distillation loss (paper §3.4, Eq. 24).

    L_{π_ρ} = KL( π_φ(s̃_t) ‖ π_ρ(s_t) )                                      (Eq. 24)

The teacher π_φ is the trained multi-task actor evaluated on the task-encoded state s̃_t (labels
``teacher_loc``/``teacher_scale``, see :func:`fitrl.distillation.trainer.label_with_teacher`); the student
π_ρ sees the stripped state s_t (Eq. 23). Both are TorchRL ``TanhNormal`` policies whose modules write
``"loc"``/``"scale"``, the parameters of the *pre-tanh* diagonal Gaussian.

The KL divergence is invariant under a shared invertible map applied to both distributions
(``KL(f#P ‖ f#Q) = KL(P ‖ Q)`` for a bijection f), and a ``TanhNormal`` on [-1, 1] is the push-forward
of its Gaussian through one fixed bijection (tanh, then the affine map to the action bounds). So the
closed-form Gaussian KL below *is* the KL of the two TanhNormal action distributions, exact and with no
sampling:

    KL = Σ_a [ log(σ_s/σ_t) + (σ_t² + (μ_t − μ_s)²) / (2 σ_s²) − 1/2 ]

summed over the action dimensions, averaged over the batch. (This assumes ``TanhNormal(tanh_loc=False)``,
the TorchRL default, so that ``"loc"`` is the Gaussian mean.)

Written by hand because TorchRL has no distillation loss; it follows the ``LossModule`` contract of
``torchrl.objectives`` (``_AcceptedKeys``/``set_keys``, functional parameters, ``"loss_*"`` outputs).

Examples:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> from tensordict.nn import TensorDictModule, NormalParamExtractor
    >>> net = torch.nn.Sequential(torch.nn.Flatten(-2), torch.nn.Linear(5 * 4, 2 * 3), NormalParamExtractor())
    >>> student = TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"])
    >>> loss = DistillationLoss(student)
    >>> data = TensorDict(observation=torch.randn(8, 5, 4), teacher_loc=torch.zeros(8, 3),
    ...                   teacher_scale=torch.ones(8, 3), batch_size=[8])
    >>> out = loss(data)
    >>> out["loss_distill"].backward()
    >>> sorted(out.keys())
    ['loss_distill', 'mse_loc', 'mse_scale']
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule, dispatch
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

__all__ = ["DistillationLoss", "gaussian_kl"]


def gaussian_kl(
    teacher_loc: torch.Tensor,
    teacher_scale: torch.Tensor,
    student_loc: torch.Tensor,
    student_scale: torch.Tensor,
    *,
    min_scale: float = 1e-6,
) -> torch.Tensor:
    """``KL(N(μ_t, σ_t) ‖ N(μ_s, σ_s))`` of diagonal Gaussians, summed over the last dim: ``[*B]``.

    Scales are clamped at ``min_scale`` for numerical safety.
    """
    st = teacher_scale.clamp_min(min_scale)
    ss = student_scale.clamp_min(min_scale)
    var_ratio = (st / ss).pow(2)
    mean_term = ((teacher_loc - student_loc) / ss).pow(2)
    return (0.5 * (var_ratio + mean_term - 1.0) - torch.log(st / ss)).sum(-1)


class DistillationLoss(LossModule):
    """Eq. 24: KL(teacher ‖ student) between pre-tanh Gaussians (= KL of the TanhNormals).

    Args:
        student_network: a ``TensorDictModule`` that writes ``"loc"`` and ``"scale"`` from the
            (task-free) observation, or a ``ProbabilisticActor`` around such a module (only its
            deterministic part runs, no action is sampled).

    Keyword Args:
        reduction: ``"mean"`` (default, over the batch) | ``"sum"`` | ``"none"`` (per-sample ``[*B]``).
        min_scale: lower clamp of both scales in the KL.

    Tensor keys (``set_keys``):
        observation: the student's input (default ``"observation"``); copied onto the student's
            single in_key when they differ.
        teacher_loc / teacher_scale: the teacher's labels (defaults ``"teacher_loc"``/``"teacher_scale"``).
        loc / scale: where the student writes its Gaussian parameters (defaults ``"loc"``/``"scale"``).

    Returns a TensorDict with ``"loss_distill"`` and the detached diagnostics ``"mse_loc"``,
    ``"mse_scale"`` (mean squared error of μ and σ, the curves of the paper's Fig. 8).
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys (see the class docstring)."""

        observation: NestedKey = "observation"
        teacher_loc: NestedKey = "teacher_loc"
        teacher_scale: NestedKey = "teacher_scale"
        loc: NestedKey = "loc"
        scale: NestedKey = "scale"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys = ["loss_distill", "mse_loc", "mse_scale"]

    student_network: TensorDictModule
    student_network_params: TensorDictParams
    target_student_network_params: TensorDictParams

    def __init__(
        self,
        student_network: TensorDictModule,
        *,
        reduction: Literal["mean", "sum", "none"] = "mean",
        min_scale: float = 1e-6,
    ) -> None:
        if reduction not in ("mean", "sum", "none"):
            raise ValueError(f"reduction must be 'mean', 'sum' or 'none', got {reduction!r}.")
        super().__init__()
        self._in_keys = None
        self.convert_to_functional(student_network, "student_network")
        self.reduction = reduction
        self.min_scale = float(min_scale)

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass  # no value estimator

    def set_keys(self, **kwargs) -> None:
        super().set_keys(**kwargs)
        self._in_keys = None

    @property
    def in_keys(self) -> list[NestedKey]:
        if self._in_keys is None:
            self._in_keys = list(
                dict.fromkeys(
                    [self.tensor_keys.observation, self.tensor_keys.teacher_loc, self.tensor_keys.teacher_scale]
                )
            )
        return self._in_keys

    @in_keys.setter
    def in_keys(self, values) -> None:
        self._in_keys = values

    def _student_params(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        net = self.student_network
        net_in = list(net.in_keys)
        obs_key = self.tensor_keys.observation
        if len(net_in) == 1 and net_in[0] != obs_key:
            td.set(net_in[0], td.get(obs_key))
        with self.student_network_params.to_module(net, preserve_module_state=False):
            if isinstance(net, ProbabilisticTensorDictSequential):
                td = net.get_dist_params(td)
            else:
                td = net(td)
        loc, scale = td.get(self.tensor_keys.loc, None), td.get(self.tensor_keys.scale, None)
        if loc is None or scale is None:
            raise KeyError(
                f"the student did not write {self.tensor_keys.loc!r} and {self.tensor_keys.scale!r} "
                f"(its out_keys: {list(net.out_keys)})."
            )
        return loc, scale

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        td = tensordict.copy()
        t_loc = td.get(self.tensor_keys.teacher_loc)
        t_scale = td.get(self.tensor_keys.teacher_scale)
        s_loc, s_scale = self._student_params(td)
        if s_loc.shape != t_loc.shape or s_scale.shape != t_scale.shape:
            raise ValueError(
                f"student loc/scale {tuple(s_loc.shape)}/{tuple(s_scale.shape)} and teacher "
                f"{tuple(t_loc.shape)}/{tuple(t_scale.shape)} differ in shape."
            )
        kl = gaussian_kl(t_loc.detach(), t_scale.detach(), s_loc, s_scale, min_scale=self.min_scale)
        if self.reduction == "mean":
            loss = kl.mean()
        elif self.reduction == "sum":
            loss = kl.sum()
        else:
            loss = kl
        with torch.no_grad():
            mse_loc = (s_loc - t_loc).pow(2).mean()
            mse_scale = (s_scale - t_scale).pow(2).mean()
        return TensorDict(
            {"loss_distill": loss, "mse_loc": mse_loc.detach(), "mse_scale": mse_scale.detach()},
            batch_size=[],
        )
