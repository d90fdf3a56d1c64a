"""Actor and twin-critic factories for multi-task SAC (docs/method.md §5.1, paper §3.3).

Both networks read a stack of ``m`` frames ``observation: [*B, m, D]`` (newest frame last; ``D``
includes the task one-hot for the teachers, not for the student) through a *feature extractor*:

* ``"lstm"`` — a ``batch_first`` :class:`torch.nn.LSTM` (``lstm_layers`` layers, ``lstm_hidden`` units)
  over the ``m`` frames; the encoding is the last time step's output (paper: 2-layer LSTM);
* ``"mlp"`` — the stack flattened to ``m * D`` features.

An MLP head (``mlp_hidden``, ReLU) follows. The actor head outputs ``loc`` and a positive ``scale``
(biased softplus, lower bound ``min_scale``) of a ``TanhNormal`` on ``[-1, 1]``. In the critic the
action joins *after* the extractor, ``Q(s, a) = head([enc(s), a])``, so one state encoding can serve
several actions: :class:`~fitrl.losses.MTSACLoss` computes ``enc(s)`` once per critic and reuses it for
``Q(s, a_t)`` and ``Q(s, ã)`` (same math, less work).

``NETWORK_PRESETS`` holds the named sizes (incl. the mini-batch per task) measured with
``benchmarks/perf/learner.py``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from tensordict.nn import TensorDictModule
from torch import Tensor, nn
from torchrl.data import Bounded
from torchrl.modules import MLP, NormalParamExtractor, ProbabilisticActor, TanhNormal, ValueOperator

from fitrl.common.validate import check_int
__all__ = [
    "EXTRACTORS",
    "NETWORK_PRESETS",
    "StackEncoder",
    "QNet",
    "make_actor",
    "make_qvalue",
    "network_kwargs",
]

EXTRACTORS = ("lstm", "mlp")

#: Named network sizes. ``batch_per_task`` is the mini-batch drawn from each task's buffer per update
#: (paper: 256). Measured with benchmarks/perf/learner.py (4 tasks, obs (5, 40), action 10, 2 CPU
#: cores, MTSACLoss.task_gradients + PCGrad + Adam + SoftUpdate, ms per update, 2026-12-15):
#: ``default`` (2-layer LSTM-32, heads 128x128, 4x64) ≈ 24 ms with 1 thread (TorchRL SACLoss on the same
#: nets and batch: 24 ms), within the ≤ 40 ms budget while keeping the paper's 2-layer LSTM; ``paper``
#: (LSTM-128, heads 256x256, 4x256) ≈ 225 ms; ``tiny`` is for CI. Earlier, with one backward per task
#: (≈ 35 ms default): flattened-stack MLP 256x256 at 4x256 ≈ 35 ms, 1-layer LSTM-32 ≈ 26 ms.
NETWORK_PRESETS: dict[str, dict[str, Any]] = {
    "default": {
        "extractor": "lstm",
        "lstm_hidden": 32,
        "lstm_layers": 2,
        "mlp_hidden": (128, 128),
        "batch_per_task": 64,
    },
    "paper": {
        "extractor": "lstm",
        "lstm_hidden": 128,
        "lstm_layers": 2,
        "mlp_hidden": (256, 256),
        "batch_per_task": 256,
    },
    "tiny": {
        "extractor": "lstm",
        "lstm_hidden": 8,
        "lstm_layers": 1,
        "mlp_hidden": (16,),
        "batch_per_task": 8,
    },
}


def network_kwargs(preset: str | dict[str, Any]) -> dict[str, Any]:
    """Return the :func:`make_actor` / :func:`make_qvalue` keyword arguments of a preset.

    Examples:
        >>> actor = make_actor((5, 40), 10, **network_kwargs("tiny"))
    """
    if isinstance(preset, str):
        if preset not in NETWORK_PRESETS:
            raise ValueError(f"preset={preset!r}: expected one of {sorted(NETWORK_PRESETS)}")
        preset = NETWORK_PRESETS[preset]
    return {k: v for k, v in preset.items() if k != "batch_per_task"}


def _check_pos_int(name: str, value: Any) -> int:
    return check_int(name, value, lo=1)


def _check_common(
    obs_shape: Sequence[int],
    action_dim: int,
    extractor: str,
    lstm_hidden: int,
    lstm_layers: int,
    mlp_hidden: Sequence[int],
) -> tuple[tuple[int, int], tuple[int, ...]]:
    obs_shape = tuple(obs_shape)
    if len(obs_shape) != 2:
        raise ValueError(f"obs_shape={obs_shape!r}: expected (m, D), frames x features per frame")
    for i, s in enumerate(obs_shape):
        _check_pos_int(f"obs_shape[{i}]", s)
    _check_pos_int("action_dim", action_dim)
    if extractor not in EXTRACTORS:
        raise ValueError(f"extractor={extractor!r}: expected one of {EXTRACTORS}")
    _check_pos_int("lstm_hidden", lstm_hidden)
    _check_pos_int("lstm_layers", lstm_layers)
    mlp_hidden = tuple(mlp_hidden)
    for i, h in enumerate(mlp_hidden):
        _check_pos_int(f"mlp_hidden[{i}]", h)
    return obs_shape, mlp_hidden


class StackEncoder(nn.Module):
    """Feature extractor over a frame stack ``[*B, m, D] -> [*B, out_features]``.

    Examples:
        >>> enc = StackEncoder((5, 40), "lstm", lstm_hidden=32)
        >>> enc(torch.zeros(7, 5, 40)).shape
        torch.Size([7, 32])
    """

    def __init__(
        self,
        obs_shape: Sequence[int],
        extractor: str = "lstm",
        *,
        lstm_hidden: int = 32,
        lstm_layers: int = 2,
    ) -> None:
        super().__init__()
        (m, d), _ = _check_common(obs_shape, 1, extractor, lstm_hidden, lstm_layers, ())
        self.obs_shape = (m, d)
        self.extractor = extractor
        if extractor == "lstm":
            self.lstm = nn.LSTM(d, lstm_hidden, num_layers=lstm_layers, batch_first=True)
            self.out_features = lstm_hidden
        else:
            self.lstm = None
            self.out_features = m * d

    def forward(self, observation: Tensor) -> Tensor:
        if observation.shape[-2:] != self.obs_shape:
            raise ValueError(
                f"observation shape {tuple(observation.shape)}: expected [*B, {self.obs_shape[0]}, "
                f"{self.obs_shape[1]}]"
            )
        if self.lstm is None:
            return observation.flatten(-2)
        batch = observation.shape[:-2]
        out, _ = self.lstm(observation.reshape(-1, *self.obs_shape))
        return out[:, -1].reshape(*batch, self.out_features)


class _ActorNet(nn.Module):
    def __init__(self, encoder: StackEncoder, head: nn.Module, min_scale: float) -> None:
        super().__init__()
        self.encoder = encoder
        self.head = head
        self.param_extractor = NormalParamExtractor("biased_softplus_1.0", scale_lb=min_scale)

    def forward(self, observation: Tensor) -> tuple[Tensor, Tensor]:
        return self.param_extractor(self.head(self.encoder(observation)))


class QNet(nn.Module):
    """``Q(s, a) = head([encoder(s), a])``; :meth:`encode` and :meth:`q_from_encoding` split the two.

    Examples:
        >>> q = QNet(StackEncoder((5, 12), "mlp"), 3, (16,))
        >>> enc = q.encode(torch.zeros(4, 5, 12))
        >>> q.q_from_encoding(enc, torch.zeros(4, 3)).shape
        torch.Size([4, 1])
    """

    def __init__(self, encoder: StackEncoder, action_dim: int, mlp_hidden: Sequence[int],
                 layer_norm: bool = False) -> None:
        super().__init__()
        self.encoder = encoder
        norm = ({"norm_class": nn.LayerNorm, "norm_kwargs": [{"normalized_shape": h} for h in mlp_hidden]}
                if layer_norm and mlp_hidden else {})
        self.head = MLP(
            in_features=encoder.out_features + action_dim,
            out_features=1,
            num_cells=list(mlp_hidden),
            activation_class=nn.ReLU,
            **norm,
        )

    def encode(self, observation: Tensor) -> Tensor:
        return self.encoder(observation)

    def q_from_encoding(self, encoding: Tensor, action: Tensor) -> Tensor:
        return self.head(torch.cat([encoding, action], -1))

    def forward(self, observation: Tensor, action: Tensor) -> Tensor:
        return self.q_from_encoding(self.encode(observation), action)


def make_actor(
    obs_shape: Sequence[int],
    action_dim: int = 10,
    *,
    extractor: str = "lstm",
    lstm_hidden: int = 32,
    lstm_layers: int = 2,
    mlp_hidden: Sequence[int] = (256, 256),
    min_scale: float = 1e-4,
    observation_key: str = "observation",
    action_key: str = "action",
) -> ProbabilisticActor:
    """Build the tanh-Gaussian actor ``π(a | s)`` on ``[-1, 1]^action_dim``.

    Reads ``observation_key`` ``[*B, m, D]``, writes ``"loc"``, ``"scale"``, ``action_key`` and its
    log-probability (``return_log_prob=True``).

    Examples:
        >>> from tensordict import TensorDict
        >>> actor = make_actor((5, 40), 10, lstm_hidden=32, mlp_hidden=(64, 64))
        >>> td = actor(TensorDict({"observation": torch.randn(3, 5, 40)}, [3]))
        >>> td["action"].shape, float(td["action"].abs().max()) <= 1.0
        (torch.Size([3, 10]), True)
    """
    obs_shape, mlp_hidden = _check_common(
        obs_shape, action_dim, extractor, lstm_hidden, lstm_layers, mlp_hidden
    )
    if not min_scale > 0:
        raise ValueError(f"min_scale={min_scale!r}: expected a float > 0")
    encoder = StackEncoder(obs_shape, extractor, lstm_hidden=lstm_hidden, lstm_layers=lstm_layers)
    head = MLP(
        in_features=encoder.out_features,
        out_features=2 * action_dim,
        num_cells=list(mlp_hidden),
        activation_class=nn.ReLU,
    )
    module = TensorDictModule(
        _ActorNet(encoder, head, min_scale), in_keys=[observation_key], out_keys=["loc", "scale"]
    )
    spec = Bounded(-torch.ones(action_dim), torch.ones(action_dim), (action_dim,))
    return ProbabilisticActor(
        module,
        in_keys=["loc", "scale"],
        out_keys=[action_key],
        spec=spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True,
    )


def make_qvalue(
    obs_shape: Sequence[int],
    action_dim: int = 10,
    *,
    extractor: str = "lstm",
    lstm_hidden: int = 32,
    lstm_layers: int = 2,
    mlp_hidden: Sequence[int] = (256, 256),
    layer_norm: bool = False,
    observation_key: str = "observation",
    action_key: str = "action",
) -> ValueOperator:
    """Build one critic ``Q(s, a)``: in_keys ``[observation, action]``, out ``"state_action_value"``.

    The wrapped module is a :class:`QNet` (``critic.module``), whose encoder can be run once per state
    and reused for several actions. ``layer_norm`` puts a ``LayerNorm`` after each hidden layer of the
    head (before the ReLU), as in RLPD (Ball et al. 2023), against critic divergence.

    Examples:
        >>> from tensordict import TensorDict
        >>> q = make_qvalue((5, 40), 10, extractor="mlp", mlp_hidden=(64,))
        >>> td = TensorDict({"observation": torch.randn(3, 5, 40), "action": torch.zeros(3, 10)}, [3])
        >>> q(td)["state_action_value"].shape
        torch.Size([3, 1])
    """
    obs_shape, mlp_hidden = _check_common(
        obs_shape, action_dim, extractor, lstm_hidden, lstm_layers, mlp_hidden
    )
    encoder = StackEncoder(obs_shape, extractor, lstm_hidden=lstm_hidden, lstm_layers=lstm_layers)
    return ValueOperator(
        QNet(encoder, action_dim, mlp_hidden, layer_norm=bool(layer_norm)),
        in_keys=[observation_key, action_key],
        out_keys=["state_action_value"],
    )
