"""The batched precision peg-in-hole env as a ``torchrl.envs.EnvBase`` (``batch_size=[N]``).

Action: a 6-D flange pose increment [Δx, Δy, Δz (m), Δα, Δβ, Δγ (rad)] in the hole frame, rotation
about the flange origin O_R (the cup pivot at the peg top), clipped per component to the step limits
(docs/method.md §3.1: 1e-4 m, 0.2°). The controllers of :mod:`fitrl.transforms` map gains to this.

Observations (float32 unless noted):

=============================  ======  =============================================================
key                            shape   meaning
=============================  ======  =============================================================
("sensor", "wrench")           [N, 6]  F/T reading, sensor frame (tool load: at rest (0, 0, −m·g)), with
                                        the variation's F/T noise, tare residual and drift (calibrated to
                                        ``fitrl.envs.variation.FT_SENSOR``, an ATI Gamma SI-65-5)
("sensor", "wrench_comp")      [N, 6]  the same, gravity-compensated (F'_S, Eq. 4)
("robot", "flange_disp")       [N, 6]  commanded flange pose minus its start pose (m, rad)
("robot", "flange_pose")       [N, 6]  commanded flange pose rel. to the aligned pose at the mouth
("robot", "depth_est")         [N, 1]  insertion depth known to the robot from the flange height (m)
("privileged", "peg_pose")     [N, 6]  ground-truth peg-bottom pose rel. to the hole mouth (m, rad)
("privileged", "depth")        [N, 1]  ground-truth insertion depth (m)
("privileged", "fit_amount")   [N, 1]  f = d_hole − d_peg of the slot (m)
("privileged", "vision_gt")    [N, 4]  V_P from ground truth at the camera scale (px, px, °, °)
"task_id"                      [N]     int64, index of the slot's task
"step_count"                   [N, 1]  int64, control steps in this episode
"episode_seed"                 [N]     int64, seed that replays the episode
("info", "success" | "failure" | "physics_fault")  [N, 1] bool
("info", "failure_code")       [N, 1]  int64: 0 none, 1 force_limit, 2 vision_limit, 3 timeout,
                                        4 physics_fault (force before vision when both are over)
("info", "failure_axes")       [N, 10] bool: the bounds exceeded at a failing step, in the order of
                                        ``FAILURE_AXES`` (F_x, F_y, F_z, M_x, M_y, M_z of F'_S, then
                                        V_x, V_y, V_alpha, V_beta of V_P); all false on other steps
=============================  ======  =============================================================

Reward (Eq. 15): k_i·progress(mm) − k_F‖F_P‖ − k_M‖M_P‖ − k_stp + (k_s on success | k_f on
failure | ``timeout_reward`` = k_f on a timeout), with F_z left out of ‖F_P‖ for interference fits
(f < 0); with ``EpisodeConfig.axial_reward_exempt="past_rim"`` only while the axial failure bound is
lifted, past the rim (:func:`fitrl.envs.limits.axial_reward_exempt`). F_P, M_P come from the measured
compensated wrench moved to O_P (Eq. 5). Success: true depth ≥ H. Failure: |F'_S| over the force
limits or |V_P| over the vision limits (ground truth, at the camera scale). Truncation: T_max steps
(paid k_f: docs/method.md §2.2 counts it as a failure). ``margin_weight`` > 0 adds a failure-margin
term beyond Eq. 15 (:mod:`fitrl.envs.margin`).

Examples:
    >>> from fitrl.envs.tasks import FitRange, decompose_fit_range
    >>> env = PegInHoleEnv(decompose_fit_range(FitRange()), num_envs=4, seed=0)
    >>> td = env.rollout(3)
    >>> td.batch_size
    torch.Size([4, 3])
"""

from __future__ import annotations

import warnings
from typing import Callable, Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from fitrl.envs.batch_sim import BatchSim
from fitrl.envs.config import SimConfig
from fitrl.envs.kinematics import rot_xyz
from fitrl.envs.limits import ForceLimitCheck, axial_limit_applies, axial_reward_exempt
from fitrl.envs.margin import MARGIN_START, check_margin, margin_penalty
from fitrl.envs.tasks import Task, sample_misalignment
from fitrl.envs.tolerances import HoleChamferDraw
from fitrl.envs.variation import EpisodeVariation, VariationConfig, sample_variation
from fitrl.envs.wrench import gravity_compensate, insertion_point_lever, wrench_at_insertion_point

FAILURE_CODES = {0: "none", 1: "force_limit", 2: "vision_limit", 3: "timeout", 4: "physics_fault"}
#: the columns of ``("info", "failure_axes")``: the six F'_S bounds (Table 2 F'_S,max), then the four V_P bounds
FORCE_AXES = ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")
VISION_AXES = ("V_x", "V_y", "V_alpha", "V_beta")
FAILURE_AXES = FORCE_AXES + VISION_AXES
#: ``PegInHoleEnv(subtask_fits=...)``: ``fixed`` (each task's one f, docs/method.md §1) | ``interval`` (a fresh
#: f ~ U(task interval) at every reset: a batch's unknown fit inside its subtask)
SUBTASK_FITS = ("fixed", "interval")


class PegInHoleEnv(EnvBase):
    """N precision peg-in-hole cells, each with its own task (fit amount, geometry variant).

    Args:
        tasks: the task set; ``task_id`` indexes it.
        num_envs: number of simulations N.
        config: physics and episode constants (:class:`SimConfig`).
        slot_tasks: initial task per slot (default: round-robin over ``tasks``).
        fit_sampler: optional ``rng -> fit (m)``: draws a fresh fit amount at every reset (domain
            randomisation); the slot keeps its task's geometry and task id.
        subtask_fits: ``fixed`` (default: each task's own f, docs/method.md §1) or ``interval``: a fresh f
            drawn uniformly from the slot's task interval (Eq. 2's sub-interval) at every reset, with
            the episode seed's generator; every task needs an interval, and no ``fit_sampler``.
        variation: per-episode physical variation (:mod:`fitrl.envs.variation`), default none.
        nthread: simulation threads (default min(2, cpus)).
        seed: seeds misalignment and variation sampling.
        margin_weight: w of the failure-margin term added to Eq. 15 (:mod:`fitrl.envs.margin`, beyond
            the paper); 0 (default) is Eq. 15 exactly.
        margin_start: m of that term, in [0, 1).
        chamfer_draw: a fresh hole chamfer per episode (:mod:`fitrl.envs.tolerances`, beyond the paper),
            drawn after every other draw of the episode seed; None (default): each task's own hole.

    Reset options (task re-assignment, episode seed, initial error) go through :meth:`queue_reset`;
    a reset tensordict given to this base env directly may carry them as ``"task_id"`` [N],
    ``"episode_seed"`` [N], ``"initial_error"`` [N, 6] (``TransformedEnv`` drops such keys).
    """

    def __init__(
        self,
        tasks: Sequence[Task],
        num_envs: int = 1,
        config: SimConfig | None = None,
        slot_tasks: Sequence[int] | None = None,
        fit_sampler: Callable[[np.random.Generator], float] | None = None,
        variation: VariationConfig | None = None,
        nthread: int | None = None,
        seed: int | None = None,
        device: str = "cpu",
        subtask_fits: str = "fixed",
        margin_weight: float = 0.0,
        margin_start: float = MARGIN_START,
        chamfer_draw: HoleChamferDraw | None = None,
    ) -> None:
        check_margin(margin_weight, margin_start)
        if len(tasks) < 1:
            raise ValueError("need at least one task")
        if subtask_fits not in SUBTASK_FITS:
            raise ValueError(f"subtask_fits={subtask_fits!r}; allowed: {', '.join(SUBTASK_FITS)}")
        if subtask_fits == "interval":
            if fit_sampler is not None:
                raise ValueError("subtask_fits='interval' draws each task's own fits: give no fit_sampler")
            missing = [t.name for t in tasks if t.interval is None]
            if missing:
                raise ValueError(f"subtask_fits='interval' needs every task's fit interval; none for {missing}")
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.tasks = list(tasks)
        self.config = config or SimConfig()
        self.num_envs = num_envs
        self.fit_sampler = fit_sampler
        self.subtask_fits = subtask_fits
        self.margin_weight, self.margin_start = float(margin_weight), float(margin_start)
        self.chamfer_draw = None if chamfer_draw is None else chamfer_draw.check()
        self.episode_chamfer = np.full(num_envs, np.nan)  # the drawn chamfer (m) of each slot's episode
        self.variation = variation or VariationConfig.none()
        slot_tasks = list(slot_tasks) if slot_tasks is not None else [i % len(self.tasks) for i in range(num_envs)]
        if len(slot_tasks) != num_envs:
            raise ValueError(f"slot_tasks needs {num_envs} entries, got {len(slot_tasks)}")
        for t in slot_tasks:
            if not 0 <= int(t) < len(self.tasks):
                raise ValueError(f"task_id {t} outside [0, {len(self.tasks) - 1}]")
        self.sim = BatchSim(self.config, num_envs, nthread=nthread,
                            geometry_keys=[self.tasks[int(t)].geometry_key for t in slot_tasks])
        self.slot_task = np.zeros(num_envs, dtype=np.int64)
        for i, t in enumerate(slot_tasks):
            self._assign(i, int(t))
        ep = self.config.episode
        self._step_limit = np.array([ep.max_step_translation] * 3 + [np.deg2rad(ep.max_step_rotation_deg)] * 3)
        self._force_limit = np.asarray(ep.force_limit)
        self._vision_limit = np.asarray(ep.vision_limit)
        n = num_envs
        self.cmd = np.zeros((n, 6))
        self.start = np.zeros((n, 6))
        self.steps = np.zeros(n, dtype=np.int64)
        self.prev_depth = np.zeros(n)
        # the slot's episode returned done since its reset: a batch steps on past it (``rollout_steps``),
        # and a fault there is not warned about (its steps are not scored)
        self._ended = np.zeros(n, dtype=bool)
        self.episode_seed = np.zeros(n, dtype=np.int64)
        self.episode_variation: list[EpisodeVariation] = [EpisodeVariation.nominal() for _ in range(n)]
        self._pending = np.zeros((n, 6))  # commands delayed by control latency
        # per-slot copies of the episode variation, so the hot step path is vectorised
        t = self.variation.max_steps + 1
        self._latency = np.zeros(n, dtype=bool)
        self._ft_bias, self._ft_drift = np.zeros((n, 6)), np.zeros((n, 6))
        self._ft_noise, self._robot_err = np.zeros((n, t, 6)), np.zeros((n, t, 6))
        self._rng = np.random.default_rng(seed)
        self._queued_task = np.full(n, -1, dtype=np.int64)
        self._queued_seed = np.full(n, -1, dtype=np.int64)
        self._queued_error = np.full((n, 6), np.nan)
        self._rows = np.arange(n)
        self._force_check = ForceLimitCheck.from_config(self.config, n)
        self._make_specs()

    # -- tasks --------------------------------------------------------------------------------
    def _assign(self, i: int, task_id: int) -> None:
        if not 0 <= task_id < len(self.tasks):
            raise ValueError(f"task_id {task_id} outside [0, {len(self.tasks) - 1}] (tasks: {[t.name for t in self.tasks]})")
        task = self.tasks[task_id]
        self.slot_task[i] = task_id
        self.sim.set_geometry(i, task.geometry_key)
        self.sim.set_fit(i, task.fit)

    def _make_specs(self) -> None:
        n = (self.num_envs,)
        f32 = torch.float32

        def u(*shape, dtype=f32):
            return Unbounded(shape=n + shape, dtype=dtype)

        def flag():
            return Categorical(2, shape=n + (1,), dtype=torch.bool)

        self.observation_spec = Composite(
            sensor=Composite(wrench=u(6), wrench_comp=u(6), shape=n),
            robot=Composite(flange_disp=u(6), flange_pose=u(6), depth_est=u(1), shape=n),
            privileged=Composite(peg_pose=u(6), depth=u(1), fit_amount=u(1), vision_gt=u(4), shape=n),
            task_id=Categorical(len(self.tasks), shape=n, dtype=torch.int64),
            step_count=Bounded(0, self.config.episode.max_steps, shape=n + (1,), dtype=torch.int64),
            episode_seed=u(dtype=torch.int64),
            info=Composite(
                success=flag(), failure=flag(), physics_fault=flag(),
                failure_code=Bounded(0, 4, shape=n + (1,), dtype=torch.int64),
                failure_axes=Categorical(2, shape=n + (len(FAILURE_AXES),), dtype=torch.bool), shape=n,
            ),
            shape=n,
        )
        lim = torch.as_tensor(self._step_limit, dtype=f32).expand(*n, 6)
        self.action_spec = Bounded(low=-lim, high=lim, shape=n + (6,), dtype=f32)
        self.reward_spec = Unbounded(shape=n + (1,), dtype=f32)
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=n)

    def queue_reset(self, ids=None, task_id=None, episode_seed=None, initial_error=None) -> None:
        """Options for the next reset of slots ``ids`` (default all), consumed by that reset.

        ``task_id`` re-assigns the slot's task; ``episode_seed`` replays an episode; ``initial_error``
        ``[6]`` (m, rad) replaces the sampled misalignment (the start gap is added; the seed still
        draws the variation). Each may be a scalar/row for all ``ids`` or one per slot (``[N]``,
        ``[N, 6]``). Works through ``TransformedEnv`` and collectors, which filter reset inputs.
        """
        n = self.num_envs
        ids = np.arange(n) if ids is None else np.asarray(ids, dtype=np.int64).reshape(-1)
        as_np = lambda x: np.asarray(x.cpu().numpy() if isinstance(x, torch.Tensor) else x)  # noqa: E731
        if task_id is not None:
            t = np.broadcast_to(as_np(task_id).reshape(-1), (n,)) if as_np(task_id).size in (1, n) else None
            if t is None:
                raise ValueError(f"task_id needs 1 or {n} entries, got {as_np(task_id).size}")
            for i in ids:
                if not 0 <= int(t[i]) < len(self.tasks):
                    raise ValueError(f"task_id {int(t[i])} outside [0, {len(self.tasks) - 1}] "
                                     f"(tasks: {[x.name for x in self.tasks]})")
                self._queued_task[i] = int(t[i])
        if episode_seed is not None:
            e = np.broadcast_to(as_np(episode_seed).reshape(-1), (n,))
            self._queued_seed[ids] = e[ids]
        if initial_error is not None:
            err = as_np(initial_error).astype(np.float64).reshape(-1, 6)
            if not np.all(np.isfinite(err)):
                raise ValueError("initial_error must be finite")
            self._queued_error[ids] = np.broadcast_to(err, (n, 6))[ids]

    # -- TorchRL API --------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        self._rng = np.random.default_rng(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        n = self.num_envs
        if tensordict is not None and "_reset" in tensordict.keys():
            ids = np.nonzero(tensordict["_reset"].reshape(n).cpu().numpy())[0]
        else:
            ids = np.arange(n)
        if tensordict is not None:  # reset options given directly to the base env
            opts = {k: tensordict[k] for k in ("task_id", "episode_seed", "initial_error") if k in tensordict.keys()}
            if opts:
                self.queue_reset(ids, **opts)
        for i in ids:
            if self._queued_task[i] >= 0 and self._queued_task[i] != self.slot_task[i]:
                self._assign(int(i), int(self._queued_task[i]))
        targets = np.zeros((len(ids), 6))
        for row, i in enumerate(ids):
            seed = int(self._queued_seed[i]) if self._queued_seed[i] >= 0 else int(self._rng.integers(0, 2**62))
            self.episode_seed[i] = seed
            erng = np.random.default_rng(seed)
            task = self.tasks[self.slot_task[i]]
            if self.fit_sampler is not None:
                fit = float(self.fit_sampler(erng))
            elif self.subtask_fits == "interval":
                fit = float(erng.uniform(*task.interval))
            else:
                fit = task.fit
            start = sample_misalignment(task, erng)
            if not np.isnan(self._queued_error[i, 0]):
                start = self._queued_error[i].copy()
            start[2] += self.config.episode.start_gap
            var = sample_variation(self.variation, erng, self.sim.slot_cell[i].polygon.num_sides)
            self.episode_variation[i] = var
            self._latency[i] = var.latency_steps > 0
            self._ft_bias[i], self._ft_drift[i] = var.ft_bias, var.ft_drift
            self._ft_noise[i] = 0.0 if var.ft_noise is None else var.ft_noise
            self._robot_err[i] = var.grasp_offset + (0.0 if var.robot_errors is None else var.robot_errors)
            if self.chamfer_draw is not None:  # the last draw of erng: without it the episode is unchanged
                self.episode_chamfer[i] = chamfer = float(self.chamfer_draw.draw(erng))
                self.sim.set_geometry(int(i), tuple(sorted({**task.geometry, "chamfer": chamfer}.items())))
            self.sim.set_fit(int(i), fit, var.form_error)
            self.sim.set_physical(int(i), friction=var.friction, stiffness_scale=var.cup_stiffness_scale)
            targets[row] = start
            self.start[i] = start
            self.cmd[i] = start
            self._pending[i] = start
        self.steps[ids] = 0
        self._ended[ids] = False
        self._queued_task[ids], self._queued_seed[ids], self._queued_error[ids] = -1, -1, np.nan
        if len(ids):
            grasp = self._robot_err[ids, 0]
            self.sim.reset(ids, targets + grasp)
        pose = self.sim.peg_pose()
        self.prev_depth[ids] = -pose[ids, 2]
        zeros = np.zeros(n, dtype=bool)
        raw = self._measured_wrench()
        return self._observe(zeros, zeros, zeros, np.zeros(n, dtype=np.int64), zeros, raw, self._compensated(raw), pose,
                             axes=np.zeros((n, len(FAILURE_AXES)), dtype=bool))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action")
        n = self.num_envs
        if action.shape != (n, 6):
            raise ValueError(f"action must have shape [{self.num_envs}, 6] (flange pose increment), got {tuple(action.shape)}")
        a = action.detach().cpu().numpy().astype(np.float64)
        if not np.isfinite(a).all():
            bad = np.argwhere(~np.isfinite(a))[0]
            raise ValueError(f"action has a non-finite value {a[tuple(bad)]} at env {bad[0]}, component {bad[1]}")
        # state arrays change in place (no attribute rebinding: EnvBase is an nn.Module, whose
        # __setattr__ costs more than the arithmetic here)
        cmd, steps = self.cmd, self.steps
        cmd += np.minimum(np.maximum(a, -self._step_limit), self._step_limit)  # = np.clip, a is finite
        ctrl = self._robot_command()
        err = self.sim.step(ctrl)
        steps += 1
        ep = self.config.episode
        # one rotation call for the cup (peg pose) and the commanded flange (sensor frame, Eq. 4)
        rot = rot_xyz(np.concatenate([self.sim.qpos[:, 3:6], cmd[:, 3:6]]))
        pose = self.sim.peg_pose(rot[:n])
        depth = -pose[:, 2]
        fault = self._faults(err, pose)
        success = (depth >= ep.success_depth) & ~fault
        raw = self._measured_wrench(rot[n:])
        wrench_c = self._compensated(raw, rot[n:])
        vis = self._vision_gt(pose)
        # Table 2's F'_S,max on the mean-filtered F'_S, F_z exempt for an interference peg past the rim
        # (the rule and its evidence: fitrl.envs.limits)
        edge = self._force_check.section_depth(pose)
        # which bound: [N, 10] = the six F'_S axes, then the four V_P axes (FAILURE_AXES)
        axes = np.empty((n, len(FAILURE_AXES)), dtype=bool)
        axes[:, :6] = self._force_check.axes(wrench_c, pose, self.sim.slot_fit, self.steps, edge)
        np.greater(np.abs(vis), self._vision_limit, out=axes[:, 6:])
        over_f, over_v = axes[:, :6].any(axis=1), axes[:, 6:].any(axis=1)
        failure = ~success & ~fault & (over_f | over_v)
        axes &= failure[:, None]
        truncated = ~success & ~failure & ~fault & (self.steps >= ep.max_steps)
        code = np.where(fault, 4, np.where(failure & over_f, 1, np.where(failure, 2, np.where(truncated, 3, 0))))
        reward = self._reward(depth, wrench_c, success, failure, truncated, edge)
        reward[fault] = 0.0
        self.prev_depth[:] = np.where(fault, self.prev_depth, depth)
        self._ended |= success | failure | truncated | fault
        out = self._observe(success, failure, fault, code, truncated, raw, wrench_c, pose, vis, axes)
        out.set("reward", torch.from_numpy(reward.astype(np.float32).reshape(n, 1)))
        return out

    # -- pieces -------------------------------------------------------------------------------
    def _faults(self, err: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Per-slot physics fault: a MuJoCo warning, a non-finite state, a runaway speed or a peg out
        of the cell (NaN counts as over every bound); warns with the reasons when a slot whose episode is
        still running faults (a slot that a batch steps on past its end is flagged but not warned about)."""
        ep, qp, qv = self.config.episode, self.sim.qpos, self.sim.qvel
        finite = np.isfinite(qp).all(axis=1) & np.isfinite(qv).all(axis=1)
        speed = np.sqrt(np.add.reduce(qv[:, :3] * qv[:, :3], axis=1))
        left = ~(np.abs(pose[:, 0:2]).max(axis=1) <= 3e-3) | ~(pose[:, 2] <= 5e-3)
        fast = ~(speed <= ep.fault_speed)
        fault = err | ~finite | fast | left
        running = ~self._ended
        if (fault & running).any():
            reasons = {"mujoco warning": err, "non-finite state": ~finite, f"speed > {ep.fault_speed} m/s": fast,
                       "peg left the cell": left}
            why = "; ".join(f"{k}: {np.nonzero(v & running)[0].tolist()}" for k, v in reasons.items()
                            if (v & running).any())
            warnings.warn(f"physics fault ({why}): those episodes end with physics_fault", RuntimeWarning)
        return fault

    def _robot_command(self) -> np.ndarray:
        """Cup-actuator targets: the flange command, delayed by the latency, plus robot
        repeatability/tracking error and the grasp offset of the peg in the cup (unknown to the robot)."""
        sent = np.where(self._latency[:, None], self._pending, self.cmd)
        self._pending[:] = self.cmd
        err = self._robot_err[self._rows, np.minimum(self.steps, self._robot_err.shape[1] - 1)]
        return sent + err

    def _measured_wrench(self, r_cmd: np.ndarray | None = None) -> np.ndarray:
        """The F/T reading: simulated wrench + per-episode tare residual + drift·t + white noise (per axis).
        ``r_cmd``: ``rot_xyz(self.cmd[:, 3:6])`` if already computed."""
        w = self.sim.sensor_wrench(self.cmd, r_cmd)
        k = np.minimum(self.steps, self._ft_noise.shape[1] - 1)
        w += self._ft_bias + self._ft_drift * (self.steps * self.variation.control_dt)[:, None]
        w += self._ft_noise[self._rows, k]
        return w

    def _compensated(self, wrench: np.ndarray, r_cmd: np.ndarray | None = None) -> np.ndarray:
        """Eq. 4 on a reading taken at the current command; ``r_cmd`` as in :meth:`_measured_wrench`."""
        g = self.config.geometry
        com_lever = self.config.cup.sensor_lever - 0.5 * g.peg_height
        return gravity_compensate(wrench, self.sim.peg_weight() / 9.81, com_lever,
                                  rot_xyz(self.cmd[:, 3:6]) if r_cmd is None else r_cmd)

    def _vision_gt(self, pose: np.ndarray) -> np.ndarray:
        s = self.config.camera.scale_px_per_mm * 1e3
        # = [−x·s, −y·s, −deg(α), −deg(β)] (np.degrees multiplies by 180/π)
        return pose[:, [0, 1, 3, 4]] * np.array([-s, -s, -180.0 / np.pi, -180.0 / np.pi])

    def depth_estimate(self) -> np.ndarray:
        """Depth the robot infers from its flange height (zero pose: peg bottom at the mouth)."""
        return -self.cmd[:, 2]

    def _reward(self, depth, wrench_c, success, failure, timeout, edge_depth) -> np.ndarray:
        """Eq. 15 (+ the failure-margin term where ``margin_weight`` > 0); ``edge_depth``: the peg section's
        depth below the mouth (the force check's)."""
        ep, g = self.config.episode, self.config.geometry
        lever = insertion_point_lever(self.config.cup.sensor_lever, self.depth_estimate(), g.peg_height)
        wp = wrench_at_insertion_point(wrench_c, lever)
        exempt = axial_reward_exempt(edge_depth, self.sim.slot_fit, ep.rim_depth, ep.axial_reward_exempt)
        fz = np.where(exempt, 0.0, wp[:, 2])
        fnorm = np.sqrt(wp[:, 0] ** 2 + wp[:, 1] ** 2 + fz**2)
        mnorm = np.linalg.norm(wp[:, 3:6], axis=1)
        progress_mm = (np.maximum(depth, 0.0) - np.maximum(self.prev_depth, 0.0)) * 1e3  # = np.clip(·, 0, None)
        r = ep.k_insert_per_mm * progress_mm - ep.k_force * fnorm - ep.k_moment * mnorm - ep.step_penalty
        r = r + np.where(success, ep.success_reward, 0.0) + np.where(failure, ep.failure_reward, 0.0)
        if self.margin_weight > 0.0:  # beyond Eq. 15: fitrl.envs.margin (the force check's filtered F'_S)
            applies = axial_limit_applies(edge_depth, self.sim.slot_fit, ep.rim_depth)
            r = r - margin_penalty(self._force_check.last_filtered, self._force_limit, applies,
                                   weight=self.margin_weight, start=self.margin_start)
        return r + np.where(timeout, ep.timeout_reward, 0.0)

    def _observe(self, success, failure, fault, code, truncated, wrench, wrench_c, pose, vis=None,
                 axes=None) -> TensorDict:
        """The step's output; ``axes``: the ``("info", "failure_axes")`` bools ``[N, 10]`` (default none over)."""
        n = self.num_envs
        vis = self._vision_gt(pose) if vis is None else vis
        if axes is None:
            axes = np.zeros((n, len(FAILURE_AXES)), dtype=bool)
        bad = fault | ~np.isfinite(pose).all(axis=1)
        any_bad = bool(bad.any())

        def t(x):  # float64 [N, k] -> a fresh float32 tensor, zeroed on faulted rows
            if any_bad:
                x = np.where(bad.reshape((-1,) + (1,) * (np.ndim(x) - 1)), 0, x)
            return torch.from_numpy(np.array(x, dtype=np.float32, order="C"))

        def b(x):
            return torch.from_numpy(np.array(x, dtype=bool).reshape(n, 1))

        # every entry below is a fresh CPU tensor of its spec's shape and dtype (tests/test_agent_env_fast.py
        # checks them against the specs): on a CPU env the tensordicts skip the per-entry validation, as
        # TorchRL's own GymLikeEnv._step builds its output (``_new_unsafe``)
        cpu = self.device.type == "cpu"

        def sub(d):
            return TensorDict._new_unsafe(d, batch_size=self.batch_size, device=self.device) if cpu else d

        term = success | failure | fault
        return (TensorDict._new_unsafe if cpu else TensorDict)(
            {
                "sensor": sub({"wrench": t(wrench), "wrench_comp": t(wrench_c)}),
                "robot": sub({"flange_disp": t(self.cmd - self.start), "flange_pose": t(self.cmd),
                              "depth_est": t(self.depth_estimate()[:, None])}),
                "privileged": sub({
                    "peg_pose": t(pose),
                    "depth": t(-pose[:, 2:3]),
                    "fit_amount": t(self.sim.slot_fit[:, None]),
                    "vision_gt": t(vis),
                }),
                "task_id": torch.from_numpy(self.slot_task.copy()),
                "step_count": torch.from_numpy(self.steps.reshape(n, 1).copy()),
                "episode_seed": torch.from_numpy(self.episode_seed.copy()),
                "info": sub({"success": b(success), "failure": b(failure), "physics_fault": b(fault),
                             "failure_code": torch.from_numpy(np.array(code, dtype=np.int64).reshape(n, 1)),
                             "failure_axes": torch.from_numpy(axes)}),
                "done": b(term | truncated),
                "terminated": b(term),
                "truncated": b(truncated),
            },
            batch_size=self.batch_size,
            device=self.device,
        )
