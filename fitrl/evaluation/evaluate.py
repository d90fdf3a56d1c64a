"""Evaluate one method (constant baseline or saved actor) on a task set → the paper's per-cell metrics.

``fitrl evaluate`` (:mod:`fitrl.cli.evaluate`) prints these rows as a table or JSON.

JSON contract: ``{"rows": [{"method", "task", "trials", "success_rate", "mean_reward",
"max_force_n": [x, y, z], "max_moment_nm": [x, y, z], "mean_steps", "failures", "failure_causes",
...}, ...]}`` (rows of batch groups also carry ``"group"``). ``failures`` counts each failed trial once
by its ``failure_code`` (``force_limit``, ``vision_limit``, ``timeout``, ``physics_fault``);
``failure_causes`` splits them by the bound exceeded (:mod:`fitrl.episodes.failure_causes`: per F'_S
and V_P axis, a trial over two bounds at once counted under each).
"""

from __future__ import annotations

from typing import Sequence

from fitrl.envs.cells import cell_sim_config
from fitrl.envs.config import SimConfig
from fitrl.envs.tasks import Task
from fitrl.envs.variation import VariationConfig
from fitrl.episodes import CellResult, EpisodeRecord, actor_policy, evaluate_tasks, make_policy_env, zero_policy
from fitrl.episodes.failure_causes import format_counts
from fitrl.models.saved_actor import load_actor
from fitrl.training.factory import ALGO_METHODS
from fitrl.training.kept import resolve_which
from fitrl.transforms.agent_env import make_agent_env
from fitrl.transforms.controller import FVFCController
from fitrl.transforms.methods import DEFAULT_CELL, method_spec


def select_tasks(names: Sequence[str], all_tasks: Sequence[Task]) -> list[Task]:
    """The tasks of ``all_tasks`` named ``names``, in that order (an unknown name is an error listing the known)."""
    by_name = {t.name: t for t in all_tasks}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise ValueError(f"unknown task(s) {unknown}; allowed: {', '.join(by_name)}")
    return [by_name[n] for n in names]


# the algorithm a run folder's actor_meta.json names -> the method its actor is evaluated as
RUN_METHOD = {**ALGO_METHODS, "distilled": "fvfc-mtrl-pd"}


def check_run_method(method: str, meta: dict, run_dir) -> None:
    """Refuse to report a run's actor under another method's label (e.g. an MTSAC run as ``mdrl``)."""
    algo = meta.get("algo")
    expected = RUN_METHOD.get(algo)
    if expected is None:
        raise ValueError(f"{run_dir}: actor_meta.json names algo={algo!r}; known: {', '.join(RUN_METHOD)}")
    if method != expected:
        raise ValueError(f"{run_dir} holds a {algo!r} actor, which is evaluated as --method {expected}, "
                         f"not {method!r}")


def evaluate_method(method: str, tasks: Sequence[Task], trials: int, seed: int, variation: VariationConfig,
                    vision: str = "analytic", run_dir: str | None = None, which: str = "best", k_hat=None,
                    keep_traces: bool = False, max_envs: int = 200, groups: Sequence[str] | None = None,
                    config: SimConfig | None = None, cell: str | None = None
                    ) -> tuple[list[CellResult], list[EpisodeRecord]]:
    """Evaluate one method on ``tasks``; learned methods load their actor (and controller) from ``run_dir``.

    A multi-task actor (fvfc-mtrl) is given the task id, so ``tasks`` must be its training task list.
    A learned actor runs in the episode geometry it was trained in (its ``actor_meta.json``); a
    constant method in cell ``cell`` (:mod:`fitrl.envs.cells`, default ``realistic``) with that cell's tuned
    gains (unless ``k_hat`` is given), its episodes in ``config`` where given, else in the cell's
    :class:`~fitrl.envs.config.SimConfig`.
    """
    spec = method_spec(method, k_hat=k_hat, cell=cell or DEFAULT_CELL)
    if not spec.learned and config is None and cell is not None:
        config = cell_sim_config(cell)
    if spec.learned:
        if run_dir is None:
            raise ValueError(f"method {method!r} is learned: give its run folder (--run RUN_DIR)")
        actor, meta = load_actor(run_dir, resolve_which(run_dir, which))
        check_run_method(method, meta, run_dir)
        pol = actor_policy(actor, meta)

        def make_env(ts, n, slot_tasks):
            return make_policy_env(meta, ts, n, seed=seed, vision=vision, variation=variation, slot_tasks=slot_tasks)

        def policy_for(env):
            return pol
    else:
        def make_env(ts, n, slot_tasks):
            ctrl = FVFCController(mode=spec.controller_mode, k_hat=spec.k_hat)
            return make_agent_env(ts, n, controller=ctrl, vision=vision, variation=variation, config=config,
                                  task_encoding=spec.task_encoding, slot_tasks=slot_tasks, seed=seed)

        def policy_for(env):
            return zero_policy(env.action_spec.shape[-1])

    return evaluate_tasks(make_env, policy_for, method, list(tasks), trials, seed, max_envs=max_envs,
                          keep_traces=keep_traces, groups=groups)


def format_rows(rows: Sequence[dict]) -> str:
    """The rows of :meth:`~fitrl.episodes.CellResult.row` as the fixed-width table ``fitrl evaluate`` prints
    (the failure causes last, :func:`~fitrl.episodes.failure_causes.format_counts`)."""
    head = (f"{'method':<13}{'task':<6}{'n':>4}{'success':>9}{'reward':>9}{'|Fx|':>7}{'|Fy|':>7}{'|Fz|':>7}"
            f"{'|Mx|':>8}{'|My|':>8}{'|Mz|':>8}{'steps':>7}  failure causes")
    out = [head, "-" * len(head)]
    f = lambda v, w, p: f"{'-':>{w}}" if v is None else f"{v:>{w}.{p}f}"  # noqa: E731
    for r in rows:
        fx, mx = r["max_force_n"], r["max_moment_nm"]
        causes = format_counts(r.get("failure_causes") or {})
        out.append((f"{r['method']:<13}{r.get('group') or r['task']:<6}{r['trials']:>4}{r['success_rate']:>9.2f}"
                    f"{r['mean_reward']:>9.2f}{f(fx[0], 7, 3)}{f(fx[1], 7, 3)}{f(fx[2], 7, 3)}{f(mx[0], 8, 4)}"
                    f"{f(mx[1], 8, 4)}{f(mx[2], 8, 4)}{f(r['mean_steps'], 7, 1)}  {causes}").rstrip())
    return "\n".join(out)






__all__ = ["RUN_METHOD", "check_run_method", "evaluate_method", "format_rows", "select_tasks"]
