"""SACUpdater's fused Adam: the same update as PyTorch's per-parameter Adam, and it survives a resume."""

import copy

import pytest
import torch

from fitrl.training.update import SACUpdater

from test_mtsac_loss import _batch, _mtsac, _nets, fixed_noise  # noqa: F401

pytestmark = pytest.mark.filterwarnings("ignore:No target network updater")


def _updater(fused: bool, loss=None) -> SACUpdater:
    if loss is None:
        actor, qs = _nets("mlp")
        loss = _mtsac(actor, qs, num_tasks=3, alpha_init=0.3)
    return SACUpdater(loss, seed=0, fused_adam=fused)


def test_fused_adam_updates_as_the_per_parameter_loop(fixed_noise):  # noqa: F811
    torch.manual_seed(0)
    fused = _updater(True)
    plain = _updater(False, copy.deepcopy(fused.loss))
    assert fused.fused_adam and not plain.fused_adam
    td = _batch([2, 0, 1, 1, 0, 2, 0, 1, 2, 2, 1, 0])
    for _ in range(3):
        for up in (fused, plain):
            torch.manual_seed(1)
            up.update(td.clone())
    for a, b in zip([*fused.actor_params, *fused.critic_params, fused.loss.log_alpha],
                    [*plain.actor_params, *plain.critic_params, plain.loss.log_alpha]):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-7)
    moved = any(not torch.equal(a, b) for a, b in zip(fused.actor_params, _updater(True).actor_params))
    assert moved  # the updates did something


def test_a_resumed_updater_keeps_its_kernel(fixed_noise):  # noqa: F811
    plain = _updater(False)
    td = _batch([2, 0, 1, 1, 0, 2, 0, 1, 2, 2, 1, 0])
    plain.update(td.clone())
    state = copy.deepcopy(plain.state_dict())  # written by the per-parameter Adam
    fused = _updater(True, copy.deepcopy(plain.loss))
    fused.load_state_dict(state)
    assert all(g["fused"] for g in fused.opt_actor.param_groups + fused.opt_critic.param_groups)
    fused.update(td.clone())
    assert fused.updates == 2


@pytest.mark.parametrize("kernel, fused", [("auto", True), ("fused", True), ("per_parameter", False)])
def test_the_config_picks_the_adam_kernel(kernel, fused):
    """loss.adam_kernel reaches the updater (per_parameter retraces runs trained before fused Adam)."""
    from fitrl.training.config import load_config
    from fitrl.training.factory import make_loss, make_networks, make_updater

    cfg = load_config("tiny", [f"loss.adam_kernel={kernel}"])
    actor, qs = make_networks(cfg, (5, 24), 10)
    up = make_updater(cfg, make_loss(cfg, actor, qs, num_tasks=4), seed=0)
    assert up.fused_adam is fused
    assert all(g.get("fused") is (True if fused else None) for opt in (up.opt_actor, up.opt_critic, up.opt_alpha)
               for g in opt.param_groups)
