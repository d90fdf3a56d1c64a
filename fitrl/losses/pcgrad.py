"""PCGrad gradient surgery (paper Eq. 20; Yu et al. 2020, "Gradient Surgery for Multi-Task Learning").

For every task ``i`` start from ``g_i' = g_i`` and visit the other tasks ``j`` in a random order; when
``g_i' · g_j < 0`` project ``g_i'`` onto the normal plane of ``g_j``::

    g_i' <- g_i' - (g_i' · g_j) / ||g_j||^2 * g_j          (Eq. 20)

``g_j`` is the *original* task gradient, as in the authors' reference implementation. The projected
gradients are then combined into one update.

Reduction: the PCGrad paper (Alg. 1) *sums* the projected gradients, ``Δθ = Σ_i g_i'``. The default
here is ``"mean"`` (``Δθ = Σ_i g_i' / n``): the per-task losses are already means over their samples,
so the mean keeps the learning-rate scale of single-task SAC (with no conflict it is exactly the gradient
of the mean of the per-task losses, i.e. of the batch-mean loss for a balanced batch). ``"sum"``
reproduces the paper's Alg. 1 (equivalent to a learning rate ``n`` times larger with Adam-free SGD;
with Adam the two differ only through ``eps``).

Implementation: every ``g_i'`` stays a linear combination ``Σ_k C_ik g_k`` of the original gradients,
so the whole procedure runs on the ``n x n`` Gram matrix ``G Gᵀ`` and the result is one ``[n] @ [n, P]``
product — ``O(n² P)`` work, no per-pair passes over the parameters and no host synchronisation.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from fitrl.common.validate import check_choice, check_int

__all__ = ["pcgrad", "pcgrad_backward", "pcgrad_order", "write_flat_grad"]

_REDUCTIONS = ("mean", "sum")


def pcgrad_order(n: int, generator: torch.Generator | None = None, device=None) -> Tensor:
    """Random visiting order ``[n, n-1]``: row ``i`` is a random permutation of ``{0..n-1} \\ {i}``.

    Examples:
        >>> o = pcgrad_order(3, torch.Generator().manual_seed(0))
        >>> o.shape, bool((o != torch.arange(3)[:, None]).all())
        (torch.Size([3, 2]), True)
    """
    check_int("n", n, lo=1)
    if generator is not None and device is None:
        device = generator.device
    r = torch.rand(n, n, generator=generator, device=device)
    r.fill_diagonal_(2.0)  # self sorts last and is dropped
    return r.argsort(dim=1)[:, : n - 1]


def pcgrad(
    grads: Tensor,
    reduction: str = "mean",
    generator: torch.Generator | None = None,
    *,
    order: Tensor | None = None,
    return_stats: bool = False,
) -> Tensor | tuple[Tensor, dict[str, Tensor]]:
    """Project conflicting task gradients (Eq. 20) and reduce them to one update direction.

    Args:
        grads: ``[n, P]`` flattened per-task gradients.
        reduction: ``"mean"`` (default, see module docstring) or ``"sum"`` (PCGrad paper, Alg. 1).
        generator: source of the random visiting order (global RNG if ``None``).
        order: explicit ``[n, n-1]`` visiting order (row ``i``: the other tasks); overrides
            ``generator``.
        return_stats: also return ``{"conflict_frac": fraction of task pairs with g_i·g_j < 0,
            "projection_frac": fraction of the n(n-1) projection steps that fired}`` (0-d tensors).

    Returns:
        ``[P]`` combined gradient (and the stats dict when ``return_stats``).

    Examples:
        >>> g = torch.tensor([[1.0, 0.0], [-1.0, 1.0]])
        >>> pcgrad(g, "sum")  # g0' = [0.5, 0.5], g1' = [0, 1]
        tensor([0.5000, 1.5000])
    """
    check_choice("reduction", reduction, _REDUCTIONS)
    if grads.ndim != 2 or grads.shape[0] < 1:
        raise ValueError(f"grads shape {tuple(grads.shape)}: expected [n >= 1, P]")
    n = grads.shape[0]
    if order is None:
        order = pcgrad_order(n, generator, device=grads.device)
    elif tuple(order.shape) != (n, n - 1):
        raise ValueError(f"order shape {tuple(order.shape)}: expected ({n}, {n - 1})")
    order = order.to(grads.device)

    gram = grads @ grads.T  # [n, n]
    sq = gram.diagonal()
    safe_sq = torch.where(sq > 0, sq, torch.ones_like(sq))  # zero gradient: dot is 0, never projected
    eye = torch.eye(n, dtype=grads.dtype, device=grads.device)
    coef = eye.clone()  # g_i' = coef[i] @ grads
    rows = torch.arange(n, device=grads.device)
    fired = torch.zeros((), dtype=grads.dtype, device=grads.device)
    for s in range(n - 1):
        j = order[:, s]
        dot = (coef @ gram)[rows, j]  # g_i' · g_j
        conflict = dot < 0
        step = torch.where(conflict, dot / safe_sq[j], torch.zeros_like(dot))
        coef = coef - step[:, None] * eye[j]
        fired = fired + conflict.sum()
    weights = coef.sum(0)
    if reduction == "mean":
        weights = weights / n
    out = weights @ grads
    if not return_stats:
        return out
    npairs = n * (n - 1) // 2
    if npairs:
        conflict_frac = (torch.triu(gram, diagonal=1) < 0).sum() / npairs
        projection_frac = fired / (2 * npairs)
    else:
        conflict_frac = projection_frac = torch.zeros((), dtype=grads.dtype, device=grads.device)
    return out, {"conflict_frac": conflict_frac.to(grads.dtype), "projection_frac": projection_frac}


def pcgrad_backward(
    losses: Tensor | Sequence[Tensor],
    params: Sequence[torch.nn.Parameter],
    reduction: str = "mean",
    generator: torch.Generator | None = None,
    *,
    retain_graph: bool = False,
    accumulate: bool = True,
    batched: bool = False,
) -> dict[str, Tensor]:
    """Backward pass with PCGrad: per-task gradients, Eq. 20 surgery, result written to ``.grad``.

    Computes ``g_i = ∂ losses[i] / ∂ params`` with one ``torch.autograd.grad`` per task (parameters a
    task does not reach count as zero), flattens them to ``[n, P]``, runs :func:`pcgrad` and writes the
    result back. Like ``Tensor.backward`` it *accumulates* into ``.grad`` (``accumulate=False``
    overwrites), so ``opt.zero_grad(); pcgrad_backward(...); opt.step()`` is the usual pattern.

    ``losses`` may be a ``[n]`` tensor or a sequence of ``n`` scalars. Prefer the sequence when each
    task's loss comes from its own sub-graph (:class:`~fitrl.losses.MTSACLoss` exposes them as
    ``loss_td["task_terms"]``): ``autograd.grad`` of one element of a stacked vector also back-propagates
    (zeros) through every other task's graph, i.e. ``n`` full backward passes instead of one.

    ``batched=True`` instead takes all ``n`` gradients in one ``is_grads_batched=True`` call (vmap over
    the backward; needs a ``[n]`` tensor). Measured on 2 CPU cores, critic of the default network,
    4 tasks x 64: shared forward, MLP 2.2 ms batched vs 3.1 ms loop, LSTM 14.2 vs 15.2 ms; one
    sub-graph per task (``MTSACLoss`` default) MLP 3.8 vs 1.7 ms, LSTM 23 vs 7.9 ms. So the default is
    the per-task loop over per-task sub-graphs. Faster still, for MTSACLoss with the fitrl networks:
    :meth:`fitrl.losses.MTSACLoss.task_gradients` (all tasks' gradients from one backward pass of one
    task-batched graph), then :func:`pcgrad` and :func:`write_flat_grad`.

    Args:
        losses: ``n`` per-task scalar losses.
        params: the parameters to update (e.g. the actor's, or both critics' stacked parameters).
        reduction: ``"mean"`` or ``"sum"``, see :func:`pcgrad`.
        generator: RNG for the random task order.
        retain_graph: keep the graph after the last task's gradient.
        accumulate: add to existing ``.grad`` (default) instead of overwriting it.
        batched: one ``is_grads_batched`` backward instead of ``n`` (see above).

    Returns:
        The :func:`pcgrad` stats (``conflict_frac``, ``projection_frac``; 0-d tensors).

    Examples:
        >>> w = torch.nn.Parameter(torch.zeros(2))
        >>> losses = torch.stack([-(w[0]), (w[0] - w[1])])  # grads [-1, 0] and [1, -1]: conflict
        >>> stats = pcgrad_backward(losses, [w], reduction="sum")
        >>> w.grad, float(stats["conflict_frac"])
        (tensor([-0.5000, -1.5000]), 1.0)
    """
    if isinstance(losses, Tensor):
        if losses.ndim != 1:
            raise ValueError(f"losses shape {tuple(losses.shape)}: expected [n]")
    elif batched:
        losses = torch.stack(list(losses))
    else:
        losses = list(losses)
    if len(losses) == 0:
        raise ValueError("losses: expected at least one task loss")
    params = list(params)
    if not params:
        raise ValueError("params: expected at least one parameter")
    n = len(losses)
    if batched:
        eye = torch.eye(n, dtype=losses.dtype, device=losses.device)
        gs = torch.autograd.grad(
            losses, params, grad_outputs=eye, retain_graph=retain_graph,
            allow_unused=True, is_grads_batched=True,
        )
        flat = torch.cat(
            [(p.new_zeros(n, p.numel()) if g is None else g.reshape(n, -1)) for g, p in zip(gs, params)],
            dim=1,
        )
    else:
        rows = []
        for i, loss in enumerate(losses):
            if loss.ndim != 0:
                raise ValueError(f"losses[{i}] shape {tuple(loss.shape)}: expected a scalar")
            if loss.requires_grad:
                gs = torch.autograd.grad(
                    loss, params, retain_graph=retain_graph or i < n - 1, allow_unused=True
                )
            else:  # e.g. a task absent from the batch
                gs = (None,) * len(params)
            rows.append(
                torch.cat([(torch.zeros_like(p) if g is None else g).reshape(-1)
                           for g, p in zip(gs, params)])
            )
        flat = torch.stack(rows)
    combined, stats = pcgrad(flat, reduction, generator, return_stats=True)
    write_flat_grad(combined, params, accumulate)
    return stats


def write_flat_grad(flat: Tensor, params: Sequence[torch.nn.Parameter], accumulate: bool = True) -> None:
    """Write a flat ``[P]`` gradient into the ``.grad`` of ``params`` (in order; adds when ``accumulate``).

    Examples:
        >>> w, b = torch.nn.Parameter(torch.zeros(2, 2)), torch.nn.Parameter(torch.zeros(2))
        >>> write_flat_grad(torch.arange(6.0), [w, b])
        >>> b.grad
        tensor([4., 5.])
    """
    total = sum(p.numel() for p in params)
    if flat.ndim != 1 or flat.numel() != total:
        raise ValueError(f"flat gradient shape {tuple(flat.shape)}: expected [{total}] for these params")
    offset = 0
    for p in params:
        g = flat[offset : offset + p.numel()].view_as(p)
        offset += p.numel()
        if accumulate and p.grad is not None:
            p.grad.add_(g)
        else:
            p.grad = g.clone()
