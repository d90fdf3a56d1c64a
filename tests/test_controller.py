"""FVFC / FBCC / MDRL controllers and the insertion-point force (Eqs. 5, 7–9, 14), measured in the simulator."""

import math

import mujoco
import numpy as np
import pytest
import torch

from fitrl.envs import Task
from fitrl.training.config import load_config
from fitrl.transforms.agent_env import make_agent_env
from fitrl.transforms.controller import (
    DEFAULT_K_HAT,
    DEFAULT_RESIDUAL_FRACTION,
    GAIN_HIGH,
    GAIN_LOW,
    FVFCController,
    check_gains,
    fvfc_increment,
    gains_from_action,
)


def _gains(**kw):
    g = DEFAULT_K_HAT.clone()
    names = ["k_Fx", "k_Fy", "k_Fz", "k_Mx", "k_My", "k_Mz", "k_Vx", "k_Vy", "k_Valpha", "k_Vbeta"]
    for k, v in kw.items():
        g[names.index(k)] = v
    return g


def _run(task, k_hat, steps, initial_error=None, seed=0):
    env = make_agent_env([task], 1, controller=FVFCController(mode="constant", k_hat=k_hat), vision="ground_truth",
                         seed=seed)
    if initial_error is not None:
        env.base_env.queue_reset(initial_error=initial_error)
    td = env.reset()
    rows = []
    for _ in range(steps):
        td["action"] = torch.zeros(1, 1)
        td = env.step(td)
        nxt = td["next"]
        rows.append((nxt["force", "wrench_p"][0].clone(), nxt["robot", "flange_pose"][0].clone(),
                     nxt["privileged", "depth"][0, 0].item(), nxt["done"].item()))
        if nxt["done"].item():
            break
        td = env.step_mdp(td)
    return rows, env


@pytest.mark.parametrize("action_map", ["residual", "bounds"])
def test_gains_never_leave_table2_bounds(action_map):
    a = torch.cat([torch.rand(512, 10) * 6 - 3, torch.full((1, 10), 1.0), torch.full((1, 10), -1.0)])
    k = gains_from_action(a, DEFAULT_K_HAT, action_map)
    assert torch.all(k >= GAIN_LOW - 1e-12) and torch.all(k <= GAIN_HIGH + 1e-12)
    zero = gains_from_action(torch.zeros(1, 10), DEFAULT_K_HAT, action_map)
    torch.testing.assert_close(zero[0], DEFAULT_K_HAT)
    if action_map == "bounds":
        torch.testing.assert_close(gains_from_action(torch.ones(1, 10), DEFAULT_K_HAT, "bounds")[0], GAIN_HIGH)
        torch.testing.assert_close(gains_from_action(-torch.ones(1, 10), DEFAULT_K_HAT, "bounds")[0], GAIN_LOW)


def test_mdrl_has_no_vision_terms_and_six_actions():
    k = gains_from_action(torch.ones(3, 6), DEFAULT_K_HAT, "residual", mode="mdrl")
    assert torch.all(k[:, 6:] == 0)
    assert FVFCController(mode="mdrl").action_dim == 6


def test_bad_controller_config_is_rejected():
    with pytest.raises(ValueError, match="k_Fz = 0.001 outside Table 2 bounds"):
        check_gains(_gains(k_Fz=1e-3))
    with pytest.raises(ValueError, match="unknown controller mode"):
        FVFCController(mode="pid")
    with pytest.raises(ValueError, match="camera scale"):
        FVFCController(m_per_px=0.0)


def test_control_law_signs():
    k = _gains(k_Fx=2e-5, k_Vx=0.05, k_Mx=0.02).unsqueeze(0)
    w = torch.tensor([[1.0, 0, 0, 0, 0, 0]])
    v = torch.tensor([[10.0, 0, 0, 0]])  # hole 10 px in +x of the peg
    inc = fvfc_increment(k, w, v, 1e-5)
    assert inc[0, 0].item() == pytest.approx(2e-5 * 1.0 + 0.05 * 1e-5 * 10.0, rel=1e-5)
    assert inc[0, 2].item() == pytest.approx(-5e-5 + DEFAULT_K_HAT[2].item() * 0.0, rel=1e-6)
    big = fvfc_increment(k, torch.tensor([[100.0, 0, 0, 10.0, 0, 0]]), v, 1e-5)
    assert big[0, 0].item() == pytest.approx(1e-4) and big[0, 3].item() == pytest.approx(math.radians(0.2))


def test_force_law_moves_peg_toward_hole_centre_and_lateral_force_falls():
    """k_V = 0: a peg offset 0.08 mm lands on the chamfer; with k_F,x > 0 the flange follows the contact
    force toward the centre, so the lateral force is smaller than with a stiff (k_F = 0) descent."""
    task = Task("c", 0.02e-3, max_offset=0, max_tilt_deg=0)
    init = [0.08e-3, 0, 0, 0, 0, 0]
    no_vision = dict(k_Vx=0.0, k_Vy=0.0, k_Valpha=0.0, k_Vbeta=0.0, k_Mx=0.0, k_My=0.0, k_Mz=0.0, k_Fz=0.0)
    stiff, _ = _run(task, _gains(k_Fx=0.0, k_Fy=0.0, **no_vision), 40, init)
    comp, _ = _run(task, _gains(k_Fx=4e-5, k_Fy=4e-5, **no_vision), 40, init)
    late = lambda rows: float(np.mean([abs(r[0][0].item()) for r in rows[-10:]]))  # noqa: E731
    assert late(stiff) > 0.2  # the chamfer keeps pressing a stiff peg sideways
    assert late(comp) < 0.1 * late(stiff)  # the force law removes the lateral force
    assert max(abs(r[0][0].item()) for r in comp) <= max(abs(r[0][0].item()) for r in stiff)
    assert comp[-1][1][0].item() < init[0] - 20e-6  # flange moved toward the centre (−x)
    assert stiff[-1][1][0].item() == pytest.approx(init[0], abs=1e-9)


def test_axial_stall_force_equals_dz_ref_over_kfz():
    """0.3 mm offset: the peg lands on the stiff top face and the axial channel stalls at |Δz_ref|/k_F,z."""
    task = Task("c", 0.02e-3, max_offset=0, max_tilt_deg=0)
    k_fz = 2e-5
    gains = _gains(k_Fz=k_fz, k_Fx=0.0, k_Fy=0.0, k_Vx=0.0, k_Vy=0.0, k_Valpha=0.0, k_Vbeta=0.0, k_Mx=0.0, k_My=0.0,
                   k_Mz=0.0)
    rows, _ = _run(task, gains, 80, [0.3e-3, 0, 0, 0, 0, 0])
    fz = np.array([r[0][2].item() for r in rows[-20:]])
    assert not rows[-1][3]
    assert np.mean(fz) == pytest.approx(5e-5 / k_fz, rel=0.10)


def test_insertion_point_wrench_matches_mujoco_contact_forces():
    """Eq. 5: F_P, M_P from the (unfiltered) sensor equal the summed contact wrench (mj_contactForce)
    about O_P during steady interference sliding with a tilted, offset peg."""
    task = Task("i", -0.02e-3, max_offset=0, max_tilt_deg=0)
    env = make_agent_env([task], 1, controller=FVFCController(mode="constant", k_hat=_gains(
        k_Vx=0.0, k_Vy=0.0, k_Valpha=0.0, k_Vbeta=0.0)), vision="ground_truth", force_window=1, seed=0)
    env.base_env.queue_reset(initial_error=[0.03e-3, -0.02e-3, 0, math.radians(0.2), 0, 0])
    td = env.reset()
    base = env.base_env
    checked = 0
    for _ in range(120):
        td["action"] = torch.zeros(1, 1)
        td = env.step(td)
        nxt = td["next"]
        depth = float(nxt["robot", "depth_est"][0, 0])
        if nxt["done"].item():
            break
        if 1.5e-3 < float(nxt["privileged", "depth"][0, 0]) < 4e-3 and checked < 5:
            meas = nxt["force", "wrench_p"][0].numpy()
            model, data = base.sim.models[0], base.sim.batch.get_data(0)
            mujoco.mj_forward(model, data)
            r = base.sim.peg_pose()[0]
            o_p = r[:3] + np.array([0, 0, 0.5 * depth])
            f_tot, m_tot, f6 = np.zeros(3), np.zeros(3), np.zeros(6)
            peg = base.sim.slot_cell[0].peg_geom_id
            for i in range(data.ncon):
                c = data.contact[i]
                mujoco.mj_contactForce(model, data, i, f6)
                f = c.frame.reshape(3, 3).T @ f6[:3] * (1.0 if c.geom2 == peg else -1.0)
                f_tot += f
                m_tot += np.cross(c.pos - o_p, f)
            assert f_tot[2] > 1.0
            np.testing.assert_allclose(meas[:3], f_tot, atol=0.05)
            np.testing.assert_allclose(meas[3:], m_tot, atol=2e-3)
            checked += 1
        td = env.step_mdp(td)
    assert checked == 5


def test_fvfc_modes_stay_fvfc_controllers_and_mode_fbcc_builds_the_fbcc_transform():
    """``FVFCController(mode=...)`` keeps every FVFC mode (also through deepcopy, as TorchRL clones
    transforms); ``mode="fbcc"`` builds :class:`fitrl.transforms.fbcc.FBCCController` with its own gains."""
    import copy

    from fitrl.transforms.controller import MODES
    from fitrl.transforms.fbcc import FBCC_PRIOR, FBCCController

    for mode in MODES:
        c = FVFCController(mode=mode)
        d = copy.deepcopy(c)
        assert type(c) is FVFCController and type(d) is FVFCController and d.mode == mode
        torch.testing.assert_close(d.k_hat, DEFAULT_K_HAT)
    f = FVFCController(mode="fbcc", k_hat=FBCC_PRIOR, action_map="bounds", peg_height=5e-3)
    assert type(f) is FBCCController and type(copy.deepcopy(f)) is FBCCController
    torch.testing.assert_close(f.k_hat, FBCC_PRIOR)
    with pytest.raises(ValueError, match="allowed: fvfc, mdrl, constant, fbcc"):
        FVFCController(mode="pid")


@pytest.mark.parametrize("name", ["default", "paper", "quick", "tiny"])
def test_default_residual_fraction_is_the_trained_configs_one(name):
    """``make_agent_env`` without a controller (and ``FVFCController()``) maps actions as the training
    configs do: Eq. 14's residual share is ``controller.residual_fraction`` of every shipped config."""
    assert float(load_config(name).controller.residual_fraction) == DEFAULT_RESIDUAL_FRACTION
    env = make_agent_env([Task("T", 2e-5)], 1, seed=0)
    ctrl = next(t for t in env.transform.transforms if isinstance(t, FVFCController))
    assert ctrl.residual_fraction == DEFAULT_RESIDUAL_FRACTION == FVFCController().residual_fraction
    a = torch.ones(1, 10)  # the full residual: k̂ + r · (hi − lo) / 2, clipped to Table 2
    expected = torch.minimum(DEFAULT_K_HAT + DEFAULT_RESIDUAL_FRACTION * 0.5 * (GAIN_HIGH - GAIN_LOW), GAIN_HIGH)
    torch.testing.assert_close(gains_from_action(a, DEFAULT_K_HAT)[0], expected)
    torch.testing.assert_close(ctrl.gains(a)[0], expected)
