import os

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as fitrl/__init__.py, but before torch is imported here
# torchrl's "no target network updater" warning, raised on every loss call of a bare loss module,
# costs seconds per call under pytest's warning capture
os.environ.setdefault("RL_WARNINGS", "False")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import torch  # noqa: E402

torch.set_num_threads(max(1, min(2, os.cpu_count() or 1)))
