"""loss.lstm_recurrence=compiled: torch.compile of the grouped LSTM recurrence gives the eager values."""

import pytest
import torch

from fitrl.losses import grouped
from fitrl.losses.grouped import compiled_lstm_recurrence, grouped_lstm_last, lstm_recurrence
from fitrl.training.config import ConfigError, load_config, validate_config

from test_mtsac_loss import _batch, _mtsac, _nets, fixed_noise  # noqa: F401

pytestmark = pytest.mark.filterwarnings("ignore:No target network updater")


def _close(a, b):
    torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)


def test_compiled_recurrence_equals_nn_lstm():
    torch.manual_seed(0)
    lstm = torch.nn.LSTM(6, 8, num_layers=2, batch_first=True)
    x = torch.randn(3, 4, 5, 6)
    grouped_w = {k: v.expand(3, *v.shape) for k, v in lstm.named_parameters()}
    ref = torch.stack([lstm(x[j])[0][:, -1] for j in range(3)])
    with torch.nn.utils.stateless._reparametrize_module(lstm, grouped_w):
        out = grouped_lstm_last(x, lstm, compiled=True)
    _close(out, ref)


# the LSTM variant compiles the grouped recurrences (minutes on a cold compile cache): slow tier;
# test_compiled_recurrence_equals_nn_lstm keeps the compiled LSTM in the fast one
@pytest.mark.parametrize("extractor", [pytest.param("lstm", marks=pytest.mark.slow), "mlp"])
def test_compiled_task_gradients_equal_eager(fixed_noise, extractor):  # noqa: F811
    actor, qs = _nets(extractor)
    mt = _mtsac(actor, qs, num_tasks=3, alpha_init=0.3)
    td = _batch([2, 0, 1, 1, 0, 2, 0, 1, 2, 2, 1, 0])
    torch.manual_seed(0)
    eager = mt.task_gradients(td.clone())
    mt.compile_recurrence = True
    torch.manual_seed(0)
    comp = mt.task_gradients(td.clone())
    for a, b in ((eager.actor, comp.actor), (eager.qvalue, comp.qvalue), (eager.log_alpha, comp.log_alpha)):
        _close(b, a)
    for k in ("loss_actor", "loss_qvalue", "loss_alpha", "loss_qvalue_per_task", "entropy_per_task"):
        _close(comp.losses[k], eager.losses[k])


def test_a_failing_compiler_falls_back_to_eager(monkeypatch):
    def broken(*args, **kwargs):
        def fail(*a, **k):
            raise RuntimeError("no C++ compiler")
        return fail

    monkeypatch.setattr(grouped, "_COMPILED", [])
    monkeypatch.setattr(torch, "compile", broken)
    fn = compiled_lstm_recurrence()
    x, w = torch.randn(2, 3, 4), [torch.randn(8, 4), torch.randn(8, 2), torch.randn(8)]
    with pytest.warns(RuntimeWarning, match="no C\\+\\+ compiler"):
        out = fn(x, *w)
    torch.testing.assert_close(out, lstm_recurrence(x, *w))
    torch.testing.assert_close(fn(x, *w), out)  # no second warning needed: eager from now on


def test_the_config_picks_the_recurrence():
    from fitrl.training.factory import make_loss, make_networks

    for value, flag in (("compiled", True), ("eager", False)):
        cfg = load_config("tiny", [f"loss.lstm_recurrence={value}"])
        actor, qs = make_networks(cfg, (5, 40), 10)
        assert make_loss(cfg, actor, qs, 2).compile_recurrence is flag
    with pytest.raises(ConfigError, match="loss.lstm_recurrence='jit': expected one of compiled, eager"):
        validate_config(load_config("tiny", ["loss.lstm_recurrence=jit"]))
