import re
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

import fitrl.envs  # noqa: F401  (registers the gym id)
from fitrl.envs import FitRange, PegInHoleEnv, Task, VariationConfig, decompose_fit_range
from fitrl.envs.kinematics import peg_bottom_pose

TASKS = decompose_fit_range(FitRange())


def _descend(n):
    a = torch.zeros(n, 6)
    a[:, 2] = -5e-5
    return a


def test_check_env_specs_batched():
    env = PegInHoleEnv(TASKS, num_envs=4, seed=0)
    check_env_specs(env)


def test_check_env_specs_with_variation():
    env = PegInHoleEnv(TASKS, num_envs=2, seed=0, variation=VariationConfig.realistic())
    check_env_specs(env)


def test_gymnasium_check_env():
    env = gym.make("fitrl/PegInHole-v0", fit_mm=-0.01).unwrapped
    check_env(env, skip_render_check=True)


def _rollout(env, actions, seeds):
    n = env.num_envs
    td = env.reset(TensorDict({"episode_seed": torch.as_tensor(seeds)}, batch_size=[n]))
    out = [td["sensor", "wrench"].clone()]
    for a in actions:
        td.set("action", a[:n] if a.shape[0] >= n else a)
        td = env.step(td)["next"]
        out.append(torch.cat([td["sensor", "wrench"], td["privileged", "peg_pose"], td["reward"]], -1))
    return out


def test_batched_equals_separate_simulations():
    gen = torch.Generator().manual_seed(0)
    lim = torch.tensor([1e-4] * 3 + [3e-3] * 3)
    actions = [(torch.rand(3, 6, generator=gen) * 2 - 1) * lim + torch.tensor([0, 0, -5e-5, 0, 0, 0]) for _ in range(60)]
    seeds = [11, 22, 33]
    batched = PegInHoleEnv(TASKS[:3], num_envs=3, seed=0)
    rb = _rollout(batched, actions, seeds)
    for i in range(3):
        single = PegInHoleEnv([TASKS[i]], num_envs=1, seed=5)
        rs = _rollout(single, [a[i : i + 1] for a in actions], [seeds[i]])
        for t, (x, y) in enumerate(zip(rb, rs)):
            torch.testing.assert_close(x[i : i + 1], y, atol=1e-6, rtol=1e-5, msg=f"env {i} step {t}")


def test_same_seed_same_rollout_and_different_seed_differs():
    def run(seed):
        env = PegInHoleEnv(TASKS, num_envs=4, seed=seed, variation=VariationConfig.realistic())
        env.set_seed(seed)
        td = env.reset()
        obs = [td["robot", "flange_disp"].clone()]
        for _ in range(20):
            td.set("action", _descend(4))
            td = env.step(td)["next"]
            obs.append(td["sensor", "wrench"].clone())
        return torch.stack(obs[1:]), obs[0]

    a, a0 = run(3)
    b, b0 = run(3)
    c, _ = run(4)
    assert torch.equal(a, b) and torch.equal(a0, b0)
    assert not torch.allclose(a, c)


def test_partial_reset_only_resets_masked_rows_and_reassigns_task():
    env = PegInHoleEnv(TASKS, num_envs=4, seed=0)
    td = env.reset()
    for _ in range(5):
        td.set("action", _descend(4))
        td = env.step(td)["next"]
    before = td["robot", "flange_disp"].clone()
    steps_before = env.steps.copy()
    mask = torch.tensor([True, False, False, True]).unsqueeze(-1)
    td.set("_reset", mask)
    td.set("task_id", torch.tensor([2, 1, 2, 0]))
    td2 = env.reset(td)
    assert torch.equal(td2["robot", "flange_disp"][1:3], before[1:3])
    assert env.steps[1:3].tolist() == steps_before[1:3].tolist()
    assert torch.all(td2["robot", "flange_disp"][[0, 3]] == 0)
    assert td2["step_count"][[0, 3]].eq(0).all() and td2["step_count"][[1, 2]].eq(5).all()
    assert td2["task_id"].tolist() == [2, 1, 2, 0]
    assert td2["privileged", "fit_amount"][0].item() == pytest.approx(TASKS[2].fit)
    assert not td2["done"].any()


def test_truncation_at_t_max_and_step_count():
    tasks = [Task("hover", 0.02e-3, max_offset=0, max_tilt_deg=0)]
    env = PegInHoleEnv(tasks, num_envs=1, seed=0)
    td = env.reset()
    rewards = []
    for k in range(150):
        td.set("action", torch.zeros(1, 6))
        td = env.step(td)["next"]
        rewards.append(td["reward"].item())
    assert td["truncated"].item() and not td["terminated"].item()
    assert td["step_count"].item() == 150 and td["info", "failure_code"].item() == 3
    # a timeout is a failure (docs/method.md §2.2): paid k_f = −10 on its last step, on top of the step penalty
    assert rewards[-1] == pytest.approx(-10.05, abs=1e-3) and max(rewards[:-1]) > -1.0


def test_reward_of_a_successful_aligned_episode_is_near_the_papers_22():
    tasks = [Task("c", 0.02e-3, max_offset=0, max_tilt_deg=0)]
    env = PegInHoleEnv(tasks, num_envs=1, seed=0)
    td = env.reset()
    total = 0.0
    while True:
        td.set("action", _descend(1))
        td = env.step(td)["next"]
        total += td["reward"].item()
        if td["done"].item():
            break
    assert td["info", "success"].item()
    # 2/mm × 5 mm + 20 − 0.05 × ~104 steps ≈ 24.8
    assert 20 < total < 26


def test_no_axial_penalty_for_interference():
    env = PegInHoleEnv([Task("i", -0.03e-3, max_offset=0, max_tilt_deg=0)], num_envs=1, seed=0)
    td = env.reset()
    for _ in range(60):
        td.set("action", _descend(1))
        td = env.step(td)["next"]
    fz = td["sensor", "wrench_comp"][0, 2].item()
    assert fz > 2.0
    # progress 0.05 mm·2/mm = 0.1 minus step penalty; an F_z term would cost 0.2·2.5 = 0.5
    assert td["reward"].item() > -0.1


def test_bad_actions_and_tasks_raise_clear_errors():
    env = PegInHoleEnv(TASKS, num_envs=2, seed=0)
    td = env.reset()
    td.set("action", torch.full((2, 6), float("nan")))
    with pytest.raises(ValueError, match="non-finite"):
        env.step(td)
    with pytest.raises(ValueError, match="task_id 7 outside"):
        env.reset(TensorDict({"task_id": torch.tensor([7, 0])}, batch_size=[2]))
    with pytest.raises(ValueError, match="shape"):
        env._step(TensorDict({"action": torch.zeros(2, 5)}, batch_size=[2]))


def test_physics_fault_ends_only_that_episode():
    env = PegInHoleEnv(TASKS, num_envs=3, seed=0)
    td = env.reset()
    env.sim.qvel[1, 0] = float("nan")
    td.set("action", _descend(3))
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        nxt = env.step(td)["next"]
    assert any("physics fault" in str(x.message) for x in w)
    assert nxt["info", "physics_fault"].squeeze(-1).tolist() == [False, True, False]
    assert nxt["done"].squeeze(-1).tolist() == [False, True, False]
    assert torch.isfinite(nxt["sensor", "wrench"]).all()
    td2 = env.reset(TensorDict({"_reset": nxt["done"].clone()}, batch_size=[3]))
    td2.set("action", _descend(3))
    nxt2 = env.step(td2)["next"]
    assert not nxt2["info", "physics_fault"].any()



def _fault_warnings(env, td) -> tuple[list[str], TensorDict]:
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        nxt = env.step(td)["next"]
    return [str(x.message) for x in w if "physics fault" in str(x.message)], nxt


def test_a_fault_after_an_episode_ended_is_flagged_but_not_warned_about():
    """A batch steps on past an ended episode (``rollout_steps``): a fault there is not scored, so it must
    not warn; a running slot's fault still names only that slot, and a reset slot warns again."""
    env = PegInHoleEnv(TASKS, num_envs=3, seed=0)
    td = env.reset().set("action", _descend(3))
    env.sim.qvel[1, 0] = float("nan")
    said, nxt = _fault_warnings(env, td)
    assert said and nxt["done"].squeeze(-1).tolist() == [False, True, False]
    env.sim.qvel[1, 0] = float("nan")  # slot 1 ended: faulting again there is silent
    said, _ = _fault_warnings(env, td.set("action", _descend(3)))
    assert said == []
    out = env.sim.peg_pose().copy()
    out[1, 2] = 6e-3  # 6 mm above the mouth: slot 1 is still flagged, without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert env._faults(np.zeros(3, dtype=bool), out).tolist() == [False, True, False]
    env.sim.qvel[0, 0] = float("nan")  # a running slot: warned, and only it is named
    env.sim.qvel[1, 0] = float("nan")
    said, _ = _fault_warnings(env, td.set("action", _descend(3)))
    assert len(said) == 1 and re.findall(r"\[([\d, ]+)\]", said[0]) == ["0"]
    td = env.reset().set("action", _descend(3))  # a new episode in every slot
    env.sim.qvel[1, 0] = float("nan")
    said, _ = _fault_warnings(env, td)
    assert len(said) == 1 and re.findall(r"\[([\d, ]+)\]", said[0]) == ["1"]


def test_compensated_sensor_force_equals_contact_force_at_rest():
    """The F/T reading, gravity compensated, equals the summed contact force on the peg (quasi-static)."""
    env = PegInHoleEnv([Task("i", -0.02e-3, max_offset=0, max_tilt_deg=0)], num_envs=1, seed=0)
    td = env.reset()
    for _ in range(70):
        td.set("action", _descend(1))
        td = env.step(td)["next"]
    for _ in range(10):  # hold still: friction holds the peg, forces settle
        td.set("action", torch.zeros(1, 6))
        td = env.step(td)["next"]
    model, data = env.sim.models[0], env.sim.batch.get_data(0)
    mujoco.mj_forward(model, data)
    total = np.zeros(3)
    f6 = np.zeros(6)
    for k in range(data.ncon):
        c = data.contact[k]
        mujoco.mj_contactForce(model, data, k, f6)
        f_world = c.frame.reshape(3, 3).T @ f6[:3]
        sign = 1.0 if c.geom2 == env.sim.slot_cell[0].peg_geom_id else -1.0
        total += sign * f_world
    meas = td["sensor", "wrench_comp"][0, :3].numpy()
    np.testing.assert_allclose(meas, total, atol=0.03)
    assert total[2] > 0.5


def test_peg_pose_kinematics_match_mujoco():
    env = PegInHoleEnv(TASKS, num_envs=2, seed=1)
    td = env.reset()
    for _ in range(3):
        td.set("action", torch.tensor([[3e-5, -2e-5, -5e-5, 1e-3, -2e-3, 1e-3]] * 2))
        td = env.step(td)["next"]
    for i in range(2):
        model, data = env.sim.models[i], env.sim.batch.get_data(i)
        mujoco.mj_forward(model, data)
        site = data.site_xpos[env.sim.slot_cell[i].peg_bottom_site_id]
        pose = peg_bottom_pose(env.sim.qpos[i : i + 1], 5e-3, 5e-3)[0]
        np.testing.assert_allclose(pose[:3], site, atol=1e-12)


# ---- Gymnasium env: bad input and the action clip (issue 15) ----------------------------------
def test_gym_named_tasks_and_unknown_task():
    from fitrl.envs.gym_env import named_tasks
    from fitrl.envs.tasks import batch_groups

    env = gym.make("fitrl/PegInHole-v0", task="T2").unwrapped
    assert env.task == TASKS[1]
    g7 = gym.make("fitrl/PegInHole-v0", task="G7").unwrapped
    assert g7.task == batch_groups()[6]
    assert list(named_tasks()) == [f"T{i}" for i in range(1, 5)] + [f"G{i}" for i in range(1, 9)]
    with pytest.raises(ValueError, match=r"task='T9': unknown task; allowed: T1, T2, T3, T4, G1, .*G8"):
        gym.make("fitrl/PegInHole-v0", task="T9")
    with pytest.raises(ValueError, match=r"task='T1' and fit_mm=-0\.01: give one of them"):
        gym.make("fitrl/PegInHole-v0", task="T1", fit_mm=-0.01)
    with pytest.raises(ValueError, match=r"fit_mm=nan: expected a finite number"):
        gym.make("fitrl/PegInHole-v0", fit_mm=float("nan"))


@pytest.mark.parametrize("action", [np.zeros(3), np.zeros((1, 6)), np.zeros((2, 3)), np.zeros(7)])
def test_gym_wrong_action_shape_names_the_expected_shape(action):
    env = gym.make("fitrl/PegInHole-v0", fit_mm=-0.01).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=rf"action must have shape \(6,\) .*got shape {re.escape(str(action.shape))}"):
        env.step(action)


def test_gym_action_beyond_the_step_limit_is_clipped_with_one_warning():
    """A 1e6 m step moves the flange exactly as far as a step at the limit (1e-4 m): the clip is real."""
    big, at_limit = gym.make("fitrl/PegInHole-v0", fit_mm=-0.01).unwrapped, gym.make("fitrl/PegInHole-v0", fit_mm=-0.01).unwrapped
    big.reset(seed=3)
    at_limit.reset(seed=3)
    lim = big.action_space.high
    np.testing.assert_allclose(lim, [1e-4] * 3 + [np.deg2rad(0.2)] * 3, rtol=1e-6)
    a = np.array([0, 0, -1e6, 0, 0, 0], dtype=np.float32)
    with pytest.warns(UserWarning, match=r"action component 2 = -1e\+06 exceeds the step limit ±0\.0001 \(m\): .*clipped"):
        obs_big, *_ = big.step(a)
    obs_lim, *_ = at_limit.step(np.array([0, 0, -1e-4, 0, 0, 0], dtype=np.float32))
    np.testing.assert_allclose(obs_big[6:12], obs_lim[6:12], atol=1e-9)  # flange displacement
    np.testing.assert_allclose(obs_big[8], -1e-4, rtol=1e-5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per env: no second warning
        big.step(a)
        at_limit.step(lim)  # exactly at the limit: no warning
