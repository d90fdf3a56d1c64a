"""``fitrl.episodes.policy_env``: the controller, tasks, env and policy a saved actor's meta describes."""

from __future__ import annotations

import pytest
import torch

from fitrl.episodes import actor_policy, controller_from_meta, make_policy_env, policy_tasks
from fitrl.models.saved_actor import build_actor
from fitrl.training.config import load_config
from fitrl.training.factory import actor_meta, make_env, make_task_setup


def _meta(overrides=()):
    cfg = load_config("tiny", list(overrides))
    setup = make_task_setup(cfg)
    env = make_env(cfg, setup, num_envs=1, seed=0)
    return actor_meta(cfg, setup, env.observation_spec["observation"].shape[-2:], env.action_spec.shape[-1]), setup


def test_controller_and_tasks_are_those_of_the_meta():
    meta, setup = _meta(["controller.residual_fraction=0.3", "controller.action_map=bounds"])
    ctrl = controller_from_meta(meta)
    assert (ctrl.mode, ctrl.action_map, ctrl.residual_fraction) == (meta["controller"]["mode"], "bounds", 0.3)
    torch.testing.assert_close(ctrl.k_hat, torch.tensor(meta["controller"]["k_hat"], dtype=torch.float32))
    assert [t.name for t in policy_tasks(meta, "train")] == [t.name for t in setup.train]
    assert [(t.name, t.fit) for t in policy_tasks(meta, "eval")] == [(t.name, t.fit) for t in setup.eval]
    with pytest.raises(ValueError, match="which='test': expected 'train' or 'eval'"):
        policy_tasks(meta, "test")


def test_a_dr_actor_was_trained_on_the_whole_range_as_one_task():
    meta, setup = _meta(["algo=dr"])
    (whole,) = policy_tasks(meta, "train")
    assert whole.name == meta["train_tasks"][0]
    assert whole.interval == pytest.approx((meta["fit"]["range_mm"][0] * 1e-3, meta["fit"]["range_mm"][1] * 1e-3))
    assert len(policy_tasks(meta, "eval")) == len(setup.eval) > 1


def test_the_env_fits_the_actor_and_a_multi_task_actor_needs_its_task_list():
    meta, setup = _meta()
    assert meta["task_encoding"]
    env = make_policy_env(meta, setup.train, num_envs=2, seed=0)
    td = env.reset()
    assert list(td["observation"].shape[-2:]) == meta["obs_shape"]
    td = actor_policy(build_actor(meta), meta)(td)
    assert td["action"].shape == (2, meta["action_dim"]) and bool((td["action"].abs() <= 1).all())
    with pytest.raises(ValueError, match="needs its training task list"):
        make_policy_env(meta, setup.train[:1], num_envs=1, seed=0)
    wrong = dict(meta, obs_shape=[meta["obs_shape"][0], meta["obs_shape"][1] + 1])
    with pytest.raises(ValueError, match="does not match the actor's"):
        actor_policy(build_actor(meta), wrong)(env.reset())
