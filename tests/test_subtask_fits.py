"""``subtask_fits``: each subtask's one fit (docs/method.md §1) or a fresh fit inside its interval per reset."""

import numpy as np
import pytest

from fitrl.envs import FitRange, PegInHoleEnv, decompose_fit_range

TASKS = decompose_fit_range(FitRange())


def _fits_over_resets(env: PegInHoleEnv, resets: int) -> np.ndarray:
    out = []
    for _ in range(resets):
        env.reset()
        out.append(env.sim.slot_fit.copy())
    return np.array(out)  # [resets, N]


def test_fixed_keeps_each_task_at_its_own_fit():
    env = PegInHoleEnv(TASKS, num_envs=4, seed=0)
    fits = _fits_over_resets(env, 3)
    assert np.allclose(fits, [t.fit for t in TASKS])


def test_interval_draws_a_fresh_fit_inside_each_slot_task_interval():
    env = PegInHoleEnv(TASKS, num_envs=8, seed=0, subtask_fits="interval")
    fits = _fits_over_resets(env, 6)
    for slot in range(8):
        lo, hi = TASKS[env.slot_task[slot]].interval
        assert np.all((fits[:, slot] >= lo) & (fits[:, slot] <= hi)), (slot, fits[:, slot], lo, hi)
        assert len(np.unique(fits[:, slot])) == 6  # a new peg every episode
    # the reward and the observation see the drawn fit
    td = env.reset()
    assert np.allclose(td["privileged", "fit_amount"].numpy()[:, 0], env.sim.slot_fit, atol=1e-12)


def test_interval_fits_replay_from_the_episode_seed():
    a = PegInHoleEnv(TASKS, num_envs=4, seed=0, subtask_fits="interval")
    b = PegInHoleEnv(TASKS, num_envs=4, seed=99, subtask_fits="interval")
    a.reset()
    b.queue_reset(episode_seed=a.episode_seed.copy())
    b.reset()
    assert np.array_equal(a.sim.slot_fit, b.sim.slot_fit)


def test_bad_settings_are_refused_naming_the_value():
    with pytest.raises(ValueError, match=r"subtask_fits='range'; allowed: fixed, interval"):
        PegInHoleEnv(TASKS, subtask_fits="range")
    with pytest.raises(ValueError, match="give no fit_sampler"):
        PegInHoleEnv(TASKS, subtask_fits="interval", fit_sampler=lambda rng: 0.0)
    from dataclasses import replace

    with pytest.raises(ValueError, match=r"none for \['T1'\]"):
        PegInHoleEnv([replace(TASKS[0], interval=None)], subtask_fits="interval")


def test_config_key_is_validated_and_refused_for_dr():
    from fitrl.envs.peg_env import SUBTASK_FITS
    from fitrl.training.config import SUBTASK_FITS as CONFIG_CHOICES, ConfigError, load_config, validate_config

    assert CONFIG_CHOICES == SUBTASK_FITS  # the config module keeps its own copy (it imports no env code)

    validate_config(load_config("tiny", ["fit.subtask_fits=interval"]))
    with pytest.raises(ConfigError, match="fit.subtask_fits"):
        validate_config(load_config("tiny", ["fit.subtask_fits=nope"]))
    with pytest.raises(ConfigError, match="algo=dr draws them over the whole range"):
        validate_config(load_config("tiny", ["algo=dr", "fit.subtask_fits=interval"]))


def test_training_env_gets_the_setting():
    from fitrl.training.config import load_config
    from fitrl.training.factory import make_env, make_task_setup

    cfg = load_config("tiny", ["fit.subtask_fits=interval"])
    env = make_env(cfg, make_task_setup(cfg), num_envs=2, seed=0)
    assert env.base_env.subtask_fits == "interval"
