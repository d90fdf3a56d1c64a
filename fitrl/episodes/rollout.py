"""Seeded episodes of a policy (paper §4.3–4.4): any method on any task set, trials in parallel envs.

Every method sees the same seeded episodes: trial k of task j always gets the episode seed
``episode_seed(seed, j, k)``, which fixes the initial misalignment and the per-episode variation. j is
the task's ``episode_key`` (T_j: j − 1, G_i: i − 1; :func:`episode_keys`), so a subtask evaluated alone
replays the episodes it has among all four.

Per cell (method × task): success rate, mean reward, mean over successful trials of the max
|F_x|, |F_y|, |F_z| (N) and |M_x|, |M_y|, |M_z| (Nm), mean control steps, and the interference force
(mean raw F'_z at 1.5–4 mm depth).

Which signal the maxima read (JSON keys are the public contract):

====================================  =========================================================================
``max_force_n``, ``max_moment_nm``    the signal the controller uses, as the paper's Tables 4–5 report it:
                                      F_P, M_P = the mean-filtered, gravity-compensated wrench moved to O_P
                                      (Eqs. 4–5, ``("force", "wrench_p")`` of ``InsertionPointForce``)
``raw_max_force_n``,                  the same Eqs. 4–5 on each unfiltered reading (``("force",
``raw_max_moment_nm``                 "wrench_p_raw")``): forces are the raw F'_S these keys held before
                                      (moments, then taken at O_S, are now at O_P like the filtered ones)
``sensor_max_moment_nm``              the moments of the filtered F'_S at the sensor origin O_S (``("force",
                                      "wrench_s")``, Eq. 4 before Eq. 5's transport): the frame the failure
                                      limit reads, and the one whose |M| / |F| ratio the paper's Tables 4–5
                                      show (48–60 mm for every method, docs/simulator.md, "Moments at the
                                      sensor"); forces are the same vector at O_S and O_P
====================================  =========================================================================

Both maxima run over every reading of the episode, the reset reading included (the mean filter's
history starts from it), so per axis and step a filtered value is a mean of raw readings and its
maximum never exceeds the raw maximum, up to what changes inside the 3-step window: the O_P lever
(≤ 2 × 25 µm of 40 mm, 0.1 % of a moment's force term) and the flange rotation the weight is removed
with (≤ 2 × 0.2° on the 2.5 g peg: ≤ 2e-4 N), both below the sensor noise.
The F/T noise floor these metrics sit on is that of ``fitrl.envs.variation.FT_SENSOR``
(``benchmarks/results/force_floor.json``).
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, field
from typing import Callable, Iterator, Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import ExplorationType, set_exploration_type

from fitrl.envs.tasks import Task
from fitrl.episodes.failure_causes import axes_over, failure_causes

Policy = Callable[[TensorDictBase], TensorDictBase]


def episode_seed(seed: int, task_index: int, trial: int) -> int:
    """The episode seed of trial ``trial`` of task ``task_index`` under run seed ``seed`` (62 bits of
    BLAKE2b, so every method and every batching replays the same episode)."""
    h = hashlib.blake2b(f"{seed}/{task_index}/{trial}".encode(), digest_size=8).digest()
    return int.from_bytes(h, "little") >> 2


def episode_keys(tasks: Sequence[Task]) -> list[int]:
    """The ``episode_seed`` task index of each of ``tasks``: its ``episode_key``, else its position.

        >>> from fitrl.envs.tasks import FitRange, decompose_fit_range
        >>> t1, t2, t3, t4 = decompose_fit_range(FitRange())
        >>> episode_keys([t2, t4]), episode_keys([Task("a", 0.0), Task("b", 1e-5)])
        ([1, 3], [0, 1])
    """
    return [j if t.episode_key is None else int(t.episode_key) for j, t in enumerate(tasks)]


@dataclass
class EpisodeRecord:
    """One episode of :func:`run_episodes`: outcome, return, steps and the force/moment maxima (module doc)."""

    task: str
    trial: int
    success: bool
    failure_code: int
    reward: float
    steps: int
    max_force: list[float]  #: filtered, at O_P (the controller's signal)
    max_moment: list[float]
    interference_force: float | None
    episode_seed: int
    trace: dict | None = None
    raw_max_force: list[float] | None = None  #: unfiltered, at O_P
    raw_max_moment: list[float] | None = None
    failure_axes: list[str] | None = None  #: the bounds over at the failing step (``FAILURE_AXES`` names)
    sensor_max_moment: list[float] | None = None  #: filtered F'_S moments at O_S


@dataclass
class CellResult:
    """One cell (method × task) of :func:`summarise`: the per-task numbers of the paper's Tables 4–6."""

    method: str
    task: str
    trials: int
    success_rate: float
    mean_reward: float
    max_force_n: list[float | None]
    max_moment_nm: list[float | None]
    mean_steps: float | None
    interference_force_n: float | None = None
    group: str | None = None
    fit_mm: float | None = None
    raw_max_force_n: list[float | None] = field(default_factory=lambda: [None] * 3)
    raw_max_moment_nm: list[float | None] = field(default_factory=lambda: [None] * 3)
    sensor_max_moment_nm: list[float | None] = field(default_factory=lambda: [None] * 3)
    extra: dict = field(default_factory=dict)

    def row(self) -> dict:
        """The JSON row (``fitrl evaluate --json``): the fields, ``extra`` merged in, no ``group`` if unset."""
        d = asdict(self)
        extra = d.pop("extra")
        if d["group"] is None:
            d.pop("group")
        d.update(extra)
        return d


def zero_policy(action_dim: int) -> Policy:
    """The policy of the constant-gain baselines (FVFC-CP, FBCC): a = 0 ↦ k̂."""

    def policy(td: TensorDictBase) -> TensorDictBase:
        td.set("action", torch.zeros(*td.batch_size, action_dim))
        return td

    return policy


@dataclass
class Step:
    """One control step of :func:`rollout_steps` (all arrays are per env slot, ``[N]``)."""

    t: int  #: 0-based step index
    td: TensorDictBase  #: root: the state acted on and its ``"action"``; ``"next"``: what the step returned
    live: np.ndarray  #: bool: the slot's episode had not ended before this step (its ``"next"`` is real)
    ended: np.ndarray  #: bool: the slot's episode ended at this step (``live`` and ``("next", "done")``)


def rollout_steps(env, policy: Policy, td: TensorDictBase | None = None, max_steps: int | None = None,
                  exploration: ExplorationType = ExplorationType.DETERMINISTIC) -> Iterator[Step]:
    """Step a batched env with ``policy`` until every slot's episode has ended; yield each :class:`Step`.

    The one rollout loop of fitrl (``run_episodes``, DAgger, the physics check and the benchmarks use it).
    ``td``: the reset TensorDict to start from (``None``: ``env.reset()``; queue per-slot reset options
    with ``base_env.queue_reset(...)`` first). Each slot runs one episode: after its ``"done"`` it keeps
    stepping (the batch steps together) but ``live`` is false, so skip it. Stops after ``max_steps``
    (default: the base env's ``config.episode.max_steps``). ``policy`` and ``env.step`` run under
    ``torch.no_grad()`` and ``exploration``; the caller's code between steps does not.

    Examples:
        >>> from fitrl.envs import PegInHoleEnv, Task, VariationConfig
        >>> task = Task("T", 2e-5, max_offset=0.0, max_tilt_deg=0.0)          # +0.02 mm clearance, aligned
        >>> env = PegInHoleEnv([task], num_envs=2, variation=VariationConfig.none(), seed=0)
        >>> push = torch.zeros(2, 6); push[:, 2] = -5e-5                      # straight down, 50 µm a step
        >>> for s in rollout_steps(env, lambda td: td.set("action", push)):
        ...     depth = s.td["next", "privileged", "depth"][s.live]          # only the running episodes
        >>> s.t + 1, env.config.episode.min_steps(), bool(s.td["next", "info", "success"].all())  # the fastest
        (80, 80, True)
    """
    base = getattr(env, "base_env", env)
    if max_steps is None:
        max_steps = base.config.episode.max_steps
    n = env.batch_size[0]
    done = np.zeros(n, dtype=bool)
    if td is None:
        td = env.reset()
    for t in range(max_steps):
        with torch.no_grad(), set_exploration_type(exploration):
            td = env.step(policy(td))
        live = ~done
        ended = live & td["next", "done"].reshape(n).numpy()
        done |= ended
        yield Step(t, td, live, ended)
        if done.all():
            return
        td = env.step_mdp(td)


FILTERED_KEY = ("force", "wrench_p")
RAW_KEY = ("force", "wrench_p_raw")
SENSOR_KEY = ("force", "wrench_s")


def _wrench(td: TensorDictBase, key) -> np.ndarray:
    if key not in td.keys(True):
        raise ValueError(f"the env gives no {key}: the force metrics read the filtered and raw wrench at O_P "
                         f"of fitrl.transforms.InsertionPointForce (make_agent_env adds it)")
    return td.get(key).numpy()


def run_episodes(env, policy: Policy, seeds: Sequence[int], task_ids: Sequence[int], tasks: Sequence[Task],
                 trials: Sequence[int], keep_traces: bool = False, max_steps: int | None = None) -> list[EpisodeRecord]:
    """One seeded episode per env slot (``len(seeds)`` = env batch size), run with :func:`rollout_steps`.

    Slot ``i`` plays task ``tasks[task_ids[i]]`` from episode seed ``seeds[i]`` (trial ``trials[i]``);
    ``keep_traces`` adds each record's per-step ``force`` ``[T, 6]`` (raw F'_S, as before) and ``depth``
    ``[T]`` (NaN after its end). ``env`` must carry :class:`~fitrl.transforms.InsertionPointForce` (the
    maxima: module doc). ``max_steps`` stops every episode early (default: the env's T_max).

    Examples:
        >>> from fitrl.envs import Task, VariationConfig
        >>> from fitrl.transforms.agent_env import make_agent_env
        >>> from fitrl.transforms.controller import FVFCController
        >>> tasks = [Task("T", 2e-5, max_offset=0.0, max_tilt_deg=0.0)]           # +0.02 mm clearance, aligned
        >>> env = make_agent_env(tasks, 2, controller=FVFCController(), variation=VariationConfig.none(), seed=0)
        >>> seeds = [episode_seed(0, 0, k) for k in range(2)]
        >>> recs = run_episodes(env, zero_policy(10), seeds, [0, 0], tasks, range(2))   # a = 0: the gains k̂
        >>> [r.success for r in recs]
        [True, True]
    """
    n = env.batch_size[0]
    base = getattr(env, "base_env", env)
    base.queue_reset(task_id=np.asarray(task_ids), episode_seed=np.asarray(seeds, dtype=np.int64))
    td = env.reset()
    if not np.array_equal(td["task_id"].numpy(), np.asarray(task_ids)):
        raise RuntimeError("reset did not apply the requested task ids")
    ret, steps = np.zeros(n), np.zeros(n, dtype=np.int64)
    maxw = np.abs(_wrench(td, FILTERED_KEY)).astype(np.float64)  # the reset reading starts both maxima
    maxr = np.abs(_wrench(td, RAW_KEY)).astype(np.float64)
    maxs = np.abs(_wrench(td, SENSOR_KEY)).astype(np.float64)
    inter_sum, inter_cnt = np.zeros(n), np.zeros(n)
    success, code = np.zeros(n, dtype=bool), np.zeros(n, dtype=np.int64)
    axes = np.zeros((n, td["info", "failure_axes"].shape[-1]), dtype=bool)
    traces = {"force": [], "depth": []} if keep_traces else None
    for s in rollout_steps(env, policy, td, max_steps=max_steps):
        nxt, live, new = s.td["next"], s.live, s.ended
        w = nxt["sensor", "wrench_comp"].numpy()
        d = nxt["privileged", "depth"].squeeze(-1).numpy()
        maxw[live] = np.maximum(maxw[live], np.abs(_wrench(nxt, FILTERED_KEY)[live]))
        maxr[live] = np.maximum(maxr[live], np.abs(_wrench(nxt, RAW_KEY)[live]))
        maxs[live] = np.maximum(maxs[live], np.abs(_wrench(nxt, SENSOR_KEY)[live]))
        band = live & (d > 1.5e-3) & (d < 4e-3)
        inter_sum[band] += w[band, 2]
        inter_cnt[band] += 1
        ret[live] += nxt["reward"].squeeze(-1).numpy()[live]
        steps[live] += 1
        if traces is not None:
            traces["force"].append(np.where(live[:, None], w, np.nan))
            traces["depth"].append(np.where(live, d, np.nan))
        success[new] = nxt["info", "success"].squeeze(-1).numpy()[new]
        code[new] = nxt["info", "failure_code"].squeeze(-1).numpy()[new]
        axes[new] = nxt["info", "failure_axes"].numpy()[new]
    recs = []
    for i in range(n):
        tr = None
        if traces is not None:
            tr = {"force": np.stack(traces["force"])[:, i], "depth": np.stack(traces["depth"])[:, i]}
        recs.append(EpisodeRecord(
            task=tasks[task_ids[i]].name, trial=int(trials[i]), success=bool(success[i]), failure_code=int(code[i]),
            reward=float(ret[i]), steps=int(steps[i]), max_force=maxw[i, :3].tolist(), max_moment=maxw[i, 3:].tolist(),
            interference_force=float(inter_sum[i] / inter_cnt[i]) if inter_cnt[i] else None,
            episode_seed=int(seeds[i]), trace=tr, failure_axes=axes_over(axes[i]), raw_max_force=maxr[i, :3].tolist(),
            raw_max_moment=maxr[i, 3:].tolist(), sensor_max_moment=maxs[i, 3:].tolist()))
    return recs


def summarise(method: str, task: Task, recs: Sequence[EpisodeRecord], group: str | None = None) -> CellResult:
    """The :class:`CellResult` of ``recs`` (episodes of ``task``): success rate, mean reward, force and
    moment maxima and steps averaged over the successful episodes, failure counts by code (``failures``)
    and by the bound exceeded (``failure_causes``: :func:`~fitrl.episodes.failure_causes.failure_causes`;
    an episode over two bounds counts under each)."""
    ok = [r for r in recs if r.success]

    def mean_of(rows, k):
        return [float(np.mean([r.__dict__[k][a] for r in rows])) for a in range(3)] if rows else [None] * 3

    inter = [r.interference_force for r in recs if r.interference_force is not None]
    codes = np.bincount([r.failure_code for r in recs if not r.success], minlength=5).tolist()
    return CellResult(
        method=method, task=task.name, trials=len(recs), success_rate=len(ok) / max(len(recs), 1),
        mean_reward=float(np.mean([r.reward for r in recs])), max_force_n=mean_of(ok, "max_force"),
        max_moment_nm=mean_of(ok, "max_moment"), mean_steps=float(np.mean([r.steps for r in ok])) if ok else None,
        interference_force_n=float(np.mean(inter)) if (inter and task.fit < 0) else None, group=group,
        fit_mm=task.fit * 1e3, raw_max_force_n=mean_of(ok, "raw_max_force"), raw_max_moment_nm=mean_of(ok, "raw_max_moment"),
        sensor_max_moment_nm=mean_of(ok, "sensor_max_moment"),
        extra={"failures": {"force_limit": codes[1], "vision_limit": codes[2], "timeout": codes[3],
                            "physics_fault": codes[4]},
               "failure_causes": failure_causes(recs)},
    )


def evaluate_tasks(make_env: Callable[..., object], policy_for: Callable[[object], Policy],
                   method: str, tasks: Sequence[Task], trials: int, seed: int, max_envs: int = 200,
                   groups: Sequence[str] | None = None, keep_traces: bool = False
                   ) -> tuple[list[CellResult], list[EpisodeRecord]]:
    """Run ``trials`` episodes of every task (batched, ≤ ``max_envs`` at once) and summarise per task.

    Trial ``k`` of ``tasks[j]`` is ``episode_seed(seed, episode_keys(tasks)[j], k)``.

    ``make_env(tasks, num_envs, slot_tasks)`` builds the env; one batch only holds tasks of one
    geometry variant (MuJoCo's batch needs one model layout), so tasks are grouped by geometry.
    """
    if trials <= 0:
        raise ValueError(f"trials must be > 0, got {trials}")
    by_geometry: dict[tuple, list[int]] = {}
    for j, t in enumerate(tasks):
        by_geometry.setdefault(t.geometry_key, []).append(j)
    keys = episode_keys(tasks)
    recs: list[EpisodeRecord] = []
    for idx in by_geometry.values():
        jobs = [(j, k) for j in idx for k in range(trials)]
        for start in range(0, len(jobs), max_envs):
            chunk = jobs[start:start + max_envs]
            slots = [j for j, _ in chunk]
            env = make_env(tasks, len(chunk), slots)
            recs += run_episodes(env, policy_for(env), [episode_seed(seed, keys[j], k) for j, k in chunk],
                                 slots, tasks, [k for _, k in chunk], keep_traces)
    cells = []
    for j, t in enumerate(tasks):
        cells.append(summarise(method, t, [r for r in recs if r.task == t.name],
                               group=groups[j] if groups else None))
    return cells, recs
