"""Multi-task SAC loss with per-task losses (Eq. 19) and one learned entropy weight per task (Eq. 21).

:class:`MTSACLoss` stands where :class:`torchrl.objectives.SACLoss` stands (same constructor style,
``set_keys``, ``make_value_estimator``, target parameters for :class:`torchrl.objectives.SoftUpdate`)
and adds ``num_tasks`` and a per-sample integer task id (``tensor_keys.task_id``, default
``"task_id"``, shape ``[*B]`` or ``[*B, 1]``). For each task ``j`` and its samples ``D_j`` (Eq. 19, SAC v2
with twin critics)::

    y        = r + γ (1 - terminated) [min_k Q̄_k(s', a') - α_j log π(a' | s')],  a' ~ π(· | s')
    J_Q^j    = mean_{D_j} Σ_k ℓ(Q_k(s, a), y)                  (ℓ = loss_function)
    J_π^j    = mean_{D_j} [α_j log π(ã | s) - min_k Q_k(s, ã)],  ã ~ π(· | s) (reparameterised)
    J_α^j    = mean_{D_j} [-log α_j (log π(ã | s) + H̄)]        (Eq. 21, H̄ = target entropy)

The per-task vectors feed PCGrad (Eq. 20, :func:`fitrl.losses.pcgrad_backward`) separately for the actor
and the critics; :meth:`MTSACLoss.task_gradients` returns the per-task gradients themselves, from one
backward pass (what ``fitrl train`` uses). Scalars for a plain backward: ``loss_actor`` / ``loss_qvalue`` are the *mean over the
tasks present* of the per-task means (the batch mean for a balanced batch, i.e. ``SACLoss``'s value, and
what PCGrad's ``"mean"`` reduction gives when no gradients conflict); ``loss_alpha`` is the *sum* over
tasks, so each ``log α_j`` receives exactly its own single-task SAC gradient.

Work reuse (same math): with the critics built by :func:`fitrl.models.networks.make_qvalue`, each critic's state
encoding ``enc_k(s)`` is computed once and reused for ``Q_k(s, a)`` (trained) and ``Q_k(s, ã)`` (actor
loss: detached encoding and detached critic parameters, so the actor loss reaches only the actor).
With ``split_tasks=True`` (default) the batch is grouped by task and every network runs once per
task, so each task's losses live in their own autograd sub-graph and a per-task gradient
back-propagates through that task's samples only (``loss_td["task_terms"]`` holds these unstacked
scalars; the ``*_per_task`` vectors are their stack).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import LazyStackedTensorDict, TensorDict, TensorDictBase
from tensordict.nn import (
    ProbabilisticTensorDictModule,
    ProbabilisticTensorDictSequential,
    TensorDictModule,
    dispatch,
)
from tensordict.utils import NestedKey
from torch import Tensor
from torchrl.data.tensor_specs import TensorSpec
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.utils import distance_loss

from fitrl.common.validate import check_int, check_number
from fitrl.losses.task_gradients import TaskGradients, task_gradients

__all__ = ["MTSACLoss", "TaskGradients"]


class MTSACLoss(SACLoss):
    """Multi-task SAC (v2, twin critics): per-task losses (Eq. 19) and per-task ``α_j`` (Eq. 21).

    Args:
        actor_network: stochastic actor (e.g. :func:`fitrl.models.networks.make_actor`).
        qvalue_network: one critic (duplicated ``num_qvalue_nets`` times, re-sampled as in ``SACLoss``)
            or a list of ``num_qvalue_nets`` critics (e.g. :func:`fitrl.models.networks.make_qvalue`).

    Keyword Args:
        num_tasks: number of tasks ``n``; task ids must lie in ``[0, n)``.
        num_qvalue_nets: as in ``SACLoss``, and so are ``loss_function``, ``alpha_init``, ``min_alpha``,
            ``max_alpha``, ``action_spec``, ``fixed_alpha``, ``target_entropy``, ``delay_actor``,
            ``delay_qvalue`` and ``separate_losses``. ``alpha_init`` initialises every ``α_j``;
            ``log_alpha`` has shape ``[num_tasks]``.
        deactivate_vmap: as in ``SACLoss``; default ``True`` (``nn.LSTM`` has no vmap rule). The forward
            here loops over the critics itself, so this only affects inherited helpers.
        split_tasks: group the batch by task and run the networks once per task (default ``True``;
            see module docstring). ``False`` runs them once on the whole batch (per-task means via
            ``index_add``); the losses are the same.
        compile_recurrence: in :meth:`task_gradients` (PCGrad's fused path), run the LSTM recurrences
            (grouped actor and critics, and the no-grad next-action and target passes) through
            ``torch.compile`` (:func:`fitrl.losses.grouped.compiled_lstm_recurrence`): the same values
            to float rounding, ~15 % faster per update at the default networks
            (``benchmarks/results/bench_all.json``); the first update compiles (seconds, cached on
            disk). Falls back to eager, with a warning, where the compiler fails.

    Output keys: ``loss_actor``, ``loss_qvalue``, ``loss_alpha`` (scalars), ``loss_actor_per_task``,
    ``loss_qvalue_per_task``, ``loss_alpha_per_task``, ``entropy_per_task``, ``task_count``, ``alpha``
    (``[num_tasks]``; an absent task gets 0 losses and count 0), ``entropy`` (batch mean of
    ``-log π``), and ``task_terms`` (lazy stack of ``num_tasks`` TensorDicts holding the unstacked
    per-task scalar losses, for :func:`~fitrl.losses.pcgrad_backward`).

    Run every backward pass (actor, critics, α) before any ``optimizer.step()``: the actor loss reads
    the critics' (detached) parameters, which an in-place critic step would invalidate.

    There is no ``reduction`` argument (losses are per-task means). Priority weights of a prioritized
    buffer are not applied (per-task means are unweighted); the
    per-sample ``td_error`` is still written to the input under ``tensor_keys.priority``.

    Examples:
        >>> from tensordict import TensorDict
        >>> from fitrl.models.networks import make_actor, make_qvalue
        >>> from fitrl.losses import pcgrad_backward
        >>> actor = make_actor((5, 6), 2, lstm_hidden=8, mlp_hidden=(16,))
        >>> qs = [make_qvalue((5, 6), 2, lstm_hidden=8, mlp_hidden=(16,)) for _ in range(2)]
        >>> loss = MTSACLoss(actor, qs, num_tasks=3)
        >>> loss.make_value_estimator(gamma=0.99)
        >>> B = 6
        >>> td = TensorDict({"observation": torch.randn(B, 5, 6), "action": torch.rand(B, 2) * 2 - 1,
        ...     "task_id": torch.arange(B) % 3, "next": {"observation": torch.randn(B, 5, 6),
        ...     "reward": torch.randn(B, 1), "done": torch.zeros(B, 1, dtype=torch.bool),
        ...     "terminated": torch.zeros(B, 1, dtype=torch.bool)}}, [B])
        >>> out = loss(td)
        >>> out["loss_qvalue_per_task"].shape, out["alpha"].shape
        (torch.Size([3]), torch.Size([3]))
        >>> stats = pcgrad_backward([t["loss_qvalue"] for t in out["task_terms"].unbind(0)],
        ...                         list(loss.qvalue_network_params.values(True, True)))
    """

    @dataclass
    class _AcceptedKeys(SACLoss._AcceptedKeys):
        """SACLoss keys plus ``task_id`` (integer task index per sample, default ``"task_id"``)."""

        task_id: NestedKey = "task_id"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        qvalue_network: TensorDictModule | list[TensorDictModule],
        *,
        num_tasks: int = 1,
        num_qvalue_nets: int = 2,
        loss_function: str = "smooth_l1",
        alpha_init: float = 1.0,
        min_alpha: float | None = None,
        max_alpha: float | None = None,
        action_spec: TensorSpec | None = None,
        fixed_alpha: bool = False,
        target_entropy: str | float = "auto",
        delay_actor: bool = False,
        delay_qvalue: bool = True,
        separate_losses: bool = False,
        deactivate_vmap: bool = True,
        split_tasks: bool = True,
        compile_recurrence: bool = False,
    ) -> None:
        check_int("num_tasks", num_tasks, lo=1)
        check_int("num_qvalue_nets", num_qvalue_nets, lo=1)
        check_number("alpha_init", alpha_init, lo=0, open_lo=True)
        super().__init__(
            actor_network,
            qvalue_network,
            None,
            num_qvalue_nets=num_qvalue_nets,
            loss_function=loss_function,
            alpha_init=alpha_init,
            min_alpha=min_alpha,
            max_alpha=max_alpha,
            action_spec=action_spec,
            fixed_alpha=fixed_alpha,
            target_entropy=target_entropy,
            delay_actor=delay_actor,
            delay_qvalue=delay_qvalue,
            separate_losses=separate_losses,
            deactivate_vmap=deactivate_vmap,
            use_prioritized_weights=False,
        )
        self.num_tasks = num_tasks
        self.split_tasks = split_tasks
        self.compile_recurrence = bool(compile_recurrence)
        # Eq. 21: one log α per task.
        device = self.log_alpha.device
        del self.log_alpha
        log_alpha = torch.full((num_tasks,), math.log(alpha_init), device=device)
        if fixed_alpha:
            self.register_buffer("log_alpha", log_alpha)
        else:
            self.register_parameter("log_alpha", torch.nn.Parameter(log_alpha))
        self._fast_actor = self._find_fast_actor(self.actor_network)
        qmod = getattr(self.qvalue_network, "module", None)
        in_keys = list(self.qvalue_network.in_keys)
        self._reuse_encoding = (
            hasattr(qmod, "encode")
            and hasattr(qmod, "q_from_encoding")
            and len(in_keys) == 2
            and in_keys[1] == self.tensor_keys.action
        )

    # ------------------------------------------------------------------ keys
    def _set_in_keys(self):
        super()._set_in_keys()
        self._in_keys = sorted(
            set(self._in_keys) | {self.tensor_keys.task_id}, key=lambda k: str(k)
        )

    @property
    def out_keys(self):
        if self._out_keys is None:
            self._out_keys = [
                "loss_actor",
                "loss_qvalue",
                "loss_alpha",
                "alpha",
                "entropy",
                "loss_actor_per_task",
                "loss_qvalue_per_task",
                "loss_alpha_per_task",
                "entropy_per_task",
                "task_count",
            ]
        return self._out_keys

    @out_keys.setter
    def out_keys(self, values):
        self._out_keys = values

    # ------------------------------------------------------------ networks
    @staticmethod
    def _find_fast_actor(actor):
        """(net, in_key, dist_module, out_keys) when the actor is ``TensorDictModule -> dist``."""
        mods = getattr(actor, "module", None)
        if not isinstance(actor, ProbabilisticTensorDictSequential) or mods is None or len(mods) != 2:
            return None
        net, dist_mod = mods[0], mods[1]
        if not (
            type(net) is TensorDictModule
            and isinstance(dist_mod, ProbabilisticTensorDictModule)
            and len(net.in_keys) == 1
            and set(net.out_keys) == set(dist_mod.in_keys)
        ):
            return None
        return net.module, net.in_keys[0], dist_mod, list(net.out_keys)

    def _actor_dist(self, td: TensorDictBase):
        """``π(· | s)`` for the rows of ``td`` (plain-tensor call for a simple actor)."""
        if self._fast_actor is None:
            return self.actor_network.get_dist(td.copy())
        net, in_key, dist_mod, out_keys = self._fast_actor
        outs = net(td.get(in_key))
        outs = dict(zip(out_keys, outs if isinstance(outs, tuple) else (outs,)))
        kwargs = {}
        for dist_key, td_key in zip(dist_mod.dist_keys, dist_mod.in_keys):
            kwargs[dist_key[-1] if isinstance(dist_key, tuple) else dist_key] = outs[td_key]
        return dist_mod.distribution_class(**kwargs, **dist_mod.distribution_kwargs)

    def _encode(self, td: TensorDictBase):
        """Critic state encoding (QNet) or the critic's non-action inputs (generic critic)."""
        if self._reuse_encoding:
            return self.qvalue_network.module.encode(td.get(self.qvalue_network.in_keys[0]))
        keys = [k for k in self.qvalue_network.in_keys if k != self.tensor_keys.action]
        return td.select(*keys)

    def _q_head(self, state, action: Tensor, detach_state: bool = False) -> Tensor:
        """``Q(s, action)`` from :meth:`_encode`'s output, shape ``[B]``."""
        if self._reuse_encoding:
            if detach_state:
                state = state.detach()
            return self.qvalue_network.module.q_from_encoding(state, action).squeeze(-1)
        td = state.clone(False)
        td.set(self.tensor_keys.action, action)
        return self.qvalue_network(td).get(self.tensor_keys.state_action_value).squeeze(-1)

    # ------------------------------------------------------------ forward
    def _task_counts(self, task: Tensor) -> Tensor:
        """Samples per task ``[n]``; an error for an empty batch or an id outside ``[0, n)``."""
        n = self.num_tasks
        if task.numel() == 0:
            raise ValueError("empty batch: expected at least one sample")
        lo, hi = task.aminmax()
        if lo < 0 or hi >= n:
            raise ValueError(f"task ids must lie in [0, {n}); got min {int(lo)}, max {int(hi)}")
        return torch.bincount(task, minlength=n)

    def _groups(self, td: TensorDictBase, task: Tensor):
        """Group the flat batch by task: (td_sorted, task_sorted, [(j, td_j, task_j)], perm, counts)."""
        counts = self._task_counts(task)
        if not self.split_tasks:
            td = td.clone(False)
            return td, task, [(None, td, task)], None, counts
        perm = None
        if task.numel() > 1 and not bool((task[1:] >= task[:-1]).all()):
            perm = torch.argsort(task, stable=True)
            td_sorted, task = td[perm], task[perm]
        else:
            td_sorted = td.clone(False)
        sizes = counts.tolist()
        present = [j for j, c in enumerate(sizes) if c > 0]
        chunks = td_sorted.split([sizes[j] for j in present], 0)
        tchunks = task.split([sizes[j] for j in present], 0)
        return td_sorted, task, list(zip(present, chunks, tchunks)), perm, counts

    def _per_task(self, values: Tensor, j: int | None, task: Tensor, counts: Tensor) -> Tensor:
        """Per-task mean of per-sample ``values``: a scalar for group ``j``, else ``[n]``."""
        if j is not None:
            return values.mean()
        sums = values.new_zeros(self.num_tasks).index_add(0, task, values)
        return sums / counts.clamp_min(1).to(values.dtype)

    def _assemble(self, parts: list, groups: list) -> tuple[Tensor, list[Tensor]]:
        """Per-task vector ``[n]`` and list of ``n`` per-task scalars (zeros for absent tasks)."""
        if groups[0][0] is None:
            vec = parts[0]
            return vec, list(vec.unbind(0))
        zero = parts[0].new_zeros(())
        terms = [zero] * self.num_tasks
        for (j, _, _), p in zip(groups, parts):
            terms[j] = p
        return torch.stack(terms), terms

    @torch.no_grad()
    def _target_values(self, td_sorted: TensorDictBase, task_sorted: Tensor, a2: Tensor, lp2: Tensor) -> Tensor:
        """Target ``y`` of Eq. 19 per sample ``[B]`` (no grad), from next actions ``a'`` and ``log π(a')``."""
        next_td = td_sorted.get("next")
        next_q = None
        for p in self.target_qvalue_network_params.unbind(0):
            with p.to_module(self.qvalue_network, preserve_module_state=False):
                q = self._q_head(self._encode(next_td), a2)
            next_q = q if next_q is None else torch.minimum(next_q, q)
        return self._target_from_next_q(td_sorted, task_sorted, next_q, lp2)

    def _target_from_next_q(self, td_sorted: TensorDictBase, task_sorted: Tensor, next_q: Tensor,
                            lp2: Tensor) -> Tensor:
        """``y`` of Eq. 19 from ``min_k Q̄_k(s', a')`` ``[B]`` and ``log π(a')``."""
        # min_k(Q_k - α log π) == min_k(Q_k) - α log π
        next_v = (next_q - self._alpha[task_sorted] * lp2).unsqueeze(-1)
        return self.value_estimator.value_estimate(td_sorted, next_value=next_v).squeeze(-1)

    def task_gradients(self, tensordict: TensorDictBase) -> "TaskGradients":
        """The losses of :meth:`forward` and every task's gradient, from one backward pass.

        Returns a :class:`TaskGradients`: ``losses`` (:meth:`forward`'s keys except ``task_terms``),
        ``actor`` ``[n, P_actor]`` (row ``j`` = ``∂J_π^j/∂θ``), ``qvalue`` ``[n, P_critics]``
        (``∂J_Q^j/∂φ``, both critics) and ``log_alpha`` ``[n]`` (``∂ΣJ_α/∂ log α``). Parameter order:
        the trainable entries of ``actor_network_params`` / ``qvalue_network_params``, flattened.
        Nothing is written to ``.grad``. With the fitrl networks and a batch holding the same number
        of samples of every task (the per-task buffers' mini-batches), the networks run once, batched
        over tasks (:mod:`fitrl.losses.grouped`); otherwise per task with one backward per task.
        See :func:`fitrl.losses.task_gradients.task_gradients`.
        """
        return task_gradients(self, tensordict)

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Compute the Eq. 19 / Eq. 21 losses; see the class docstring for the output keys."""
        keys = self.tensor_keys
        td = tensordict.reshape(-1) if tensordict.ndim != 1 else tensordict
        task = td.get(keys.task_id)
        task = task.reshape(td.shape[0]).long()
        td_sorted, task_sorted, groups, perm, counts = self._groups(td, task)
        alpha = self._alpha  # [n], no grad
        log_alpha = self.log_alpha
        target_entropy = self.target_entropy
        nq = self.num_qvalue_nets
        actor, actor_params = self.actor_network, self.actor_network_params

        # One actor-parameter context: next actions a' (no grad, whole batch: no per-task graph is
        # needed for the target) are drawn before the current ones ã, as in SACLoss.
        with set_exploration_type(ExplorationType.RANDOM), actor_params.to_module(
            actor, preserve_module_state=False
        ):
            next_td = td_sorted.get("next")
            with torch.no_grad():
                a2, lp2 = compute_rsample_log_prob(self._actor_dist(next_td))
            cur = [compute_rsample_log_prob(self._actor_dist(g)) for _, g, _ in groups]

        target_all = self._target_values(td_sorted, task_sorted, a2, lp2)
        targets = target_all.split([g.shape[0] for _, g, _ in groups], 0)

        # Critics: one encoding per critic and group, reused for Q(s, a) and Q(s, ã).
        q_data = [[] for _ in groups]
        q_pi = [None] * len(groups)
        live = self.qvalue_network_params.unbind(0)
        detached = self._cached_detached_qvalue_params.unbind(0)
        for k in range(nq):
            with live[k].to_module(self.qvalue_network, preserve_module_state=False):
                encs = [self._encode(g) for _, g, _ in groups]
                for i, (_, g, _) in enumerate(groups):
                    q_data[i].append(self._q_head(encs[i], g.get(keys.action)))
            with detached[k].to_module(self.qvalue_network, preserve_module_state=False):
                for i in range(len(groups)):
                    q = self._q_head(encs[i], cur[i][0], detach_state=True)
                    q_pi[i] = q if k == 0 else torch.minimum(q_pi[i], q)

        la_parts, lq_parts, lal_parts, ent_parts, td_err = [], [], [], [], []
        for i, (j, _, t) in enumerate(groups):
            lp = cur[i][1]
            y = targets[i]
            lq = sum(distance_loss(q, y, loss_function=self.loss_function) for q in q_data[i])
            la = alpha[t] * lp - q_pi[i]
            lpd = lp.detach()
            if target_entropy is not None:
                lal = -log_alpha[t] * (lpd + target_entropy)
            else:
                lal = torch.zeros_like(lpd)
            lq_parts.append(self._per_task(lq, j, t, counts))
            la_parts.append(self._per_task(la, j, t, counts))
            lal_parts.append(self._per_task(lal, j, t, counts))
            ent_parts.append(self._per_task(-lpd, j, t, counts))
            with torch.no_grad():
                td_err.append(torch.stack([(q - y).abs() for q in q_data[i]]).amax(0))

        loss_actor_pt, actor_terms = self._assemble(la_parts, groups)
        loss_q_pt, q_terms = self._assemble(lq_parts, groups)
        loss_alpha_pt, alpha_terms = self._assemble(lal_parts, groups)
        entropy_pt, _ = self._assemble(ent_parts, groups)
        n_present = (counts > 0).sum().clamp_min(1).to(loss_q_pt.dtype)
        entropy = (entropy_pt * counts.to(entropy_pt.dtype)).sum() / counts.sum().clamp_min(1)

        td_error = torch.cat(td_err, 0)
        if perm is not None:
            td_error = torch.empty_like(td_error).index_copy_(0, perm, td_error)
        tensordict.set(keys.priority, td_error.reshape(tensordict.shape))

        task_terms = LazyStackedTensorDict(
            *[
                TensorDict(
                    {"loss_actor": a, "loss_qvalue": q, "loss_alpha": al}, batch_size=[]
                )
                for a, q, al in zip(actor_terms, q_terms, alpha_terms)
            ],
            stack_dim=0,
        )
        out = TensorDict(
            {
                "loss_actor": loss_actor_pt.sum() / n_present,
                "loss_qvalue": loss_q_pt.sum() / n_present,
                "loss_alpha": loss_alpha_pt.sum(),
                "alpha": alpha,
                "entropy": entropy.detach(),
                "loss_actor_per_task": loss_actor_pt,
                "loss_qvalue_per_task": loss_q_pt,
                "loss_alpha_per_task": loss_alpha_pt,
                "entropy_per_task": entropy_pt.detach(),
                "task_count": counts,
                "task_terms": task_terms,
            },
            batch_size=[],
        )
        return out

    # SACLoss helpers that assume one scalar α are not valid here.
    def _single_alpha_only(self, *args, **kwargs):
        raise NotImplementedError(
            "MTSACLoss computes all its losses in forward(); use loss(td)[...] instead"
        )

    actor_loss = _single_alpha_only
    qvalue_v1_loss = _single_alpha_only
    qvalue_v2_loss = _single_alpha_only
    value_loss = _single_alpha_only
    _compute_target_v2 = _single_alpha_only
