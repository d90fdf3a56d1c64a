"""PegInHoleEnv with your own TorchRL transforms and a scripted (or random) gain policy.

The base env takes 6-D flange pose increments; fitrl's transforms turn the raw F/T reading into the
wrench at the insertion point (Eqs. 4-5), add vision features (Eq. 6) and map a 10-D gain action to a
pose increment (FVFC, Eqs. 7-9, 14). Everything after them is plain TorchRL: here ``CatTensors`` +
``ObservationNorm`` build a small observation of your own, ``RewardSum`` sums the reward (Eq. 15).

The ``schedule`` policy is a hand-made two-phase k_F,z schedule on the robot's own depth estimate
(push at the upper k_F,z bound until ``--switch-mm``, then at the lower bound; every other gain at
k̂); ``zero`` plays k̂ throughout (FVFC-CP); ``random`` samples the action spec.

    python examples/env_with_transforms.py --num-envs 8 --policy schedule
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torchrl.envs import CatTensors, Compose, ObservationNorm, RewardSum, TransformedEnv

from fitrl.envs import FitRange, PegInHoleEnv, VariationConfig, decompose_fit_range
from fitrl.transforms import FVFCController, InsertionPointForce, VisionFeatures
from fitrl.transforms.controller import GAIN_NAMES

K_FZ = GAIN_NAMES.index("k_Fz")


def make_env(num_envs: int, seed: int, residual_fraction: float = 0.4) -> TransformedEnv:
    """T1..T4 (Eq. 2) in ``num_envs`` cells, realistic variation, fitrl's sensing + control, your observation."""
    variation = VariationConfig.realistic()
    base = PegInHoleEnv(decompose_fit_range(FitRange(), n=4), num_envs=num_envs, variation=variation, seed=seed)
    cam = base.config.camera
    my_keys = [("force", "wrench_p"), ("vision", "features"), ("robot", "depth_est")]   # 6 + 4 + 1
    return TransformedEnv(base, Compose(
        InsertionPointForce.from_env(base),                                    # ("force", "wrench_p"): F_P, M_P
        VisionFeatures.from_variation(variation, cam),                         # ("vision", "features"): V_P
        FVFCController(residual_fraction=residual_fraction, m_per_px=1e-3 / cam.scale_px_per_mm,
                       peg_height=base.config.geometry.peg_height),            # action: 10 gains in [-1, 1]
        CatTensors(my_keys, out_key="my_obs", del_keys=False),
        ObservationNorm(loc=0.0, scale=torch.tensor([2, 2, 5, .2, .2, .2, 60, 60, 5, 5, 5e-3]),
                        in_keys=["my_obs"], standard_normal=True),             # (x - loc) / scale
        RewardSum(),
    ))


def schedule_policy(action_dim: int, switch_mm: float) -> TensorDictModule:
    """a = 0 (k̂) but k_F,z at its upper bound before ``switch_mm`` of estimated depth, its lower after."""
    def act(depth_est: torch.Tensor) -> torch.Tensor:
        a = torch.zeros(*depth_est.shape[:-1], action_dim)
        a[..., K_FZ] = torch.where(depth_est[..., 0] < switch_mm * 1e-3, 1.0, -1.0)
        return a
    return TensorDictModule(act, in_keys=[("robot", "depth_est")], out_keys=["action"])


def episode_stats(traj: TensorDictBase) -> dict[str, float]:
    """Success rate, mean return and mean max |F_P| of the first episode of each cell in a rollout."""
    done = traj["next", "done"].squeeze(-1)                                    # [N, T]
    first = done.float().argmax(-1)                                            # step where each cell ends
    rows = torch.arange(done.shape[0])
    fz = traj["next", "force", "wrench_p"][..., :3].norm(dim=-1)               # [N, T] N
    upto = torch.arange(done.shape[1])[None] <= first[:, None]
    return {"episodes_done": float(done.any(-1).float().mean()),
            "success": float(traj["next", "info", "success"].squeeze(-1)[rows, first].float().mean()),
            "return": float(traj["next", "episode_reward"].squeeze(-1)[rows, first].mean()),
            "max_force_n": float((fz * upto).amax(-1).mean())}


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--max-steps", type=int, default=150, help="rollout length (150 = T_max: every cell ends)")
    p.add_argument("--policy", choices=("schedule", "zero", "random"), default="schedule")
    p.add_argument("--switch-mm", type=float, default=0.9)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.manual_seed(args.seed)
    env = make_env(args.num_envs, args.seed)
    print("observation:", tuple(env.observation_spec["my_obs"].shape), "action:", tuple(env.action_spec.shape))
    a_dim = env.action_spec.shape[-1]
    policy = {"schedule": schedule_policy(a_dim, args.switch_mm),
              "zero": TensorDictModule(lambda d: torch.zeros(*d.shape[:-1], a_dim), [("robot", "depth_est")], ["action"]),
              "random": None}[args.policy]                                     # None: env.rollout samples the spec
    traj = env.rollout(args.max_steps, policy, break_when_any_done=False)
    stats = episode_stats(traj)
    print({k: round(v, 3) for k, v in stats.items()})
    env.close()
    return stats


if __name__ == "__main__":
    main()
