"""``fitrl evaluate``: methods × task sets → the paper's per-cell metrics (table or JSON).

JSON contract: ``{"rows": [{"method", "task", "trials", "success_rate", "mean_reward",
"max_force_n": [x, y, z], "max_moment_nm": [x, y, z], "mean_steps", ...}, ...]}`` (rows of batch
groups also carry ``"group"``).
"""

from __future__ import annotations

import argparse
import json
from typing import Sequence

from fitrl.agent_env import make_agent_env
from fitrl.envs.tasks import FitRange, Task, batch_groups, decompose_fit_range
from fitrl.envs.variation import VariationConfig
from fitrl.evaluation import CellResult, evaluate_tasks, zero_policy
from fitrl.methods import METHODS, method_spec
from fitrl.physics_check import json_safe
from fitrl.transforms.controller import FVFCController


def select_tasks(names: Sequence[str], all_tasks: Sequence[Task]) -> list[Task]:
    by_name = {t.name: t for t in all_tasks}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise ValueError(f"unknown task(s) {unknown}; allowed: {', '.join(by_name)}")
    return [by_name[n] for n in names]


def evaluate_method(method: str, tasks: Sequence[Task], trials: int, seed: int, variation: VariationConfig,
                    vision: str = "analytic", run_dir: str | None = None, which: str = "best", k_hat=None,
                    keep_traces: bool = False, max_envs: int = 200, groups: Sequence[str] | None = None):
    """Evaluate one method on ``tasks``; learned methods load their actor (and controller) from ``run_dir``.

    A multi-task actor (fvfc-mtrl) is given the task id, so ``tasks`` must be its training task list.
    """
    spec = method_spec(method, k_hat=k_hat)
    if spec.learned:
        if run_dir is None:
            raise ValueError(f"method {method!r} is learned: give its run folder (--run RUN_DIR)")
        from fitrl.policies import actor_policy, load_actor, make_policy_env

        actor, meta = load_actor(run_dir, which)
        if method == "fvfc-mtrl-pd" and meta.get("task_encoding"):
            raise ValueError(f"{run_dir} holds a task-conditioned actor; fvfc-mtrl-pd needs the distilled student")
        if method != "fvfc-mtrl-pd" and meta.get("algo") == "distilled":
            raise ValueError(f"{run_dir} holds a distilled student; use it as fvfc-mtrl-pd")
        pol = actor_policy(actor, meta)

        def make_env(ts, n, slot_tasks):
            return make_policy_env(meta, ts, n, seed=seed, vision=vision, variation=variation, slot_tasks=slot_tasks)

        def policy_for(env):
            return pol
    else:
        def make_env(ts, n, slot_tasks):
            ctrl = FVFCController(mode=spec.controller_mode, k_hat=spec.k_hat)
            return make_agent_env(ts, n, controller=ctrl, vision=vision, variation=variation,
                                  task_encoding=spec.task_encoding, slot_tasks=slot_tasks, seed=seed)

        def policy_for(env):
            return zero_policy(env.action_spec.shape[-1])

    return evaluate_tasks(make_env, policy_for, method, list(tasks), trials, seed, max_envs=max_envs,
                          keep_traces=keep_traces, groups=groups)


def format_rows(rows: Sequence[dict]) -> str:
    head = (f"{'method':<13}{'task':<6}{'n':>4}{'success':>9}{'reward':>9}{'|Fx|':>7}{'|Fy|':>7}{'|Fz|':>7}"
            f"{'|Mx|':>8}{'|My|':>8}{'|Mz|':>8}{'steps':>7}")
    out = [head, "-" * len(head)]
    f = lambda v, w, p: f"{'-':>{w}}" if v is None else f"{v:>{w}.{p}f}"  # noqa: E731
    for r in rows:
        fx, mx = r["max_force_n"], r["max_moment_nm"]
        out.append(f"{r['method']:<13}{r.get('group') or r['task']:<6}{r['trials']:>4}{r['success_rate']:>9.2f}"
                   f"{r['mean_reward']:>9.2f}{f(fx[0], 7, 3)}{f(fx[1], 7, 3)}{f(fx[2], 7, 3)}{f(mx[0], 8, 4)}"
                   f"{f(mx[1], 8, 4)}{f(mx[2], 8, 4)}{f(r['mean_steps'], 7, 1)}")
    return "\n".join(out)


def _run(args: argparse.Namespace) -> int:
    methods = [m.strip() for m in args.method.split(",") if m.strip()]
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; allowed: {', '.join(METHODS)}")
    if args.trials <= 0:
        raise ValueError(f"--trials must be > 0, got {args.trials}")
    if args.groups:
        all_groups = batch_groups()
        tasks = select_tasks([t.strip() for t in args.groups.split(",")], all_groups)
        groups = [t.name for t in tasks]
    else:
        tasks = select_tasks([t.strip() for t in args.tasks.split(",")], decompose_fit_range(FitRange()))
        groups = None
    variation = VariationConfig.from_name(args.variation)
    rows: list[dict] = []
    for m in methods:
        cells, _ = evaluate_method(m, tasks, args.trials, args.seed, variation, vision=args.vision, run_dir=args.run,
                                   which=args.which, groups=groups)
        rows += [c.row() for c in cells]
    out = json_safe({"rows": rows})
    print(json.dumps(out, indent=2) if args.json else format_rows(out["rows"]))
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="evaluate methods on subtasks (success, reward, max forces, steps)")
    p.add_argument("--method", default="fvfc-cp,fbcc", help=f"comma-separated, of: {', '.join(METHODS)}")
    p.add_argument("--tasks", default="T1,T2,T3,T4", help="subtasks E1-E4 (named T1..T4)")
    p.add_argument("--groups", default=None, help="batch groups instead of subtasks, e.g. G1,G2,...,G8")
    p.add_argument("--run", default=None, help="run folder of a learned method (fitrl train / distill output)")
    p.add_argument("--which", default="best", choices=["best", "final"], help="checkpoint of a learned method")
    p.add_argument("--trials", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variation", default="realistic", help="none | realistic | one factor name")
    p.add_argument("--vision", default="analytic", choices=["analytic", "rendered", "ground_truth"])
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_run)


__all__ = ["add_parser", "evaluate_method", "format_rows", "select_tasks", "CellResult"]
