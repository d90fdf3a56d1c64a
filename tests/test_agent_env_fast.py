"""The agent env's fast path (issue 18) equals the composed one, and its vectorised pieces equal the
per-row / torch forms they replace.

``make_agent_env(fused=True)`` (default) builds the state chain as one ``StateStack`` under an
``AgentCompose``; ``fused=False`` builds TorchRL's ``DTypeCastTransform`` + ``CatTensors`` +
``ObservationNorm`` + ``UnsqueezeTransform`` + ``CatFrames`` + ``TaskEncoding``. The seeded rollouts
here compare every leaf of every step, bit for bit.
"""

from dataclasses import replace

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import Compose, Transform
from torchrl.envs.utils import check_env_specs

from fitrl.envs import FitRange, PegInHoleEnv, SimConfig, VariationConfig, decompose_fit_range
from fitrl.envs.kinematics import rot_xyz, shift_moment
from fitrl.transforms.agent_env import AgentCompose, make_agent_env
from fitrl.transforms.controller import FVFCController, fvfc_increment, gains_from_action
from fitrl.transforms.state import StateStack
from fitrl.transforms.vision import VisionConfig, VisionFeatures

TASKS = decompose_fit_range(FitRange())


def _short_episodes(max_steps: int = 20) -> SimConfig:
    """Episodes that end inside the rollout, so auto-resets hit some slots and not others."""
    cfg = SimConfig()
    return replace(cfg, episode=replace(cfg.episode, max_steps=max_steps))


def _rollout(env, steps: int, seed: int) -> list[TensorDict]:
    """Seeded random gain actions, TorchRL's auto-reset, one queued task switch and one manual partial reset."""
    g = torch.Generator().manual_seed(seed)
    n, a_dim = env.batch_size[0], env.action_spec.shape[-1]
    td = env.reset()
    out = [td.clone()]
    for k in range(steps):
        td.set("action", torch.rand(n, a_dim, generator=g) * 2 - 1)
        if k == steps // 3:
            env.base_env.queue_reset(ids=[1], task_id=[3] * n, episode_seed=[77] * n)
        full, td = env.step_and_maybe_reset(td)
        out.append(full.clone())
        if k == 2 * steps // 3:
            td.set("_reset", torch.tensor([[True]] + [[False]] * (n - 1)))
            td = env.reset(td)
            out.append(td.clone())
    return out


def _assert_same(a: list[TensorDict], b: list[TensorDict]) -> None:
    assert len(a) == len(b)
    for t, (x, y) in enumerate(zip(a, b)):
        kx, ky = set(x.keys(True, True)), set(y.keys(True, True))
        assert kx == ky, (t, kx ^ ky)
        for key in kx:
            u, v = x.get(key), y.get(key)
            assert u.dtype == v.dtype and u.shape == v.shape, (t, key)
            assert torch.equal(u, v), (t, key, (u.double() - v.double()).abs().max().item())


@pytest.mark.parametrize("case", ["fvfc_realistic", "mdrl_no_encoding"])
def test_fused_equals_composed_over_seeded_rollout(case):
    def kw():  # a fresh controller per env: a transform has one parent
        if case == "fvfc_realistic":
            return dict(variation=VariationConfig.realistic(), vision="analytic")
        return dict(variation=VariationConfig.realistic(), vision="ground_truth", frames=3, task_encoding=False,
                    controller=FVFCController(mode="mdrl", m_per_px=1e-5, peg_height=5e-3))

    envs = [make_agent_env(TASKS, 4, config=_short_episodes(), seed=3, fused=f, **kw()) for f in (True, False)]
    assert isinstance(envs[0].transform, AgentCompose) and any(isinstance(t, StateStack) for t in envs[0].transform)
    assert not any(isinstance(t, StateStack) for t in envs[1].transform)
    runs = [_rollout(e, 60, seed=1) for e in envs]
    _assert_same(*runs)
    # the rollout had realistic variation: episodes ended (auto-reset), observations and rewards moved
    done = torch.stack([r["next", "done"] for r in runs[0][1:] if "next" in r.keys()])
    assert done.any(dim=0).all() and not done.all()
    rewards = torch.stack([r["next", "reward"] for r in runs[0][1:] if "next" in r.keys()])
    assert rewards.std() > 0


def test_fused_specs_equal_composed_and_pass_check_env_specs():
    fused, composed = (make_agent_env(TASKS, 3, vision="ground_truth", seed=0, fused=f) for f in (True, False))
    assert fused.observation_spec == composed.observation_spec
    assert fused.full_action_spec == composed.full_action_spec
    assert fused.full_done_spec == composed.full_done_spec
    check_env_specs(fused)
    assert isinstance(fused.transform.clone(), AgentCompose)


def test_step_input_is_left_as_given():
    """AgentCompose.inv copies only the root: the caller's action and nested entries stay untouched."""
    env = make_agent_env(TASKS, 2, vision="ground_truth", seed=0)
    td = env.reset()
    action = torch.full((2, 10), 0.5)
    td.set("action", action.clone())
    nested = {k: td.get(k).clone() for k in td.keys(True, True)}
    sub = td.get("force")
    out = env.step(td)
    assert torch.equal(out["action"], action)  # the policy's gains, not the flange increment
    assert out.get("force") is sub
    for k, v in nested.items():
        assert torch.equal(td.get(k), v), k


class _NestedInverse(Transform):
    """An inverse that writes a nested key: AgentCompose must fall back to Compose.inv's full copy."""

    def __init__(self):
        super().__init__(in_keys_inv=[("aux", "x")], out_keys_inv=[("aux", "x")])

    def _inv_apply_transform(self, x):
        return x + 1


def test_agent_compose_falls_back_for_nested_inverse_writes():
    td = TensorDict({"aux": {"x": torch.zeros(2, 1)}}, [2])
    out = AgentCompose(_NestedInverse()).inv(td)
    assert torch.equal(td["aux", "x"], torch.zeros(2, 1)) and torch.equal(out["aux", "x"], torch.ones(2, 1))
    assert AgentCompose(Compose(_NestedInverse())).inv(td)["aux", "x"].sum() == 2 and td["aux", "x"].sum() == 0


@pytest.mark.parametrize("mode,action_map", [("fvfc", "residual"), ("fvfc", "bounds"), ("mdrl", "residual"),
                                             ("constant", "residual")])
def test_controller_numpy_laws_equal_torch_laws(mode, action_map):
    """Eqs. 7–9, 14 on float32 ndarrays (the env's hot path) give the torch functions' numbers exactly."""
    g = torch.Generator().manual_seed(0)
    ctrl = FVFCController(mode=mode, action_map=action_map, m_per_px=1e-5, peg_height=5e-3)
    for _ in range(50):
        n = 8
        a = (torch.rand(n, max(ctrl.action_dim, 1), generator=g) * 2.4 - 1.2)  # some beyond ±1: clipped
        w = torch.randn(n, 6, generator=g) * torch.tensor([2, 2, 5, 0.2, 0.2, 0.2]) * 3  # some clamped
        v = torch.randn(n, 4, generator=g) * torch.tensor([40.0, 40.0, 3.0, 3.0])
        d = torch.rand(n, 1, generator=g) * 8e-3 - 1e-3  # outside [0, H] too: clamped
        k_t = gains_from_action(a, ctrl.k_hat, action_map, ctrl.residual_fraction, mode)
        k_np = gains_from_action(a.numpy(), ctrl.k_hat, action_map, ctrl.residual_fraction, mode)
        assert isinstance(k_np, np.ndarray) and k_np.dtype == np.float32
        assert torch.equal(k_t, torch.from_numpy(k_np))
        assert torch.equal(fvfc_increment(k_t, w, v, 1e-5), torch.from_numpy(fvfc_increment(k_np, w.numpy(), v.numpy(), 1e-5)))
        inc_t = ctrl.increment(k_t, w, v, d)
        inc_np = ctrl.increment(k_np, w.numpy(), v.numpy(), d.numpy())
        assert torch.equal(inc_t, torch.from_numpy(inc_np))
        td = TensorDict({"action": a, "force": {"wrench_p": w}, "vision": {"features": v},
                         "robot": {"depth_est": d}}, [n])
        assert torch.equal(ctrl.inv(td)["action"], inc_t)  # _inv_call's numpy path
        assert torch.equal(td["action"], a)  # inv wrote into its copy
        td64 = td.to(torch.float64)  # not float32: the torch path (constant mode: a float32 zero action)
        a64 = ctrl._policy_action(td64)
        k64 = gains_from_action(a64, ctrl.k_hat, action_map, ctrl.residual_fraction, mode)
        assert torch.equal(ctrl.inv(td64)["action"], ctrl.increment(k64, w.double(), v.double(), d.double()))
    bad = TensorDict({"action": torch.full((1, max(ctrl.action_dim, 1)), float("nan")), "force": {"wrench_p": w[:1]},
                      "vision": {"features": v[:1]}, "robot": {"depth_est": d[:1]}}, [1])
    if mode != "constant":
        with pytest.raises(ValueError, match="NaN"):
            ctrl.inv(bad)


def _measure_per_row(vis: VisionFeatures, exact, valid, rows, rngs, bias, last) -> tuple[np.ndarray, np.ndarray]:
    """The measurement model of VisionFeatures as one loop per row (the form before issue 18)."""
    c = vis.config
    sigma = np.array([c.noise_px, c.noise_px, c.noise_px * c.noise_deg_per_px, c.noise_px * c.noise_deg_per_px])
    cols = ([0, 3], [1, 2])
    out_valid = np.zeros((len(last), 2), dtype=bool)
    for k, i in enumerate(rows):
        z, u = rngs[i].standard_normal(4), rngs[i].random(2)
        meas = exact[k] + bias[i] + z * sigma
        if c.quantize:
            meas[:2] = np.round(meas[:2])
        ok = valid[k] & (u >= c.dropout) if c.dropout > 0 else valid[k].copy()
        for cam in range(2):
            if ok[cam]:
                last[i, cols[cam]] = meas[cols[cam]]
        out_valid[i] = ok
    return last, out_valid


@pytest.mark.parametrize("dropout,quantize", [(0.3, True), (0.0, False)])
def test_vectorised_vision_measurement_equals_per_row_loop(dropout, quantize):
    from fitrl.transforms.vision import _CAM_COLS, _rng_for

    assert [list(c) for c in _CAM_COLS] == [[0, 3], [1, 2]]
    vis = VisionFeatures(SimConfig().camera, VisionConfig(dropout=dropout, quantize=quantize, bias_source="seed"))
    n = 6
    vis._ensure_state(n)
    rng = np.random.default_rng(5)
    ref_rngs = {}
    for i in range(n):
        vis._rngs[i], ref_rngs[i] = _rng_for(100 + i), _rng_for(100 + i)
    vis._bias[:] = rng.uniform(-3, 3, (n, 4))
    last = np.zeros((n, 4))
    for step in range(40):
        rows = np.arange(n) if step % 3 else np.array([0, 2, 5])  # all rows, or a partial reset's rows
        exact = rng.normal(0, 30, (len(rows), 4))
        valid = rng.random((len(rows), 2)) > 0.2
        last, ref_valid = _measure_per_row(vis, exact, valid, rows, ref_rngs, vis._bias, last)
        before = vis._out_valid.copy()
        vis._measure(exact, valid, rows)
        assert np.array_equal(vis._last, last)
        expect = before.copy()
        expect[rows] = ref_valid[rows]
        assert np.array_equal(vis._out_valid, expect)


def test_kinematics_fast_forms_equal_reference():
    rng = np.random.default_rng(2)
    for _ in range(200):
        ang = rng.normal(0, 0.05, (8, 3))
        a, b, c = ang.T
        one, zero = np.ones(8), np.zeros(8)
        rx = np.stack([one, zero, zero, zero, np.cos(a), -np.sin(a), zero, np.sin(a), np.cos(a)], 1).reshape(8, 3, 3)
        ry = np.stack([np.cos(b), zero, np.sin(b), zero, one, zero, -np.sin(b), zero, np.cos(b)], 1).reshape(8, 3, 3)
        rz = np.stack([np.cos(c), -np.sin(c), zero, np.sin(c), np.cos(c), zero, zero, zero, one], 1).reshape(8, 3, 3)
        np.testing.assert_allclose(rot_xyz(ang), rx @ ry @ rz, rtol=0, atol=1e-15)
        m, f, p = rng.normal(0, 0.1, (8, 3)), rng.normal(0, 3, (8, 3)), rng.normal(0, 0.01, (8, 3))
        fixed = np.array([0.0, 0.0, 0.04])
        assert np.array_equal(shift_moment(m, f, fixed, p), m + np.cross(fixed - p, f))
        assert np.array_equal(shift_moment(m, f, p, fixed), m + np.cross(p - fixed, f))


def test_base_env_outputs_match_specs_and_do_not_alias_state():
    env = PegInHoleEnv(TASKS, num_envs=3, variation=VariationConfig.realistic(), seed=0)
    td = env.reset()
    for _ in range(3):
        td.set("action", torch.full((3, 6), -5e-5))
        td = env.step(td)
        nxt = td["next"]
        assert env.observation_spec.is_in(nxt.select(*env.observation_spec.keys(True, True)))
        assert nxt.device == env.device and nxt["sensor"].device == env.device
        cmd = env.cmd.copy()
        nxt["robot", "flange_pose"].add_(1.0)  # a consumer writing into its copy
        nxt["task_id"].add_(1)
        assert np.array_equal(env.cmd, cmd) and env.slot_task.max() < len(TASKS)
        td = env.step_mdp(td)
    weights = env.sim.peg_weight()
    assert np.array_equal(weights, np.array([c.peg_mass * 9.81 for c in env.sim.slot_cell]))


def test_fault_check_flags_non_finite_and_runaway_states():
    env = PegInHoleEnv(TASKS[:1], num_envs=3, seed=0)
    env.reset()
    pose = env.sim.peg_pose()
    err = np.zeros(3, dtype=bool)
    assert not env._faults(err, pose).any()
    bad = pose.copy()
    bad[1, 0] = np.nan  # a NaN pose counts as out of the cell
    bad[2, 2] = 6e-3  # 6 mm above the mouth: left the cell
    with pytest.warns(RuntimeWarning, match="peg left the cell: \\[1, 2\\]"):
        assert env._faults(err, bad).tolist() == [False, True, True]
    env.sim.qvel[0, 0] = np.inf
    with pytest.warns(RuntimeWarning, match="non-finite state: \\[0\\]"):
        assert env._faults(err, pose).tolist() == [True, False, False]
