"""N peg-in-hole simulations stepped together by ``mujoco.batch.Batch`` (CPU threads).

Each slot has its own ``MjModel`` (its own fit amount, geometry variant and per-episode physical
parameters), set with ``Batch.set_models``; all slots must share the MjData layout, i.e. the same
cross-section shape (chamfer and deformation may differ). Reads come from live bound arrays.

Examples:
    >>> from fitrl.envs.config import SimConfig
    >>> sim = BatchSim(SimConfig(), num_envs=2)
    >>> sim.set_fit(0, -0.03e-3); sim.set_fit(1, 0.01e-3)
    >>> sim.reset([0, 1], np.zeros((2, 6)))
    >>> sim.step(np.zeros((2, 6)))  # per-slot physics-error flags
    array([False, False])
    >>> sim.qpos.shape
    (2, 6)
"""

from __future__ import annotations

import copy
import os
from dataclasses import replace

import mujoco
import mujoco.batch
import numpy as np

from fitrl.envs.config import SimConfig
from fitrl.envs.kinematics import peg_bottom_pose, rot_xyz, rotate_into, shift_moment
from fitrl.envs.model_builder import (
    CellModel,
    build_cell,
    joint_inertia_diagonal,
    nominal_stiffness,
    set_cup_gains,
    set_fit_amount,
)

GRAVITY = 9.81


#: environment variable: MuJoCo batch threads of every ``BatchSim`` built without ``nthread``
SIM_THREADS_ENV = "FITRL_SIM_THREADS"


def default_threads() -> int:
    """``$FITRL_SIM_THREADS`` if set (a job beside others on 2 cores uses 1), else min(2, cpus).

    Examples:
        >>> default_threads() >= 1
        True
    """
    env = os.environ.get(SIM_THREADS_ENV)
    if env:
        try:
            n = int(env)
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"{SIM_THREADS_ENV}={env!r}: expected an integer >= 1")
        return n
    return max(1, min(os.cpu_count() or 1, 2))


class BatchSim:
    """The physics of N cells; no RL semantics (see :class:`fitrl.envs.peg_env.PegInHoleEnv`)."""

    def __init__(self, config: SimConfig, num_envs: int, nthread: int | None = None,
                 geometry_keys: list[tuple] | None = None) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.config = config
        self.num_envs = num_envs
        self._cells: dict[tuple, CellModel] = {}
        keys = geometry_keys or [()] * num_envs
        if len(keys) != num_envs:
            raise ValueError(f"geometry_keys needs {num_envs} entries, got {len(keys)}")
        base = self.cell_for(keys[0])
        self._layout = self._layout_of(base.model)
        self.slot_cell = [self.cell_for(k) for k in keys]
        self.models = [copy.deepcopy(c.model) for c in self.slot_cell]
        self.slot_fit = np.zeros(num_envs)
        self._peg_mass = np.array([c.peg_mass for c in self.slot_cell])  # per slot, follows set_geometry
        self._inertia = joint_inertia_diagonal(base.model)
        self.batch = mujoco.batch.Batch(base.model, num_envs, nthread=nthread or default_threads(), persistent=True)
        self.batch.set_models(self.models)
        self._dirty = False
        self.ctrl = self.batch.bind("ctrl")
        self.qpos = self.batch.bind("qpos")
        self.qvel = self.batch.bind("qvel")
        self.sensordata = self.batch.bind("sensordata")
        self.warning = self.batch.warning  # live [N, nwarning, 2] counters: a rise means a fault
        g = config.geometry
        self.sensor_point_fixed = np.array([0.0, 0.0, config.cup.sensor_lever])
        self.peg_height = g.peg_height

    # -- models -------------------------------------------------------------------------------
    def cell_for(self, geometry_key: tuple) -> CellModel:
        """Compiled template for a geometry variant (e.g. ``(("chamfer", 0.0),)``), cached."""
        if geometry_key not in self._cells:
            cfg = replace(self.config, geometry=replace(self.config.geometry, **dict(geometry_key)))
            cell = build_cell(cfg)
            if hasattr(self, "_layout"):
                if self._layout_of(cell.model) != self._layout:
                    raise ValueError(
                        f"geometry variant {dict(geometry_key)} changes the model layout; all slots of one "
                        f"batch must share the geometry variant (build one env per variant)"
                    )
            self._cells[geometry_key] = cell
        return self._cells[geometry_key]

    @staticmethod
    def _layout_of(m: mujoco.MjModel) -> tuple:
        return (m.nq, m.nv, m.nu, m.ngeom, m.nbody, m.nmesh, m.nmeshvert, m.nmeshface, m.nbvh)

    def set_geometry(self, i: int, geometry_key: tuple) -> None:
        cell = self.cell_for(geometry_key)
        if cell is not self.slot_cell[i]:
            self.slot_cell[i] = cell
            self._peg_mass[i] = cell.peg_mass
            self.models[i] = copy.deepcopy(cell.model)
            set_fit_amount(self.models[i], cell, self.slot_fit[i])
            self._dirty = True

    def set_fit(self, i: int, fit: float, form_error: np.ndarray | None = None) -> None:
        """Give slot ``i`` the fit amount ``fit`` (m); takes effect at its next reset/step."""
        set_fit_amount(self.models[i], self.slot_cell[i], fit, form_error)
        self.slot_fit[i] = fit
        self._dirty = True

    def set_physical(self, i: int, friction: float | None = None, stiffness_scale: np.ndarray | None = None) -> None:
        """Per-episode physical parameters of slot ``i`` (realistic variation)."""
        m = self.models[i]
        if friction is not None:
            m.geom_friction[:, 0] = friction
        if stiffness_scale is not None:
            set_cup_gains(m, nominal_stiffness(self.config) * stiffness_scale, self.config.cup.damping_ratio, self._inertia)
        self._dirty = True

    def _sync(self) -> None:
        if self._dirty:
            self.batch.set_models(self.models)
            self._dirty = False

    # -- stepping -----------------------------------------------------------------------------
    def reset(self, ids, targets: np.ndarray) -> None:
        """Reset slots ``ids`` to rest at cup-joint targets ``[n, 6]`` (static sag included)."""
        ids = np.asarray(ids, dtype=np.int64)
        self._sync()
        self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        for row, i in enumerate(ids):
            kz = -self.models[i].actuator_biasprm[2, 1]
            q = targets[row].copy()
            q[2] -= self.slot_cell[i].peg_mass * GRAVITY / kz
            self.qpos[i] = q
        self.qvel[ids] = 0.0
        self.ctrl[ids] = targets
        self.batch.forward(ids)

    def step(self, ctrl: np.ndarray, ids=None) -> np.ndarray:
        """Hold ``ctrl`` ``[N, 6]`` for one control step; return a per-slot physics-error flag."""
        self._sync()
        self.ctrl[:] = ctrl
        failed = np.zeros(self.num_envs, dtype=bool)
        nstep = self.config.contact.substeps
        before = self.warning[:, :, 1].sum(axis=1)
        try:
            self.batch.step(ids, nstep=nstep)
        except mujoco.batch.SimulationError:
            for i in range(self.num_envs):
                failed[i] = bool(self.batch.error(i))
        # a sim that hit NaN/Inf is reset by MuJoCo and counts a warning: a physics fault
        failed |= self.warning[:, :, 1].sum(axis=1) > before
        return failed

    # -- measurements -------------------------------------------------------------------------
    def peg_pose(self, r: np.ndarray | None = None) -> np.ndarray:
        """Peg-bottom centre relative to the hole-mouth centre, ``[N, 6]`` (m, rad); ``r``: the cup
        rotation ``rot_xyz(qpos[:, 3:6])`` if already computed."""
        return peg_bottom_pose(self.qpos, self.peg_height, self.peg_height, r)

    def sensor_wrench(self, flange_cmd: np.ndarray, r: np.ndarray | None = None) -> np.ndarray:
        """F/T reading ``[N, 6]``: the wrench the cup and peg exert on the flange-mounted sensor.

        MuJoCo's force/torque sensors sit on a site fixed in the world at the sensor's zero pose
        and read −(contact + weight). The real sensor rides on the flange, so the moment is moved
        to the commanded sensor point and both are expressed in the commanded flange frame.
        At rest in free air it reads (0, 0, −m·g). ``r``: ``rot_xyz(flange_cmd[:, 3:6])`` if already computed.
        """
        force_w = -self.sensordata[:, 0:3]
        moment_p = -self.sensordata[:, 3:6]
        r = rot_xyz(flange_cmd[:, 3:6]) if r is None else r
        pivot = flange_cmd[:, :3] + np.array([0.0, 0.0, self.peg_height])
        sensor_point = pivot + r[:, :, 2] * (self.config.cup.sensor_lever - self.peg_height)
        moment_q = shift_moment(moment_p, force_w, self.sensor_point_fixed, sensor_point)
        return np.concatenate([rotate_into(r, force_w), rotate_into(r, moment_q)], axis=1)

    def peg_weight(self) -> np.ndarray:
        """m·g of each slot's peg (N), ``[N]``."""
        return self._peg_mass * GRAVITY
