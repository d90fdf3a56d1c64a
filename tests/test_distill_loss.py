"""Distillation loss (Eq. 24): KL(teacher ‖ student) of the pre-tanh Gaussians."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch.distributions import Normal, kl_divergence
from torchrl.data import Bounded
from torchrl.modules import ProbabilisticActor, TanhNormal

from fitrl.losses.distill import DistillationLoss, gaussian_kl

M, D, A = 5, 4, 3


def _student() -> TensorDictModule:
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Flatten(-2), torch.nn.Linear(M * D, 2 * A), NormalParamExtractor())
    return TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"])


def _data(b: int = 16) -> TensorDict:
    return TensorDict(
        observation=torch.randn(b, M, D),
        teacher_loc=torch.randn(b, A),
        teacher_scale=torch.rand(b, A) + 0.1,
        batch_size=[b],
    )


def test_matches_torch_kl() -> None:
    student = _student()
    loss = DistillationLoss(student)
    data = _data()
    out = loss(data)
    with torch.no_grad():
        s = student(data.clone())
    ref = kl_divergence(Normal(data["teacher_loc"], data["teacher_scale"]), Normal(s["loc"], s["scale"]))
    torch.testing.assert_close(out["loss_distill"], ref.sum(-1).mean())
    torch.testing.assert_close(out["mse_loc"], (s["loc"] - data["teacher_loc"]).pow(2).mean())
    torch.testing.assert_close(out["mse_scale"], (s["scale"] - data["teacher_scale"]).pow(2).mean())
    assert not out["mse_loc"].requires_grad and out["loss_distill"].requires_grad
    # reduction="none" gives per-sample KL
    per = DistillationLoss(student, reduction="none")(data)["loss_distill"]
    torch.testing.assert_close(per, ref.sum(-1))


def test_zero_when_student_equals_teacher() -> None:
    loc, scale = torch.randn(7, A), torch.rand(7, A) + 0.05
    assert torch.allclose(gaussian_kl(loc, scale, loc, scale), torch.zeros(7), atol=1e-6)
    student = _student()
    data = _data(7)
    with torch.no_grad():
        s = student(data.clone())
    data["teacher_loc"], data["teacher_scale"] = s["loc"], s["scale"]
    out = DistillationLoss(student)(data)
    assert out["loss_distill"].abs() < 1e-6 and out["mse_loc"] == 0 and out["mse_scale"] == 0


def test_gradient_flows_only_to_student() -> None:
    student = _student()
    loss = DistillationLoss(student)
    data = _data()
    data["teacher_loc"].requires_grad_(True)
    data["teacher_scale"].requires_grad_(True)
    loss(data)["loss_distill"].backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in loss.parameters())
    # the loss's functional parameters are the student's own (an optimizer on either trains both)
    assert {id(p) for p in loss.parameters()} == {id(p) for p in student.parameters()}
    assert data["teacher_loc"].grad is None and data["teacher_scale"].grad is None


def test_set_keys_and_probabilistic_actor() -> None:
    module = _student()
    actor = ProbabilisticActor(
        module,
        in_keys=["loc", "scale"],
        distribution_class=TanhNormal,
        spec=Bounded(-1.0, 1.0, shape=(A,)),
    )
    loss = DistillationLoss(actor)
    loss.set_keys(observation="obs_stripped", teacher_loc="mu", teacher_scale="sigma")
    assert set(loss.in_keys) == {"obs_stripped", "mu", "sigma"}
    d = _data()
    data = TensorDict(obs_stripped=d["observation"], mu=d["teacher_loc"], sigma=d["teacher_scale"], batch_size=[16])
    out = loss(data)
    ref = DistillationLoss(module)(d)["loss_distill"]
    torch.testing.assert_close(out["loss_distill"], ref)
    with pytest.raises(ValueError, match="not an accepted"):
        loss.set_keys(foo="bar")
