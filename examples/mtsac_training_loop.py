"""Your own multi-task SAC training loop: TorchRL's Collector, per-task replay buffers, MTSACLoss, PCGrad.

One env of ``--num-envs`` cells plays the four subtasks T1..T4 (Eq. 2, round-robin over the cells) with
their one-hot in the state (Eq. 17). Every collected batch is written to its task's buffer (RB_j);
each update samples one mini-batch per task (Eq. 19), takes every task's gradient from one backward
pass (``MTSACLoss.task_gradients``), projects the conflicting ones (PCGrad, Eq. 20) for the actor and
the critics, steps each task's own log α (Eq. 21) and moves the target critics (``SoftUpdate``).
``fitrl train`` does the same with warm-up, evaluation and checkpoints (``fitrl.training``).

    python examples/mtsac_training_loop.py --frames 2000 --num-envs 8
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import torch
from torchrl.collectors import Collector
from torchrl.objectives import SoftUpdate, ValueEstimators

from fitrl.collectors import buffer_counts, extend_by_task, make_task_buffers, sample_all
from fitrl.envs import FitRange, VariationConfig, decompose_fit_range
from fitrl.losses import MTSACLoss, pcgrad, write_flat_grad
from fitrl.models import make_actor, make_qvalue
from fitrl.transforms.agent_env import make_agent_env


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=2000, help="env steps to collect in all")
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--frames-per-batch", type=int, default=64)
    p.add_argument("--batch-per-task", type=int, default=64)
    p.add_argument("--updates-per-batch", type=int, default=4)
    p.add_argument("--hidden", type=int, default=32, help="LSTM width; the MLP heads are 2x wider")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.manual_seed(args.seed)

    tasks = decompose_fit_range(FitRange(), n=4)
    env = make_agent_env(tasks, num_envs=args.num_envs, variation=VariationConfig.realistic(), seed=args.seed)
    obs_shape = env.observation_spec["observation"].shape[-2:]                 # [frames, D + one-hot]
    action_dim = env.action_spec.shape[-1]                                     # 10 FVFC gains (Eq. 14)
    net = dict(lstm_hidden=args.hidden, mlp_hidden=(2 * args.hidden, 2 * args.hidden))
    actor = make_actor(obs_shape, action_dim, **net)
    loss = MTSACLoss(actor, [make_qvalue(obs_shape, action_dim, **net) for _ in range(2)],
                     num_tasks=len(tasks), alpha_init=0.01)                    # one log α per task (Eq. 21)
    loss.make_value_estimator(ValueEstimators.TD0, gamma=0.99)
    target = SoftUpdate(loss, tau=0.005)
    actor_params = [p for p in loss.actor_network_params.values(True, True) if p.requires_grad]
    critic_params = [p for p in loss.qvalue_network_params.values(True, True) if p.requires_grad]
    opt_actor, opt_critic = torch.optim.Adam(actor_params, lr=3e-4), torch.optim.Adam(critic_params, lr=3e-4)
    opt_alpha = torch.optim.Adam([loss.log_alpha], lr=3e-4)

    buffers = make_task_buffers(len(tasks), capacity_per_task=args.frames, batch_size_per_task=args.batch_per_task,
                                storage="lazy", seed=args.seed)                # RB_1 .. RB_n
    collector = Collector(env, actor, frames_per_batch=args.frames_per_batch, total_frames=args.frames,
                          auto_register_policy_transforms=False)          # the stack is in the state, no InitTracker
    stats: dict[str, float] = {"updates": 0, "frames": 0}
    for i, batch in enumerate(collector):
        stats["frames"] += batch.numel()
        extend_by_task(buffers, batch)                                         # routed by "task_id"
        done = batch["next", "done"].squeeze(-1)
        if done.any():
            stats["episode_return"] = float(batch["next", "episode_reward"][done].mean())
            stats["episode_success"] = float(batch["next", "info", "success"][done].float().mean())
        if min(buffer_counts(buffers)) == 0:
            continue
        for _ in range(args.updates_per_batch):
            g = loss.task_gradients(sample_all(buffers).reshape(-1))           # [n_tasks, P] per network
            for opt in (opt_actor, opt_critic, opt_alpha):
                opt.zero_grad(set_to_none=True)
            write_flat_grad(pcgrad(g.actor), actor_params, accumulate=False)    # Eq. 20
            write_flat_grad(pcgrad(g.qvalue), critic_params, accumulate=False)
            loss.log_alpha.grad = g.log_alpha.clone()                          # each α_j its own gradient
            for opt in (opt_actor, opt_critic, opt_alpha):
                opt.step()
            target.step()
            stats["updates"] += 1
        stats.update({k: float(g.losses[k]) for k in ("loss_actor", "loss_qvalue")})
        stats["alpha_mean"] = float(loss.log_alpha.detach().exp().mean())
        print(f"batch {i}: buffers {buffer_counts(buffers)}, " + ", ".join(f"{k} {v:.4g}" for k, v in stats.items()))
    collector.shutdown()
    return stats


if __name__ == "__main__":
    main()
