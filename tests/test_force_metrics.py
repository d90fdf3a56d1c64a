"""The force metrics read the controller's signal (mean-filtered wrench at O_P) above a sensor noise
floor calibrated to a named F/T sensor (ATI Gamma SI-65-5, ``fitrl.envs.variation.FT_SENSOR``)."""

import numpy as np
import pytest
import torch
from torchrl.envs import TransformedEnv

from fitrl.episodes.rollout import episode_seed, run_episodes, summarise
from fitrl.envs import FitRange, PegInHoleEnv, Task, VariationConfig, decompose_fit_range
from fitrl.envs.variation import FT_SENSOR, LEGACY_FT
from fitrl.transforms.force import InsertionPointForce

TASKS = decompose_fit_range(FitRange())
STILL_STEPS = 50
# Stated floors for a still peg in free air, mean over episodes of the per-episode max (filtered, at
# O_P), per axis. Measured with FT_SENSOR: ≤ 0.014 N (F_z) and ≤ 5.1e-4 Nm (M_y); the paper's smallest
# reported peaks are 0.18 N and 0.002 Nm (Tables 4–5), so the floor sits ≥ 6× / 2.5× below them.
FORCE_FLOOR_N = 0.03
MOMENT_FLOOR_NM = 8e-4


def _env(tasks, n, variation, slot_tasks=None):
    base = PegInHoleEnv(tasks, num_envs=n, variation=variation, slot_tasks=slot_tasks, seed=0)
    return base, TransformedEnv(base, InsertionPointForce.from_env(base))


def _still(variation, n=50):
    """A peg held still in free air: zero flange increment from the start pose 0.2 mm above the mouth."""
    slots = [k % len(TASKS) for k in range(n)]
    base, env = _env(TASKS, n, variation, slots)
    zero = torch.zeros(n, 6)
    recs = run_episodes(env, lambda td: td.set("action", zero), [episode_seed(7, j, k) for k, j in enumerate(slots)],
                        slots, TASKS, list(range(n)), keep_traces=True, max_steps=STILL_STEPS)
    return base, recs


@pytest.fixture(scope="module")
def still():
    return _still(VariationConfig.realistic())


def _maxima(recs, raw=False):
    f = [r.raw_max_force if raw else r.max_force for r in recs]
    m = [r.raw_max_moment if raw else r.max_moment for r in recs]
    return np.asarray(f), np.asarray(m)


def test_still_peg_in_free_air_stays_under_the_stated_floor(still):
    _, recs = still
    assert all(r.steps == STILL_STEPS for r in recs)
    assert max(np.nanmax(r.trace["depth"]) for r in recs) < -0.1e-3  # never near the hole: free air
    f, m = _maxima(recs)
    assert np.all(f.mean(0) < FORCE_FLOOR_N), f.mean(0)
    assert np.all(m.mean(0) < MOMENT_FLOOR_NM), m.mean(0)
    assert FORCE_FLOOR_N <= 0.18 / 6 and MOMENT_FLOOR_NM <= 0.002 / 2.5


def test_still_peg_maxima_follow_the_calibrated_sensor_model(still):
    """Per episode and axis: max ≤ tare residual + drift·t + 5σ (σ/√3 after the 3-step mean), moved to
    O_P (M_x,y gain L·F_y,x), plus 1 mN / 5e-5 Nm for the cup's own motion (measured 4.5e-4 N, 2e-5 Nm
    with the F/T factors off)."""
    base, recs = still
    cfg = base.variation
    t = STILL_STEPS * cfg.control_dt
    sig = np.array(cfg.ft_noise_force + cfg.ft_noise_moment)
    offset = np.array(cfg.ft_bias_force + cfg.ft_bias_moment) + np.array(cfg.ft_drift_force + cfg.ft_drift_moment) * t
    lever = base.config.cup.sensor_lever
    for raw, k in ((False, 5 / np.sqrt(3)), (True, 5.0)):
        b = offset + k * sig
        b[3] += lever * b[1]
        b[4] += lever * b[0]
        b += np.array([1e-3] * 3 + [5e-5] * 3)
        f, m = _maxima(recs, raw)
        assert np.all(np.hstack([f, m]) <= b), (raw, np.hstack([f, m]).max(0), b)


def test_legacy_sensor_model_sits_at_the_papers_peaks():
    """The floor test can fail: the model before the recalibration is above the floor, at the paper's
    PD peaks (≈ 0.18 N) in the raw maxima."""
    _, recs = _still(VariationConfig.realistic(**LEGACY_FT), n=20)
    f, m = _maxima(recs)
    rf, _ = _maxima(recs, raw=True)
    assert np.all(f.mean(0) > 3 * FORCE_FLOOR_N) and np.all(m.mean(0) > 3 * MOMENT_FLOOR_NM)
    assert np.all(rf.mean(0) > 0.12)


def test_sensor_spec_sets_the_noise_and_rejects_bad_values():
    cfg = VariationConfig.realistic()
    res = np.array(FT_SENSOR.resolution)
    np.testing.assert_allclose(cfg.ft_noise_force + cfg.ft_noise_moment, res / 4, rtol=1e-9)
    np.testing.assert_allclose(cfg.ft_bias_force + cfg.ft_bias_moment, res / 2, rtol=1e-9)
    assert cfg.ft_noise_force[2] == 2 * cfg.ft_noise_force[0]  # Gamma SI-65-5: F_z resolution 1/40 N vs 1/80 N
    assert VariationConfig.realistic(ft_noise_force=0.05).ft_noise_force == (0.05, 0.05, 0.05)
    with pytest.raises(ValueError, match=r"ft_noise_force=\(0.1, 0.2\): expected one value or three"):
        VariationConfig.realistic(ft_noise_force=(0.1, 0.2))
    with pytest.raises(ValueError, match="ft_bias_moment=-0.001: expected finite values >= 0"):
        VariationConfig.realistic(ft_bias_moment=-1e-3)


def test_filtered_maximum_never_exceeds_the_raw_one(still):
    _, recs = still
    for raw_f, raw_m, r in zip(*_maxima(recs, raw=True), recs):
        assert np.all(np.asarray(r.max_force) <= raw_f * (1 + 1e-6) + 1e-9)
        assert np.all(np.asarray(r.max_moment) <= raw_m * (1 + 1e-6) + 1e-9)
    # white noise: the 3-step mean lowers the still peg's maxima clearly (measured ≈ 0.7×)
    f, _ = _maxima(recs)
    rf, _ = _maxima(recs, raw=True)
    assert np.all(f.mean(0) < 0.85 * rf.mean(0))


def test_interference_descent_reports_the_interference_force():
    """A straight descent into an f = −0.01 mm interference fit (realistic variation): the filtered max F_z
    is the axial interference force (≈ 1 N, tests/test_physics.py) and its entry peak, not a filtered-away
    fraction of it, and it stands far above the free-air floor."""
    n = 8
    tasks = [Task("I", -1e-5, max_offset=0.0, max_tilt_deg=0.0)]
    _, env = _env(tasks, n, VariationConfig.realistic(), [0] * n)
    push = torch.zeros(n, 6)
    push[:, 2] = -5e-5
    recs = run_episodes(env, lambda td: td.set("action", push), [episode_seed(3, 0, k) for k in range(n)],
                        [0] * n, tasks, list(range(n)))
    assert all(r.success for r in recs)
    fz = np.array([r.max_force[2] for r in recs])
    raw_fz = np.array([r.raw_max_force[2] for r in recs])
    inter = np.array([r.interference_force for r in recs])
    assert 0.7 <= inter.mean() <= 1.5, inter
    assert np.all(fz >= 0.97 * inter), (fz, inter)
    assert fz.mean() <= 1.6 * inter.mean(), (fz, inter)
    assert np.all(fz <= raw_fz * (1 + 1e-6)) and fz.mean() >= 0.9 * raw_fz.mean(), (fz, raw_fz)
    assert fz.mean() > 20 * FORCE_FLOOR_N
    cell = summarise("push", tasks[0], recs).row()
    assert cell["max_force_n"][2] == pytest.approx(fz.mean())
    assert cell["raw_max_force_n"][2] == pytest.approx(raw_fz.mean())
    assert len(cell["raw_max_moment_nm"]) == 3


def test_metrics_need_the_force_transform():
    base = PegInHoleEnv(TASKS, num_envs=2, seed=0)
    with pytest.raises(ValueError, match=r"no \('force', 'wrench_p'\).*InsertionPointForce"):
        run_episodes(base, lambda td: td.set("action", torch.zeros(2, 6)), [1, 2], [0, 1], TASKS, [0, 1])
