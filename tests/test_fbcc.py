"""FBCC after [9] (fitrl.transforms.fbcc): the contact-feature law's signs, the simulator's contact moment
that it reads, the moment path's effect on the peg, the tuned gains file and the method wiring."""

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from fitrl.episodes.rollout import rollout_steps, zero_policy
from fitrl.envs import Task, VariationConfig
from fitrl.transforms.agent_env import make_agent_env
from fitrl.transforms.controller import DEFAULT_FBCC, GAIN_HIGH, GAIN_LOW, GAIN_NAMES, FVFCController
from fitrl.transforms.fbcc import (
    FBCC_GAIN_NAMES,
    FBCC_HIGH,
    FBCC_LOW,
    FBCC_PRIOR,
    FBCCController,
    check_fbcc_gains,
    fbcc_increment,
)
from fitrl.transforms.methods import TUNED_BASELINES, load_gains_file, method_spec, tuned_gains

CLEARANCE = Task("c", 0.01e-3, max_offset=0, max_tilt_deg=0)


def _gains(**kw) -> torch.Tensor:
    g = FBCC_PRIOR.clone()
    for k, v in kw.items():
        g[FBCC_GAIN_NAMES.index(k)] = v
    return g


def _wrench(fx=0.0, fy=0.0, fz=0.0, mx=0.0, my=0.0, mz=0.0) -> torch.Tensor:
    return torch.tensor([[fx, fy, fz, mx, my, mz]])


def _step(ctrl: FBCCController, wrench: torch.Tensor, depth: float = 0.0) -> torch.Tensor:
    td = TensorDict({"action": torch.zeros(1, 1), ("force", "wrench_p"): wrench,
                     ("robot", "depth_est"): torch.tensor([[depth]])}, batch_size=[1])
    return ctrl.inv(td)["action"][0]


# -- the law's signs on synthetic wrenches -----------------------------------------------------------

@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_rim_moment_drives_a_correction_toward_the_hole(axis, sign):
    """A landing offset s in +x puts the contact on the peg's +x rim: M_y = −ρ_x·F_z < 0, and the law
    moves −x; an offset in +y gives M_x = ρ_y·F_z > 0 and a −y move (cross-coupled moment → translation)."""
    g = _gains(k_Fx=0.0, k_Fy=0.0, k_Mx=0.0, k_My=0.0, k_Mz=0.0, k_Cx=0.02, k_Cy=0.02)
    ctrl = FBCCController(g, max_rotation_deg=0.2)
    rho, fz = sign * 3e-3, 2.0  # contact point 3 mm on the offset side
    w = _wrench(fz=fz, my=-rho * fz) if axis == "x" else _wrench(fz=fz, mx=rho * fz)
    inc = _step(ctrl, w)
    i, j = (0, 1) if axis == "x" else (1, 0)
    assert inc[i].item() == pytest.approx(-sign * 0.02 * 3e-3, rel=1e-5)  # −k_C·ρ: toward the hole
    assert inc[j].item() == pytest.approx(0.0, abs=1e-12)
    assert inc[2].item() == pytest.approx(-5e-5 + g[2].item() * fz, rel=1e-5)


def test_feature_term_needs_contact_and_the_search_phase():
    g = _gains(k_Fx=0.0, k_Fy=0.0, k_Mx=0.0, k_My=0.0, k_Mz=0.0, k_Cx=0.02, d_ins=0.3e-3)
    inc = lambda w, d=0.0: fbcc_increment(g.unsqueeze(0), w, torch.tensor([d]))[0]  # noqa: E731
    assert inc(_wrench(fz=0.2, my=-0.6e-3))[0].item() == 0.0  # below F_c = 0.3 N: no contact, no feature
    half = inc(_wrench(fz=0.45, my=-0.45e-3 * 3))[0].item()  # c = 0.5 on the ramp F_c..2F_c
    assert half == pytest.approx(-0.5 * 0.02 * 3e-3, rel=1e-4)
    # 1 mm of flange travel at F_z = 4 N is 0.8 mm of cup compression: still on the rim, still searching
    assert inc(_wrench(fz=4.0, my=-12e-3), d=1.0e-3)[0].item() < 0
    # 1 mm at F_z = 0.5 N: the peg is in the hole; the moment now comes from the walls, no feature term
    assert inc(_wrench(fz=0.5, my=-1.5e-3), d=1.0e-3)[0].item() == 0.0


def test_feature_estimate_is_bounded_and_the_increment_clamped():
    g = _gains(k_Cx=0.06, k_Cy=0.06)
    inc = fbcc_increment(g.unsqueeze(0), _wrench(fz=0.6, mx=1.0, my=-1.0), torch.zeros(1))[0]
    assert abs(inc[0].item()) <= 1e-4 + 1e-12 and abs(inc[1].item()) <= 1e-4 + 1e-12
    assert abs(inc[3].item()) == pytest.approx(math.radians(0.2))  # k_M·1 Nm clamped to 0.2°


def test_angular_and_force_compliance_follow_their_gains():
    g = _gains(k_Fx=2e-5, k_Fy=-1e-5, k_Mx=0.02, k_My=-0.01, k_Mz=0.03, k_Cx=0.0, k_Cy=0.0)
    inc = fbcc_increment(g.unsqueeze(0), _wrench(fx=1.0, fy=1.0, fz=0.0, mx=1e-3, my=1e-3, mz=1e-3),
                         torch.tensor([2e-3]))[0]
    expect = [2e-5, -1e-5, -5e-5, 0.02e-3, -0.01e-3, 0.03e-3]
    assert inc.tolist() == pytest.approx(expect, rel=1e-5)


def test_increment_reaches_the_flange_with_the_lever():
    """Δp_R = Δp_P + (l·Δβ, −l·Δα, 0), l = peg height − depth/2 (as the FVFC's)."""
    g = _gains(k_Fx=0.0, k_Fy=0.0, k_Mx=0.01, k_My=0.01, k_Mz=0.0, k_Cx=0.0, k_Cy=0.0, d_ins=0.05e-3)
    ctrl = FBCCController(g, peg_height=5e-3)
    out = _step(ctrl, _wrench(mx=1e-3, my=2e-3), depth=2e-3)
    lever = 5e-3 - 1e-3
    assert out[0].item() == pytest.approx(lever * 0.01 * 2e-3, rel=1e-5)
    assert out[1].item() == pytest.approx(-lever * 0.01 * 1e-3, rel=1e-5)


def test_bad_gains_are_rejected_by_name():
    with pytest.raises(ValueError, match=r"k_Cx = 0.5 outside its range \[-0.01, 0.06\]"):
        check_fbcc_gains(_gains(k_Cx=0.5))
    with pytest.raises(ValueError, match="d_ins"):
        check_fbcc_gains(_gains(d_ins=-1e-3))
    with pytest.raises(ValueError, match="must have 9 entries"):
        check_fbcc_gains(torch.zeros(10))
    with pytest.raises(ValueError, match="f_contact=0"):
        FBCCController(f_contact=0.0)


def test_force_and_moment_bounds_are_table2s():
    """k_F, k_M keep Table 2's bounds (same names and order as the FVFC's), k_C,x,y those of k_V,x,y."""
    assert FBCC_GAIN_NAMES[:6] == GAIN_NAMES[:6]
    assert torch.equal(FBCC_LOW[:8], GAIN_LOW[:8]) and torch.equal(FBCC_HIGH[:8], GAIN_HIGH[:8])


# -- the contact physics the law reads ---------------------------------------------------------------

def _landing_moment(offset):
    """Rigid descent (old FBCC gains with no lateral/angular terms) onto the top face; mean F_P, M_P
    once F_z > 1 N."""
    g = DEFAULT_FBCC.clone()
    g[0:2] = 0.0
    g[3:6] = 0.0
    env = make_agent_env([CLEARANCE], 1, controller=FVFCController(mode="constant", k_hat=g), vision="ground_truth",
                         seed=0)
    env.base_env.queue_reset(initial_error=[*offset, 0, 0, 0, 0])
    rows = []
    for s in rollout_steps(env, zero_policy(1), max_steps=25):
        w = s.td["next", "force", "wrench_p"][0].numpy()
        if w[2] > 1.0:
            rows.append(w)
    return np.mean(rows, axis=0)


@pytest.mark.parametrize("offset, axis, sign", [((0.3e-3, 0), 4, -1), ((-0.3e-3, 0), 4, 1),
                                                 ((0, 0.3e-3), 3, 1), ((0, -0.3e-3), 3, -1)])
def test_offset_landing_moment_sign_in_the_simulator(offset, axis, sign):
    """Measured: +x offset → M_y < 0, +y → M_x > 0 (the signs the law's Eq. F2 assumes). Levers |M|/F_z
    measured: 2.8 / 2.2 mm (±x), 1.5 / 0.7 mm (±y); the irregular hexagon couples some cross moment."""
    w = _landing_moment(offset)
    lever = w[axis] / w[2]
    assert np.sign(lever) == sign and abs(lever) > 0.4e-3, w
    assert abs(w[7 - axis]) < 0.5 * abs(w[axis]), w  # the offset's own axis dominates


def test_moment_path_moves_the_peg_to_the_hole_axis():
    """From 0.3 mm off (outside the 0.1 mm chamfer) the feature term walks the peg onto the hole axis and
    in; without it (k_C = 0) the peg stays on the top face until F_z trips."""
    g = _gains(k_Fz=2e-5)
    out = {}
    for name, gains in (("feature", g), ("no_feature", _gains(k_Fz=2e-5, k_Cx=0.0, k_Cy=0.0))):
        env = make_agent_env([CLEARANCE], 2, controller=FBCCController(gains), vision="ground_truth", seed=0)
        env.base_env.queue_reset(initial_error=[[0.3e-3, 0, 0, 0, 0, 0], [0, -0.3e-3, 0, 0, 0, 0]])
        # 30 steps sufficed from v0's 0.2 mm start gap and 35 in the first calibrated cell (impratio 1); with the
        # calibrated cell's harder friction (impratio 67) the peg creeps off the face no longer and the walk along
        # y, whose lever is the shorter (0.7-1.5 mm), takes 60-100 steps (measured: on the face at 60, 9 µm off
        # axis and 0.92 mm deep at 100); the cell's start gap adds its 50 µm steps before the landing
        extra = int(round((env.base_env.config.episode.start_gap - 0.2e-3) / 5e-5))
        for s in rollout_steps(env, zero_policy(1), max_steps=100 + extra):
            pass
        out[name] = (s.td["next", "privileged", "peg_pose"][:, :2].abs().max(1).values.numpy(),
                     s.td["next", "privileged", "depth"][:, 0].numpy())
    lat, depth = out["feature"]
    assert np.all(lat < 0.03e-3) and np.all(depth > 0.5e-3), out
    lat0, depth0 = out["no_feature"]
    assert np.all(lat0 > 0.25e-3) and np.all(depth0 < 0.05e-3), out


def test_fbcc_beats_the_old_fbcc_from_a_0p2_mm_offset():
    """8 seeded starts 0.2 mm off in 8 directions, clearance fit, ±0.2° tilt, no variation: the tuned
    FBCC inserts more often than fitrl's old FBCC (FVFC-CP with k_V = 0), which has no lateral cue."""
    rng = np.random.default_rng(3)
    ang = np.arange(8) * np.pi / 4
    err = np.zeros((8, 6))
    err[:, 0], err[:, 1] = 0.2e-3 * np.cos(ang), 0.2e-3 * np.sin(ang)
    err[:, 3:5] = np.radians(rng.uniform(-0.2, 0.2, size=(8, 2)))
    wins = {}
    for name, ctrl in (("new", method_spec("fbcc").make_controller()),
                       ("old", FVFCController(mode="constant", k_hat=DEFAULT_FBCC))):
        env = make_agent_env([CLEARANCE], 8, controller=ctrl, vision="analytic", variation=VariationConfig.none(),
                             seed=0)
        env.base_env.queue_reset(initial_error=err)
        success = np.zeros(8, dtype=bool)
        for s in rollout_steps(env, zero_policy(1)):
            success[s.ended] = s.td["next", "info", "success"][:, 0].numpy()[s.ended]
        wins[name] = int(success.sum())
    assert wins["new"] >= 6 and wins["new"] >= wins["old"] + 4, wins


# -- tuned gains and the method catalogue ------------------------------------------------------------

def test_tuned_gains_file_ships_in_bounds_with_its_budget():
    data = load_gains_file("fbcc")
    assert list(data["gains"]) == list(FBCC_GAIN_NAMES)
    g = tuned_gains("fbcc")
    assert torch.all(g >= FBCC_LOW - 1e-12) and torch.all(g <= FBCC_HIGH + 1e-12)
    b = data["search"]
    assert b["evaluated_sets"] >= 2 and b["trials_per_set"] >= 1 and b["episodes"] > 0


def test_missing_or_unknown_gains_file_names_the_baseline(tmp_path, monkeypatch):
    (tmp_path / "default.yaml").write_text("seed: 0\n")
    monkeypatch.setenv("FITRL_CONFIG_DIR", str(tmp_path))
    with pytest.raises(FileNotFoundError, match=r"baseline='fbcc' has no tuned gains file .*gains/fbcc.yaml"):
        method_spec("fbcc")
    with pytest.raises(ValueError, match=r"baseline='mdrl': no tuned gains are defined"):
        tuned_gains("mdrl")
    (tmp_path / "gains").mkdir()
    (tmp_path / "gains" / "fbcc.yaml").write_text("gains: {k_Fx: 0.0}\n")
    with pytest.raises(ValueError, match="expected 'gains' with exactly"):
        tuned_gains("fbcc")
    assert set(TUNED_BASELINES) == {"fvfc-cp", "fbcc"}


def test_method_fbcc_builds_the_fbcc_transform_with_fvfc_key_conventions():
    spec = method_spec("fbcc")
    assert spec.controller_mode == "fbcc" and not spec.learned
    ctrl = FVFCController(mode="fbcc", k_hat=spec.k_hat, m_per_px=1e-5, peg_height=5e-3)  # as the evaluator builds it
    assert isinstance(ctrl, FBCCController)
    torch.testing.assert_close(ctrl.k_hat, spec.k_hat)
    env = make_agent_env([CLEARANCE], 2, controller=ctrl, vision="analytic", seed=0)
    ref = make_agent_env([CLEARANCE], 2, controller=method_spec("fvfc-cp").make_controller(), vision="analytic", seed=0)
    td = env.reset()
    assert env.action_spec.shape == ref.action_spec.shape == torch.Size([2, 1])
    assert td["observation"].shape == ref.reset()["observation"].shape
    gains = td["controller", "gains"]
    assert gains.shape == (2, 10) and torch.all(gains[:, 6:] == 0)  # FVFC layout, k_V = 0
    torch.testing.assert_close(gains[0, :6], spec.k_hat[:6])
    nxt = env.step(zero_policy(1)(td))["next"]
    assert nxt["controller", "phase"].shape == (2, 1) and nxt["controller", "feature_error"].shape == (2, 2)
