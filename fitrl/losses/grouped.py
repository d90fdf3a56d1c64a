"""Group-batched forward passes of the fitrl networks, for per-task gradients in one backward pass.

PCGrad (Eq. 20) needs one gradient per task. Running each network once per task and back-propagating
each task's loss on its own costs ``n`` times the kernel launches of one batched pass, which at the
default network size (2-layer LSTM-32) is most of the update's time. Here the parameters get leading
*group* dimensions instead: ``W.expand(n, *W.shape)`` is a view, every task's samples meet their own
slice ``W[j]`` in one batched matmul, and ``torch.autograd.grad(total, W_expanded)`` returns all ``n``
per-task gradients ``[n, *W.shape]`` from a single backward pass (same FLOPs as one pass over the
whole batch). The twin critics add a second group dimension ``[2, n, ...]``, as TorchRL's vmapped
critic ensembles do.

The modules' own parameters are read through attribute access, so call these inside a
``params.to_module(module)`` context holding the grouped tensors. ``nn.LSTM`` itself cannot take
grouped weights (no vmap rule either): :func:`grouped_lstm_last` re-implements its recurrence (PyTorch's
gate order i, f, g, o; equal to ``nn.LSTM`` to float rounding, tested).

Shapes: parameters ``[*G, *shape]``; inputs ``[*G', b, ...]`` with ``G'`` broadcastable to ``G``.

Examples:
    >>> import torch
    >>> lin = torch.nn.Linear(3, 2)
    >>> w = torch.stack([lin.weight, 2 * lin.weight]); b = torch.stack([lin.bias, lin.bias])
    >>> y = grouped_linear(torch.ones(2, 5, 3), w, b)
    >>> y.shape, bool(torch.allclose(y[0], lin(torch.ones(5, 3))))
    (torch.Size([2, 5, 2]), True)
"""

from __future__ import annotations

import warnings
from typing import Callable

import torch
from torch import Tensor, nn

__all__ = ["compiled_lstm_recurrence", "grouped_encoder", "grouped_linear", "grouped_lstm_last", "grouped_mlp",
           "lstm_recurrence", "supports_grouped"]


def grouped_linear(x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
    """``x @ W^T + b`` with ``x [*G', b, in]``, ``W [*G, out, in]``, ``b [*G, out]``."""
    y = torch.matmul(x, weight.transpose(-1, -2))
    return y if bias is None else y + bias.unsqueeze(-2)


def lstm_recurrence(x: Tensor, *weights: Tensor) -> Tensor:
    """Last hidden state of a stacked LSTM on ``x [*G', b, T, D]``; ``weights`` per layer
    ``(W_ih [*G, 4H, in], W_hh [*G, 4H, H], b [*G, 4H])`` (``b`` = b_ih + b_hh), gate order i, f, g, o.

    A pure tensor function, so :func:`compiled_lstm_recurrence` can fuse each step's gate arithmetic.
    """
    inp = x
    h = x
    num_layers = len(weights) // 3
    for layer in range(num_layers):
        w_ih, w_hh, bias = weights[3 * layer: 3 * layer + 3]
        b, t_len, d = inp.shape[-3:]
        xi = grouped_linear(inp.reshape(*inp.shape[:-3], b * t_len, d), w_ih, bias)
        xi = xi.reshape(*xi.shape[:-2], b, t_len, xi.shape[-1])  # [*G, b, T, 4H]
        w_hh_t = w_hh.transpose(-1, -2)
        c = None
        outs = []
        for step, x_t in enumerate(xi.unbind(-2)):  # unbind: one backward node, not a zero-filled copy per step
            gates = x_t if step == 0 else x_t + torch.matmul(h, w_hh_t)
            i, f, g, o = gates.chunk(4, -1)
            i, f, o, g = torch.sigmoid(i), torch.sigmoid(f), torch.sigmoid(o), torch.tanh(g)
            c = i * g if c is None else f * c + i * g
            h = o * torch.tanh(c)
            if layer < num_layers - 1:
                outs.append(h)
        if layer < num_layers - 1:
            inp = torch.stack(outs, -2)
    return h


class _CompiledRecurrence:
    """:func:`lstm_recurrence` through ``torch.compile``, eager from the first compiler failure on."""

    def __init__(self) -> None:
        self._compiled = torch.compile(lstm_recurrence, dynamic=False, fullgraph=True)
        self.failed = False

    def __call__(self, x: Tensor, *weights: Tensor) -> Tensor:
        if not self.failed:
            try:
                return self._compiled(x, *weights)
            except Exception as err:  # noqa: BLE001 - any compiler failure: eager gives the same values
                self.failed = True
                first = str(err).splitlines()[0] if str(err) else ""
                warnings.warn(f"torch.compile of the LSTM recurrence failed ({type(err).__name__}: {first}); "
                              f"running it eagerly", RuntimeWarning, stacklevel=2)
        return lstm_recurrence(x, *weights)


_COMPILED: list[_CompiledRecurrence] = []


def compiled_lstm_recurrence() -> Callable[..., Tensor]:
    """:func:`lstm_recurrence` under ``torch.compile`` (static shapes: one graph per input shape,
    compiled on first use and cached on disk by Inductor), created once per process.

    Where compiling fails (e.g. no C++ compiler for Inductor), it warns once, naming the error, and
    runs :func:`lstm_recurrence` eagerly from then on.
    """
    if not _COMPILED:
        _COMPILED.append(_CompiledRecurrence())
    return _COMPILED[0]


def grouped_lstm_last(x: Tensor, lstm: nn.LSTM, compiled: bool = False) -> Tensor:
    """Last time step's output of ``lstm`` (batch_first) on ``x [*G', b, T, D]`` -> ``[*G, b, H]``.

    ``compiled``: run the recurrence through :func:`compiled_lstm_recurrence` (same values to float
    rounding, tested).
    """
    if lstm.bidirectional or lstm.proj_size or not lstm.batch_first or not lstm.bias:
        raise ValueError("grouped_lstm_last supports unidirectional batch_first LSTMs with biases, "
                         "without projections")
    weights: list[Tensor] = []
    for layer in range(lstm.num_layers):
        weights += [getattr(lstm, f"weight_ih_l{layer}"), getattr(lstm, f"weight_hh_l{layer}"),
                    getattr(lstm, f"bias_ih_l{layer}") + getattr(lstm, f"bias_hh_l{layer}")]
    fn = compiled_lstm_recurrence() if compiled else lstm_recurrence
    return fn(x, *weights)


def grouped_mlp(x: Tensor, mlp: nn.Sequential) -> Tensor:
    """A ``Linear`` / ``LayerNorm`` (last dim) / ``ReLU`` stack (e.g. ``torchrl.modules.MLP``), grouped."""
    for layer in mlp:
        if isinstance(layer, nn.Linear):
            x = grouped_linear(x, layer.weight, layer.bias)
        elif isinstance(layer, nn.ReLU):
            x = torch.relu(x)
        elif isinstance(layer, nn.LayerNorm):
            x = torch.nn.functional.layer_norm(x, layer.normalized_shape, None, None, layer.eps)
            if layer.weight is not None:
                x = x * layer.weight.unsqueeze(-2)
            if layer.bias is not None:
                x = x + layer.bias.unsqueeze(-2)
        else:
            raise ValueError(f"grouped_mlp: unsupported layer {type(layer).__name__}")
    return x


def grouped_encoder(observation: Tensor, encoder: nn.Module, compiled: bool = False) -> Tensor:
    """:class:`fitrl.models.networks.StackEncoder` on ``[*G', b, m, D]`` -> ``[*G, b, features]``
    (``compiled``: see :func:`grouped_lstm_last`)."""
    if encoder.lstm is None:
        return observation.flatten(-2)
    return grouped_lstm_last(observation, encoder.lstm, compiled)


def supports_grouped(module: nn.Module) -> bool:
    """True if every layer under ``module`` is one this file knows (LSTM, Linear, ReLU, containers)."""
    from tensordict.nn import NormalParamExtractor
    from tensordict.nn.utils import biased_softplus
    from torchrl.modules import MLP

    from fitrl.models.networks import QNet, StackEncoder, _ActorNet

    known = (nn.LSTM, nn.Linear, nn.ReLU, nn.LayerNorm, MLP, StackEncoder, QNet, _ActorNet, NormalParamExtractor,
             biased_softplus)
    for m in module.modules():
        if not isinstance(m, known):
            return False
        if isinstance(m, nn.LSTM):
            if m.bidirectional or m.proj_size or not m.batch_first or not m.bias:
                return False
        if isinstance(m, nn.LayerNorm) and len(m.normalized_shape) != 1:
            return False
        if isinstance(m, MLP) and not all(isinstance(x, (nn.Linear, nn.ReLU, nn.LayerNorm)) for x in m):
            return False
    return True
