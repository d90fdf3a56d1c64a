"""The scripts under examples/ run as a user would start them, at tiny sizes (in-process, seconds each)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from types import ModuleType

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_example_is_tested() -> None:
    tested = {"env_with_transforms", "mtsac_training_loop", "distill_student"}
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested


@pytest.mark.parametrize("policy", ["schedule", "random"])
def test_env_with_transforms(policy: str) -> None:
    ex = _load("env_with_transforms")
    env = ex.make_env(num_envs=2, seed=0)
    assert env.observation_spec["my_obs"].shape == (2, 11)          # wrench_p (6) + V_P (4) + depth (1)
    assert env.action_spec.shape == (2, 10)                         # the FVFC gains
    env.close()
    stats = ex.main(["--num-envs", "2", "--policy", policy, "--seed", "1"])
    assert stats["episodes_done"] == 1.0                            # 150 steps = T_max: every cell ends
    assert 0.0 <= stats["success"] <= 1.0 and math.isfinite(stats["return"])
    assert stats["max_force_n"] > 0.0


def test_env_with_transforms_schedule_switches_k_fz() -> None:
    import torch
    from tensordict import TensorDict

    ex = _load("env_with_transforms")
    policy = ex.schedule_policy(10, switch_mm=0.9)
    td = policy(TensorDict({("robot", "depth_est"): torch.tensor([[0.5e-3], [1.0e-3]])}, [2]))
    assert td["action"][:, ex.K_FZ].tolist() == [1.0, -1.0]
    assert td["action"].abs().sum() == 2.0                          # every other gain at k̂ (a = 0)


def test_mtsac_training_loop() -> None:
    ex = _load("mtsac_training_loop")
    stats = ex.main(["--frames", "64", "--num-envs", "4", "--frames-per-batch", "32", "--batch-per-task", "4",
                     "--updates-per-batch", "2", "--hidden", "8"])
    assert stats["frames"] == 64 and stats["updates"] == 4          # 2 batches x 2 updates
    assert math.isfinite(stats["loss_actor"]) and math.isfinite(stats["loss_qvalue"])
    assert abs(stats["alpha_mean"] - 0.01) > 1e-6                   # the per-task α stepped (Adam, 4 steps)


def test_distill_student() -> None:
    ex = _load("distill_student")
    stats = ex.main(["--frames", "64", "--num-envs", "4", "--epochs", "3", "--batch-size", "16", "--hidden", "8"])
    assert stats["samples"] == 64
    assert stats["kl_after"] < stats["kl_before"]                   # the student moved towards the teacher
    assert 0.0 <= stats["student_success"] <= 1.0
