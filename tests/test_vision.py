"""Vision features V_P (docs/method.md §3.3, Eq. 6): analytic projection, occlusion, the seeded camera
error model of the transform, specs, and the rendered path against the analytic one."""

import json

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from fitrl.envs import FitRange, PegInHoleEnv, SimConfig, VariationConfig, decompose_fit_range
from fitrl.envs.config import CameraConfig
from fitrl.envs.model_builder import build_cell
from fitrl.envs.vision import AnalyticVision, PinholeCamera, camera_pair
from fitrl.transforms.vision import VisionConfig, VisionFeatures

S = 100.0 * 1e3  # px per metre at the default 100 px/mm
TASKS = decompose_fit_range(FitRange())


def _truth(pose):
    return np.stack([-pose[:, 0] * S, -pose[:, 1] * S, -np.degrees(pose[:, 3]), -np.degrees(pose[:, 4])], axis=1)


def _poses(rng, n, z_lo, z_hi, off=0.3e-3, tilt=0.5):
    return np.concatenate([rng.uniform(-off, off, (n, 2)), rng.uniform(z_lo, z_hi, (n, 1)),
                           np.radians(rng.uniform(-tilt, tilt, (n, 3)))], axis=1)


@pytest.fixture(scope="module")
def cell():
    return build_cell(SimConfig())


def test_cameras_scale_and_model_agree(cell):
    cfg = SimConfig().camera
    for from_cfg, from_model in zip(camera_pair(cfg), camera_pair(cfg, cell.model)):
        assert from_cfg.scale_at(np.zeros(3)) == pytest.approx(S, rel=1e-9)  # px/mm at the hole axis
        assert from_model.scale_at(np.zeros(3)) == pytest.approx(S, rel=1e-6)
        np.testing.assert_allclose(from_cfg.axes, from_model.axes, atol=1e-12)
        np.testing.assert_allclose(from_cfg.pos, from_model.pos, atol=1e-12)
    u, v, _ = camera_pair(cfg)[0].project(np.array([1e-3, 0.0, cfg.elevation]))  # cam1: image right = +x
    assert u == pytest.approx(cfg.width / 2 + 100.0) and v == pytest.approx(cfg.height / 2)


def test_analytic_equals_ground_truth_above_mouth(cell):
    vis = AnalyticVision.from_config(SimConfig(), cell.model)
    pose = _poses(np.random.default_rng(0), 200, 0.02e-3, 1.5e-3)
    res = vis.features(pose)
    assert res.valid.all() and res.bottom_visible.all()
    err = np.abs(res.features - _truth(pose))
    assert err[:, :2].max() < 0.5 and err[:, 2:].max() < 0.05


def test_env_vision_matches_vision_gt_noise_free():
    base = PegInHoleEnv(TASKS, num_envs=4, seed=3)
    env = TransformedEnv(base, VisionFeatures.from_variation(VariationConfig.none(), base.config.camera))
    td = env.rollout(4, break_when_any_done=False)
    feats, gt = td["next", "vision", "features"].numpy(), td["next", "privileged", "vision_gt"].numpy()
    above = td["next", "privileged", "peg_pose"][..., 2].numpy() > 0
    assert above.any() and td["next", "vision", "valid"].all()
    np.testing.assert_array_less(np.abs(feats - gt)[above][:, :2], 0.5)
    np.testing.assert_array_less(np.abs(feats - gt)[above][:, 2:], 0.05)


def test_occluded_peg_uses_visible_silhouette(cell):
    vis = AnalyticVision.from_config(SimConfig(), cell.model)
    pose = _poses(np.random.default_rng(1), 100, -3e-3, -0.02e-3)
    res = vis.features(pose)
    assert res.valid.all() and not res.bottom_visible.any()
    depth, a, b = -pose[:, 2], pose[:, 3], pose[:, 4]
    # the axis where it crosses the hole-mouth plane (the bottom edge is hidden), same angles
    x_m, y_m = pose[:, 0] + depth * np.tan(b) / np.cos(a), pose[:, 1] - depth * np.tan(a)
    np.testing.assert_allclose(res.features[:, 0], -x_m * S, atol=0.5)
    np.testing.assert_allclose(res.features[:, 1], -y_m * S, atol=0.5)
    np.testing.assert_allclose(res.features[:, 2:], _truth(pose)[:, 2:], atol=0.05)
    # nothing left above the mouth, or the peg bottom above the view: invalid, features zero
    gone = vis.features(np.array([[0, 0, -4.95e-3, 0, 0, 0], [0, 0, 5e-3, 0, 0, 0], [2e-3, 0, 2e-4, 0, 0, 0]]))
    assert not gone.valid[:2].any() and not gone.valid[2, 0] and gone.valid[2, 1]
    assert np.all(gone.features[:2] == 0)


def _rollout(env, steps=6):
    """Zero-action rollout from a reset; the env's own seed draws the episode seeds (a forced
    "episode_seed" reset input does not pass through a TransformedEnv: it keeps only reset keys
    and state-spec keys)."""
    td = env.reset()
    out = [(td["vision", "features"].clone(), td["vision", "valid_cam"].clone())]
    for _ in range(steps):
        td["action"] = torch.zeros(env.batch_size[0], 6)
        td = env.step(td)["next"]
        out.append((td["vision", "features"].clone(), td["vision", "valid_cam"].clone()))
    return torch.stack([f for f, _ in out]), torch.stack([v for _, v in out])


def _env(seed, cfg, n=3, var=None):
    base = PegInHoleEnv(TASKS, num_envs=n, seed=seed, variation=var or VariationConfig.realistic())
    return TransformedEnv(base, VisionFeatures(base.config.camera, cfg))


def test_noise_dropout_bias_are_seeded_and_held():
    cfg = VisionConfig(dropout=0.5)
    f1, v1 = _rollout(_env(7, cfg))
    f2, v2 = _rollout(_env(7, cfg))
    assert torch.equal(f1, f2) and torch.equal(v1, v2)  # same episode seeds → same features
    f3, _ = _rollout(_env(8, cfg))
    assert not torch.equal(f1, f3)
    assert (~v1).any() and v1.any()  # some detections dropped, some kept
    assert torch.equal(f1[..., :2], f1[..., :2].round())  # quantised pixels
    for cam, cols in ((0, [0, 3]), (1, [1, 2])):
        lost = ~v1[..., cam]
        prev = torch.cat([torch.zeros_like(f1[:1]), f1[:-1]])  # held value (zero at episode start)
        assert torch.equal(f1[..., cols][lost], prev[..., cols][lost])
    # the transform alone: the same (pose, episode seed) stream gives the same features
    pose = torch.tensor([[1e-4, -1e-4, 2e-4, 0.0, 0.0, 0.0]] * 2)
    runs = []
    for _ in range(2):
        t = VisionFeatures(CameraConfig(), VisionConfig(bias_source="seed"))
        td = TensorDict({"privileged": {"peg_pose": pose}, "episode_seed": torch.tensor([3, 4])}, batch_size=[2])
        runs.append(torch.stack([t._reset(td.clone(), td.clone())["vision", "features"]]
                                + [t._call(td.clone())["vision", "features"] for _ in range(5)]))
    assert torch.equal(runs[0], runs[1]) and not torch.equal(runs[0][:, 0], runs[0][:, 1])


def test_dropout_one_is_always_invalid_and_bias_from_env():
    f, v = _rollout(_env(0, VisionConfig(dropout=1.0), n=2), steps=2)
    assert not v.any() and torch.all(f == 0)
    # bias only: features − exact is the env's drawn camera bias (mm → px with the scale), per episode
    env = _env(0, VisionConfig(noise_px=0.0, quantize=False, dropout=0.0, bias_source="env"), n=2)
    td = env.reset()
    base = env.base_env
    exact = AnalyticVision.from_config(base.config).features(td["privileged", "peg_pose"].double().numpy()).features
    bias = np.array([v.camera_bias for v in base.episode_variation]) * np.array([100.0, 100.0, 1.0, 1.0])
    assert np.abs(bias).max() > 0
    np.testing.assert_allclose(td["vision", "features"].numpy() - exact, bias, atol=1e-4)


def test_seed_bias_in_range_and_partial_reset_leaves_other_rows():
    cfg = VisionConfig(noise_px=1.0, quantize=False, dropout=0.3, bias_source="seed")
    a, b = _env(2, cfg, var=VariationConfig.none()), _env(2, cfg, var=VariationConfig.none())
    ta, tb = a.reset(), b.reset()
    exact = AnalyticVision.from_config(a.base_env.config).features(ta["privileged", "peg_pose"].double().numpy())
    d = np.abs(ta["vision", "features"].numpy() - exact.features)[ta["vision", "valid_cam"].numpy()[:, [0, 1, 1, 0]]]
    assert d.max() > 0 and d.max() < 3.0 + 5.0  # bias ±3 px / ±0.2° plus noise
    for k in range(4):
        ta["action"] = tb["action"] = torch.zeros(3, 6)
        ta, tb = a.step(ta)["next"], b.step(tb)["next"]
        if k == 1:  # partial reset of row 0 in env a only
            ta.set("_reset", torch.tensor([[True], [False], [False]]))
            ta = a.reset(ta)
            assert ta["episode_seed"][0] != tb["episode_seed"][0]
        assert torch.equal(ta["vision", "features"][1:], tb["vision", "features"][1:])
        assert torch.equal(ta["vision", "valid_cam"][1:], tb["vision", "valid_cam"][1:])


def test_check_env_specs_and_bad_input():
    base = PegInHoleEnv(TASKS, num_envs=2, seed=0, variation=VariationConfig.realistic())
    env = TransformedEnv(base, VisionFeatures.from_variation(base.variation, base.config.camera))
    check_env_specs(env)
    spec = env.observation_spec
    assert spec["vision", "features"].shape == (2, 4) and spec["vision", "valid"].dtype == torch.bool
    assert spec["vision", "valid"].shape == (2, 1) and spec["vision", "valid_cam"].shape == (2, 2)
    with pytest.raises(ValueError, match="scale"):
        CameraConfig(scale_px_per_mm=0.0)
    with pytest.raises(ValueError, match="scale"):
        VisionFeatures(SimpleNamespace(scale_px_per_mm=-1.0))
    bad = CameraConfig()
    object.__setattr__(bad, "scale_px_per_mm", 0.0)
    with pytest.raises(ValueError, match="scale"):
        PinholeCamera.from_config(bad, "cam1")
    with pytest.raises(ValueError, match="dropout"):
        VisionConfig(dropout=1.5)
    with pytest.raises(ValueError, match="mode"):
        VisionConfig(mode="stereo")
    assert VisionConfig.from_variation(VariationConfig.none()) == VisionConfig.none()


def test_rendered_matches_analytic(tmp_path):
    from fitrl.evaluation.vision_check import run_vision_check

    r = run_vision_check(poses=6, seed=1, out_dir=str(tmp_path))
    assert r["detection_rate"] >= 0.8
    assert r["median_px"] <= 2.0 and r["median_deg"] <= 0.5
    assert r["above_mouth_poses"] > 0 and r["occluded_poses"] > 0
    assert len(r["images"]) == 4 and all((tmp_path / p.split("/")[-1]).exists() for p in r["images"])


def test_rendered_mode_transform_and_cli(capsys):
    import argparse

    from fitrl.cli import vision_check

    base = PegInHoleEnv(TASKS, num_envs=1, seed=4)
    env = TransformedEnv(base, VisionFeatures(base.config.camera, VisionConfig.none(mode="rendered")))
    td = env.rollout(2, break_when_any_done=False)
    assert td["next", "vision", "valid"].all()
    d = (td["next", "vision", "features"] - td["next", "privileged", "vision_gt"]).abs()
    assert d[..., :2].max() < 2.0 and d[..., 2:].max() < 0.5
    parser = argparse.ArgumentParser(prog="fitrl")
    vision_check.add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["vision-check", "--poses", "2", "--seed", "3", "--json"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"detection_rate", "median_px", "p95_px", "median_deg", "p95_deg"} <= set(out)


def test_both_cameras_at_once_project_as_each_camera_alone():
    """AnalyticVision.project_both (one pass for both images) = PinholeCamera.project per camera."""
    import numpy as np

    from fitrl.envs.config import SimConfig
    from fitrl.envs.vision.projection import AnalyticVision

    vis = AnalyticVision.from_config(SimConfig())
    pts = np.random.default_rng(3).uniform(-2e-3, 2e-3, (5, 7, 3))
    u, v = vis.project_both(pts)
    for c, cam in enumerate(vis.cameras):
        uc, vc, _ = cam.project(pts)
        np.testing.assert_allclose(u[c], uc, rtol=0, atol=1e-9)
        np.testing.assert_allclose(v[c], vc, rtol=0, atol=1e-9)
