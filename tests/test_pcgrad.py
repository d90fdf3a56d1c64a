"""PCGrad (Eq. 20) against hand-computed values and an independent loop implementation."""

import pytest
import torch

from fitrl.losses import pcgrad, pcgrad_backward
from fitrl.losses.pcgrad import pcgrad_order


def _reference(grads: torch.Tensor, order: torch.Tensor, reduction: str) -> torch.Tensor:
    """Direct transcription of Yu et al.'s loop (projection onto the ORIGINAL g_j), float64."""
    g = grads.double()
    out = []
    for i in range(g.shape[0]):
        gi = g[i].clone()
        for j in order[i].tolist():
            dot = float(gi @ g[j])
            if dot < 0:
                gi = gi - dot / float(g[j] @ g[j]) * g[j]
        out.append(gi)
    out = torch.stack(out)
    return (out.mean(0) if reduction == "mean" else out.sum(0)).to(grads.dtype)


def test_conflicting_pair_hand_computed():
    g = torch.tensor([[1.0, 0.0], [-1.0, 1.0]])
    # g0' = g0 - (-1)/2 g1 = [0.5, 0.5];  g1' = g1 - (-1)/1 g0 = [0, 1]
    torch.testing.assert_close(pcgrad(g, "sum"), torch.tensor([0.5, 1.5]))
    torch.testing.assert_close(pcgrad(g, "mean"), torch.tensor([0.25, 0.75]))
    _, stats = pcgrad(g, return_stats=True)
    assert float(stats["conflict_frac"]) == 1.0 and float(stats["projection_frac"]) == 1.0


def test_non_conflicting_pair_unchanged():
    g = torch.tensor([[1.0, 0.0], [1.0, 1.0]])
    torch.testing.assert_close(pcgrad(g, "mean"), g.mean(0))
    torch.testing.assert_close(pcgrad(g, "sum"), g.sum(0))
    _, stats = pcgrad(g, return_stats=True)
    assert float(stats["conflict_frac"]) == 0.0


@pytest.mark.parametrize("reduction", ["mean", "sum"])
def test_three_tasks_match_loop_with_fixed_order(reduction):
    g = torch.tensor([[1.0, 2.0, -1.0, 0.5], [-2.0, 0.5, 1.0, 0.0], [0.5, -3.0, 0.2, 1.0]])
    for order in (torch.tensor([[1, 2], [0, 2], [0, 1]]), torch.tensor([[2, 1], [2, 0], [1, 0]])):
        torch.testing.assert_close(
            pcgrad(g, reduction, order=order), _reference(g, order, reduction)
        )
    # the order matters here, so the two orders must give different results
    a = pcgrad(g, order=torch.tensor([[1, 2], [0, 2], [0, 1]]))
    b = pcgrad(g, order=torch.tensor([[2, 1], [2, 0], [1, 0]]))
    assert not torch.allclose(a, b)


def test_random_order_from_generator_matches_loop():
    torch.manual_seed(0)
    g = torch.randn(5, 40)
    order = pcgrad_order(5, torch.Generator().manual_seed(3))
    assert sorted(order[2].tolist()) == [0, 1, 3, 4]
    out = pcgrad(g, generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(out, _reference(g, order, "mean"), rtol=1e-5, atol=1e-6)


def test_zero_gradients_no_nan():
    assert torch.equal(pcgrad(torch.zeros(3, 5)), torch.zeros(5))
    g = torch.tensor([[0.0, 0.0], [1.0, 0.0], [-1.0, 1.0]])
    out, stats = pcgrad(g, "sum", order=torch.tensor([[1, 2], [0, 2], [0, 1]]), return_stats=True)
    assert torch.isfinite(out).all()
    torch.testing.assert_close(out, _reference(g, torch.tensor([[1, 2], [0, 2], [0, 1]]), "sum"))
    assert float(stats["conflict_frac"]) == pytest.approx(1 / 3)


def test_single_task_is_identity():
    g = torch.randn(1, 7)
    torch.testing.assert_close(pcgrad(g), g[0])


def test_mean_is_sum_over_n():
    torch.manual_seed(1)
    g = torch.randn(4, 11)
    order = pcgrad_order(4, torch.Generator().manual_seed(0))
    torch.testing.assert_close(pcgrad(g, "sum", order=order), 4 * pcgrad(g, "mean", order=order))


def test_bad_args():
    with pytest.raises(ValueError, match="reduction"):
        pcgrad(torch.zeros(2, 3), "max")
    with pytest.raises(ValueError, match="grads shape"):
        pcgrad(torch.zeros(3))


def _two_task_problem():
    torch.manual_seed(0)
    lin = torch.nn.Linear(3, 1)
    x = torch.randn(8, 3)
    y0, y1 = x.sum(1, keepdim=True), -x.sum(1, keepdim=True)  # opposite targets: conflict
    pred = lin(x)
    losses = torch.stack([(pred - y0).pow(2).mean(), (pred - y1).pow(2).mean() + 0.1 * lin.bias.sum()])
    return lin, losses


def test_backward_differs_from_summed_backward_and_matches_per_task_pcgrad():
    """Catches the classic bug: projecting after one summed backward (nothing left to project)."""
    lin, losses = _two_task_problem()
    params = list(lin.parameters())
    per_task = torch.stack(
        [torch.cat([g.reshape(-1) for g in torch.autograd.grad(l, params, retain_graph=True)]) for l in losses]
    )
    assert float(per_task[0] @ per_task[1]) < 0
    summed = torch.cat([g.reshape(-1) for g in torch.autograd.grad(losses.mean(), params, retain_graph=True)])
    expected = pcgrad(per_task, "mean")
    stats = pcgrad_backward(losses, params, "mean")
    got = torch.cat([p.grad.reshape(-1) for p in params])
    torch.testing.assert_close(got, expected)
    assert not torch.allclose(got, summed, atol=1e-3)
    assert float(stats["conflict_frac"]) == 1.0


@pytest.mark.parametrize("batched", [False, True])
def test_backward_sequence_batched_unused_and_accumulate(batched):
    lin, losses = _two_task_problem()
    unused = torch.nn.Parameter(torch.ones(2))
    params = [*lin.parameters(), unused]
    pcgrad_backward(list(losses.unbind(0)), params, retain_graph=True, batched=batched)
    assert torch.equal(unused.grad, torch.zeros(2))
    first = [p.grad.clone() for p in params]
    pcgrad_backward(losses, params)  # accumulates like Tensor.backward
    for p, g in zip(params, first):
        torch.testing.assert_close(p.grad, 2 * g)


def test_backward_overwrite_and_constant_task():
    lin, losses = _two_task_problem()
    params = list(lin.parameters())
    g0 = torch.autograd.grad(losses[0], params, retain_graph=True)
    for p in params:
        p.grad = torch.full_like(p, 5.0)
    stats = pcgrad_backward([losses[0], torch.zeros(())], params, "sum", accumulate=False)
    for p, g in zip(params, g0):
        torch.testing.assert_close(p.grad, g)
    assert float(stats["conflict_frac"]) == 0.0
