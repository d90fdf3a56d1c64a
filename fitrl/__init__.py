"""fitrl: robust, compliant precision peg-in-hole assembly as a TorchRL pipeline.

Implements FVFC-MTRL-PD (Wang et al., "A robust and compliant robotic assembly control strategy for
batch precision assembly task with uncertain fit types and fit amounts") over a batched MuJoCo
simulator. See ``README.md``, ``docs/method.md`` (the equations, each with the module that implements it)
and ``docs/simulator.md`` (the MuJoCo model and its measured facts).
"""

import os as _os

# OpenMP threads that busy-wait make a 2-thread update 20-130x slower whenever another process shares
# the cores (measured: 1456 ms vs 167 ms per update with PASSIVE, under load). Must precede torch.
# (On an idle machine PASSIVE costs a 2-thread update 132 vs 37 ms, hence `threads: 1` by default,
# 39 ms, which does not depend on the wait policy.)
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# Offscreen rendering (vision=rendered, fitrl vision-check) on a headless machine: EGL, unless the user
# chose a GL backend. MuJoCo reads these when it is first imported, so they are set here, before it.
if _os.name == "posix" and not _os.uname().sysname == "Darwin":
    _os.environ.setdefault("MUJOCO_GL", "egl")
    _os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

__version__ = "0.3.0"
