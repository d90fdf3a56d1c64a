"""Distil a task-conditioned teacher into one task-agnostic student with DistillationLoss (paper §3.4).

1. The teacher (a multi-task actor that sees the task one-hot, Eq. 17) fills one replay buffer per
   subtask (RB_j) through TorchRL's Collector.
2. Every stored state is labelled with the teacher's Gaussian for its buffer's task (Eq. 22) and the
   one-hot is stripped (Eq. 23): ``fitrl.distillation.trainer.dataset_from_buffers``.
3. A fresh student on the stripped state is trained on KL(teacher ‖ student) (Eq. 24) from a TorchRL
   ReplayBuffer, then plays the subtasks without knowing which one it is in.

The teacher here is an untrained actor, so the student learns to imitate noise; swap in a trained one
(``fitrl.models.saved_actor.load_actor("runs/NAME")``), or let ``fitrl distill runs/NAME`` do all of
this on a run's saved buffers.

    python examples/distill_student.py --frames 1000 --epochs 5
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs.utils import ExplorationType, set_exploration_type

from fitrl.collectors import extend_by_task, make_task_buffers
from fitrl.distillation.trainer import dataset_from_buffers
from fitrl.envs import FitRange, decompose_fit_range
from fitrl.losses import DistillationLoss
from fitrl.models import make_actor
from fitrl.transforms.agent_env import make_agent_env


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=1000, help="teacher env steps stored in the buffers")
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--hidden", type=int, default=32)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.manual_seed(args.seed)
    tasks = decompose_fit_range(FitRange(), n=4)
    net = dict(lstm_hidden=args.hidden, mlp_hidden=(2 * args.hidden,))

    # 1. the teacher's per-task buffers
    teacher_env = make_agent_env(tasks, num_envs=args.num_envs, seed=args.seed)            # task one-hot in the state
    action_dim = teacher_env.action_spec.shape[-1]
    teacher = make_actor(teacher_env.observation_spec["observation"].shape[-2:], action_dim, **net)
    buffers = make_task_buffers(len(tasks), capacity_per_task=args.frames, batch_size_per_task=1, storage="lazy")
    collector = Collector(teacher_env, teacher, frames_per_batch=args.frames // 4, total_frames=args.frames,
                          auto_register_policy_transforms=False)
    for batch in collector:
        extend_by_task(buffers, batch)
    collector.shutdown()

    # 2. labels (Eq. 22) on the stripped states (Eq. 23)
    data = dataset_from_buffers(buffers, teacher, num_tasks=len(tasks))
    n = data["observation"].shape[0]
    dataset = ReplayBuffer(storage=LazyTensorStorage(n), batch_size=args.batch_size)
    dataset.extend(TensorDict({k: data[k] for k in ("observation", "teacher_loc", "teacher_scale")}, [n]))

    # 3. the student: same action space, no one-hot
    student = make_actor(data["observation"].shape[-2:], action_dim, **net)
    loss = DistillationLoss(student)
    opt = torch.optim.Adam(loss.parameters(), lr=1e-3)
    everything = dataset[:]
    with torch.no_grad():
        kl_before = float(loss(everything)["loss_distill"])
    for epoch in range(args.epochs):
        for _ in range(max(1, n // args.batch_size)):
            out = loss(dataset.sample())
            opt.zero_grad()
            out["loss_distill"].backward()
            opt.step()
        with torch.no_grad():
            full = loss(everything)
        print(f"epoch {epoch}: KL {float(full['loss_distill']):.4f}, MSE(mu) {float(full['mse_loc']):.4f}, "
              f"MSE(sigma) {float(full['mse_scale']):.4f}")

    student_env = make_agent_env(tasks, num_envs=args.num_envs, task_encoding=False, seed=args.seed + 1)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        traj = student_env.rollout(student_env.base_env.config.episode.max_steps, student,
                                   break_when_any_done=False)
    done = traj["next", "done"].squeeze(-1)
    success = traj["next", "info", "success"].squeeze(-1)[done]
    stats = {"samples": float(n), "kl_before": kl_before, "kl_after": float(full["loss_distill"]),
             "student_success": float(success.float().mean()) if success.numel() else 0.0}
    print({k: round(v, 4) for k, v in stats.items()})
    return stats


if __name__ == "__main__":
    main()
