"""Per-task MTSAC gradients (Eq. 19, 21) for PCGrad (Eq. 20) from one backward pass.

Fused path (fitrl networks, ``b`` samples of each of the ``n`` tasks)::

    θ_j  = θ.expand(n, ...)            φ_kj = φ_k.expand(2, n, ...)   (views: one slice per task)
    ã, log π(ã|s)   = actor_{θ_j}(s)              for all tasks at once  [n, b]
    enc_kj(s)       = LSTM_{φ_kj}(s)                                      [2, n, b, H]
    Q_kj(s, a)      = head_{φ_kj}(enc, a);  Q_k(s, ã) = head_{φ̄_k}(enc.detach(), ã)
    J^j             = J_π^j + J_Q^j + J_α^j    (per-task means, as MTSACLoss.forward)
    ∂(Σ_j J^j)/∂θ_j = ∂J_π^j/∂θ,   ∂(Σ_j J^j)/∂φ_kj = ∂J_Q^j/∂φ_k      (one torch.autograd.grad)

Task ``j``'s loss reaches only its own slices, so the gradient with respect to the expanded views is
the stack of per-task gradients, at the cost of one batched pass (see :mod:`fitrl.losses.grouped`).
The targets ``y`` and next actions ``a'`` need no gradient and run as in ``MTSACLoss.forward``.

Fallback (other networks, unequal task counts, a task absent): ``MTSACLoss.forward`` on per-task
sub-graphs and one ``torch.autograd.grad`` per task.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torch.profiler import record_function
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.utils import distance_loss

from fitrl.losses.grouped import grouped_encoder, grouped_mlp, supports_grouped

if TYPE_CHECKING:  # annotations only: mtsac imports this module
    from fitrl.losses.mtsac import MTSACLoss

__all__ = ["TaskGradients", "can_group", "task_gradients"]


class TaskGradients(NamedTuple):
    """Output of :meth:`MTSACLoss.task_gradients`."""

    losses: TensorDictBase
    actor: Tensor
    qvalue: Tensor
    log_alpha: Tensor


def _trainable(params: TensorDictBase) -> list:
    return [k for k, p in params.items(True, True) if p.requires_grad]


def can_group(loss: MTSACLoss) -> bool:
    """True if ``loss``'s networks are fitrl's (actor -> TanhNormal, QNet critics) and groupable."""
    cached = getattr(loss, "_can_group", None)
    if cached is None:
        ok = loss._fast_actor is not None and loss._reuse_encoding
        if ok:
            net = loss._fast_actor[0]
            qnet = loss.qvalue_network.module
            ok = (supports_grouped(net) and supports_grouped(qnet) and hasattr(net, "encoder")
                  and hasattr(net, "head") and hasattr(net, "param_extractor"))
        cached = loss._can_group = bool(ok)
    return cached


def _flat_rows(grads, params: list[Tensor], n: int, task_dim: int = 0) -> Tensor:
    """``[n, P]`` from per-parameter gradients with a task dimension at ``task_dim``."""
    rows = []
    for g, p in zip(grads, params):
        if g is None:  # a parameter no loss reaches
            rows.append(p.new_zeros(n, p.numel() // n))
        else:
            rows.append((g.movedim(task_dim, 0) if task_dim else g).reshape(n, -1))
    return torch.cat(rows, 1)


def _fallback(loss: MTSACLoss, td: TensorDictBase) -> TaskGradients:
    out = loss(td)
    a_keys, q_keys = _trainable(loss.actor_network_params), _trainable(loss.qvalue_network_params)
    a_params = [loss.actor_network_params.get(k) for k in a_keys]
    q_params = [loss.qvalue_network_params.get(k) for k in q_keys]
    terms = out.pop("task_terms").unbind(0)
    rows_a, rows_q = [], []
    for t in terms:
        la, lq = t["loss_actor"], t["loss_qvalue"]
        if not (la.requires_grad or lq.requires_grad):  # a task absent from the batch
            rows_a.append(torch.cat([p.new_zeros(p.numel()) for p in a_params]))
            rows_q.append(torch.cat([p.new_zeros(p.numel()) for p in q_params]))
            continue
        gs = torch.autograd.grad(la + lq, a_params + q_params, retain_graph=True, allow_unused=True)
        flat = [(torch.zeros_like(p) if g is None else g).reshape(-1) for g, p in zip(gs, a_params + q_params)]
        rows_a.append(torch.cat(flat[: len(a_params)]))
        rows_q.append(torch.cat(flat[len(a_params):]))
    la_grad = _alpha_grad(loss, out["loss_alpha"])
    return TaskGradients(out, torch.stack(rows_a), torch.stack(rows_q), la_grad)


def _alpha_grad(loss: MTSACLoss, loss_alpha: Tensor) -> Tensor:
    if isinstance(loss.log_alpha, torch.nn.Parameter) and loss_alpha.requires_grad:
        return torch.autograd.grad(loss_alpha, loss.log_alpha)[0]
    return torch.zeros_like(loss.log_alpha)


def _grouped_target_values(loss: MTSACLoss, td_s: TensorDictBase, task_s: Tensor, a2: Tensor, lp2: Tensor) -> Tensor:
    """``MTSACLoss._target_values`` with both target critics in one grouped, compiled pass (no grad)."""
    nq = loss.num_qvalue_nets
    qnet = loss.qvalue_network.module
    next_td = td_s.get("next")
    with loss.target_qvalue_network_params.to_module(loss.qvalue_network, preserve_module_state=False), \
            torch.no_grad():
        enc = grouped_encoder(next_td.get(loss.qvalue_network.in_keys[0]).unsqueeze(0), qnet.encoder, True)
        enc = enc.expand(nq, *enc.shape[1:])  # [nq, B, H]
        next_q = grouped_mlp(torch.cat([enc, a2.expand(nq, *a2.shape)], -1), qnet.head).squeeze(-1).amin(0)
    return loss._target_from_next_q(td_s, task_s, next_q, lp2)


def task_gradients(loss: MTSACLoss, tensordict: TensorDictBase) -> TaskGradients:
    """See :meth:`MTSACLoss.task_gradients` (the method calls this)."""
    keys = loss.tensor_keys
    td = tensordict.reshape(-1) if tensordict.ndim != 1 else tensordict
    n = loss.num_tasks
    task = td.get(keys.task_id).reshape(td.shape[0]).long()
    counts = loss._task_counts(task)
    b = task.numel() // n
    if not can_group(loss) or task.numel() != b * n or bool((counts != b).any()):
        return _fallback(loss, tensordict)

    perm = None
    if not bool((task[1:] >= task[:-1]).all()):
        perm = torch.argsort(task, stable=True)
        td_s, task_s = td[perm], task[perm]
    else:
        td_s, task_s = td, task
    alpha, log_alpha = loss._alpha, loss.log_alpha
    compiled = loss.compile_recurrence
    nq = loss.num_qvalue_nets
    actor, a_params = loss.actor_network, loss.actor_network_params
    net = loss._fast_actor[0]
    dist_mod = loss._fast_actor[2]
    obs = td_s.get(loss._fast_actor[1])
    obs_g = obs.reshape(n, b, *obs.shape[1:])
    act_g = td_s.get(keys.action).reshape(n, b, -1)

    a_keys = _trainable(a_params)
    a_exp = a_params.apply(lambda p: p.expand(n, *p.shape) if p.requires_grad else p.unsqueeze(0))
    with set_exploration_type(ExplorationType.RANDOM):
        with record_function("update/next_actions"), a_params.to_module(actor, preserve_module_state=False), \
                torch.no_grad():
            if compiled:  # the compiled recurrence instead of nn.LSTM (mkldnn) for a'
                next_obs = td_s.get("next").get(loss._fast_actor[1])
                loc2, scale2 = net.param_extractor(net.head(grouped_encoder(next_obs, net.encoder, True)))
                dist2 = dist_mod.distribution_class(loc2, scale2, **dist_mod.distribution_kwargs)
            else:
                dist2 = loss._actor_dist(td_s.get("next"))
            a2, lp2 = compute_rsample_log_prob(dist2)
        with record_function("update/actor_forward"), a_exp.to_module(actor, preserve_module_state=False):
            loc, scale = net.param_extractor(grouped_mlp(grouped_encoder(obs_g, net.encoder, compiled), net.head))
            dist = dist_mod.distribution_class(loc, scale, **dist_mod.distribution_kwargs)
            a_pi, lp = compute_rsample_log_prob(dist)  # [n, b, A], [n, b]

    with record_function("update/target"):
        if compiled:
            y = _grouped_target_values(loss, td_s, task_s, a2, lp2).reshape(n, b)
        else:
            y = loss._target_values(td_s, task_s, a2, lp2).reshape(n, b)

    q_params = loss.qvalue_network_params
    q_keys = _trainable(q_params)
    q_exp = q_params.apply(lambda p: p.unsqueeze(1).expand(p.shape[0], n, *p.shape[1:]))
    qnet = loss.qvalue_network.module
    with record_function("update/critic_forward"):
        with q_exp.to_module(loss.qvalue_network, preserve_module_state=False):
            enc = grouped_encoder(obs_g.unsqueeze(0), qnet.encoder, compiled)  # [2, n, b, H] (MLP extractor: [1, …])
            enc = enc.expand(nq, *enc.shape[1:])
            q_data = grouped_mlp(torch.cat([enc, act_g.expand(nq, *act_g.shape)], -1), qnet.head).squeeze(-1)
        q_det = loss._cached_detached_qvalue_params.apply(lambda p: p.unsqueeze(1))
        with q_det.to_module(loss.qvalue_network, preserve_module_state=False):
            q_pi = grouped_mlp(torch.cat([enc.detach(), a_pi.expand(nq, *a_pi.shape)], -1), qnet.head)
            q_pi = q_pi.squeeze(-1).amin(0)  # [n, b]

    lq = sum(distance_loss(q_data[k], y, loss_function=loss.loss_function) for k in range(nq)).mean(-1)
    la = (alpha[:, None] * lp - q_pi).mean(-1)
    lpd = lp.detach()
    if loss.target_entropy is not None:
        lal = (-log_alpha[:, None] * (lpd + loss.target_entropy)).mean(-1)
    else:
        lal = torch.zeros(n, dtype=lp.dtype, device=lp.device)
    with torch.no_grad():
        td_error = (q_data - y).abs().amax(0).reshape(-1)
        if perm is not None:
            td_error = torch.empty_like(td_error).index_copy_(0, perm, td_error)
        tensordict.set(keys.priority, td_error.reshape(tensordict.shape))

    a_in = [a_exp.get(k) for k in a_keys]
    q_in = [q_exp.get(k) for k in q_keys]
    train_alpha = isinstance(log_alpha, torch.nn.Parameter) and lal.requires_grad
    total = la.sum() + lq.sum() + (lal.sum() if train_alpha else 0.0)
    with record_function("update/backward"):
        grads = torch.autograd.grad(total, a_in + q_in + ([log_alpha] if train_alpha else []), allow_unused=True)
        g_actor = _flat_rows(grads[: len(a_in)], a_in, n)
        g_q = _flat_rows(grads[len(a_in): len(a_in) + len(q_in)], q_in, n, task_dim=1)
    g_alpha = grads[-1] if train_alpha else torch.zeros_like(log_alpha)

    entropy_pt = -lpd.mean(-1)
    losses = TensorDict(
        {
            "loss_actor": la.mean().detach(), "loss_qvalue": lq.mean().detach(),
            "loss_alpha": lal.sum().detach(), "alpha": alpha, "entropy": entropy_pt.mean(),
            "loss_actor_per_task": la.detach(), "loss_qvalue_per_task": lq.detach(),
            "loss_alpha_per_task": lal.detach(), "entropy_per_task": entropy_pt, "task_count": counts,
        },
        batch_size=[],
    )
    return TaskGradients(losses, g_actor, g_q, g_alpha)
