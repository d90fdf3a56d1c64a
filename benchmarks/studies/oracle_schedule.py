"""Headroom of the residual action space: a privileged two-phase k_F,z schedule on every subtask.

A hand-made gain schedule that reads the *true* insertion depth (``("privileged", "depth")``, which
no policy sees; the learned policy gets the robot's depth estimate in s̄_t): k_F,z = ``entry`` while
the peg is less than ``switch`` deep (soft landing on the chamfer and rim), ``inside`` below it (fast
insertion against the interference force), every other gain at k̂. It shows what a depth-dependent
gain schedule inside ``controller.residual_fraction`` can reach, i.e. whether the ≥ 95 % target is
in the action space at all. ``--depth observed`` switches on the robot's own depth estimate
(``("robot", "depth_est")``, from the flange height, in s̄_t) instead, over a range of switch depths:
whether the schedule is reachable from what the policy sees (the estimate includes the cup's
compression, so the switch lies deeper). ``--tasks groups`` (or a comma list such as ``G6,G7``) runs the
same schedules on Table 6's groups instead of T1–T4: whether one schedule of the robot's own signals
serves the group beyond the trained range (G6) and the hole without chamfer (G7) together. Prints JSON::

    {"variation", "trials", "seed", "depth", "settings": [{"residual_fraction", "k_Fz_entry",
     "k_Fz_inside", "switch_mm", "per_task": {T: {"success", "failures": {name: count}, "mean_steps"}},
     "worst_task_success"}], "seconds"}

Written with its ``provenance`` to ``benchmarks/results/oracle_schedule.json`` (``--depth observed``:
``oracle_schedule_observed.json``; groups add ``_groups``, a list ``_G6-G7``, ``--switch-mm 0.8``
``_switch0.8``, a variation other than realistic ``_<variation>``; ``--result PATH``, ``-``: no file).

Usage: python -m benchmarks.studies.oracle_schedule --trials 50 [--depth observed] [--tasks groups]
"""

from __future__ import annotations

import argparse
import time
from typing import Callable

import numpy as np
import torch

from fitrl.transforms.agent_env import make_agent_env
from fitrl.envs import FitRange, VariationConfig, decompose_fit_range
from fitrl.envs.config import EpisodeConfig
from fitrl.envs.tasks import Task, batch_groups, fit_sweep
from fitrl.envs.peg_env import FAILURE_CODES
from fitrl.episodes.rollout import evaluate_tasks, zero_policy
from fitrl.transforms.controller import (DEFAULT_K_HAT, GAIN_HIGH, GAIN_LOW, GAIN_NAMES, FVFCController,
                                       gains_from_action)
from fitrl.common.provenance import write_and_print
from benchmarks import RESULTS


KFZ = GAIN_NAMES.index("k_Fz")

# (residual_fraction, a_Fz entry, a_Fz inside, switch depth in mm): the schedule as residual actions
# (Eq. 14: a = -1 the range's stiff end, 0 k̂, +1 its soft end), so it follows k̂ when the cell is refitted;
# the first row is k̂ (FVFC-CP). Under the first cell's k̂ (k_Fz 6e-6) these are the k_Fz pairs
# 6e-6 / 6e-6, 9e-6 / 3e-6, 1.05e-5 / 1.5e-6, 1.2e-5 / 0 (three switch depths), 1.2e-5 / 1.2e-5 and 0 / 0.
SETTINGS = [
    (0.2, 0.0, 0.0, 0.2),
    (0.2, 1.0, -1.0, 0.2),
    (0.3, 1.0, -1.0, 0.2),
    (0.4, 1.0, -1.0, 0.2),
    (0.4, 1.0, -1.0, 0.1),
    (0.4, 1.0, -1.0, 0.5),
    (0.4, 1.0, 1.0, 0.2),
    (0.4, -1.0, -1.0, 0.2),
]


#: --depth observed: the bang-bang schedule over switch depths of the robot's estimate (mm)
def bang_bang(switch_mm: float) -> tuple[float, float, float, float]:
    """The observed-depth setting: the full residual range (0.4), k_F,z at its soft end until ``switch_mm``,
    then at its stiff end."""
    return (0.4, 1.0, -1.0, switch_mm)


OBSERVED_SETTINGS = [bang_bang(d) for d in (0.2, 0.4, 0.6, 0.8, 1.0, 1.5, 2.5)]
DEPTH_KEYS = {"true": ("privileged", "depth"), "observed": ("robot", "depth_est")}


def kfz_of(action: float, fraction: float) -> float:
    """The k_F,z that the residual action ``action`` ∈ [−1, 1] gives with ``fraction`` (Eq. 14, residual map).

    >>> kfz_of(0.0, 0.4) == float(DEFAULT_K_HAT[KFZ])
    True
    """
    if not -1.0 <= action <= 1.0:
        raise ValueError(f"a_Fz = {action:g} is outside [-1, 1]")
    a = torch.zeros(len(GAIN_NAMES))
    a[KFZ] = action
    return float(gains_from_action(a, DEFAULT_K_HAT, residual_fraction=fraction)[KFZ])


def action_for(k_fz: float, fraction: float) -> float:
    """The residual action a_Fz ∈ [−1, 1] that gives ``k_fz`` (Eq. 14, residual map); a value outside the
    range around k̂ is an error naming it.

    >>> action_for(float(DEFAULT_K_HAT[KFZ]), 0.4)
    0.0
    """
    half = fraction * 0.5 * float(GAIN_HIGH[KFZ] - GAIN_LOW[KFZ])
    a = (k_fz - float(DEFAULT_K_HAT[KFZ])) / half
    if not -1.0 - 1e-6 <= a <= 1.0 + 1e-6:
        raise ValueError(f"k_Fz = {k_fz:g} is outside residual_fraction {fraction} around k̂ "
                         f"([{float(DEFAULT_K_HAT[KFZ]) - half:g}, {float(DEFAULT_K_HAT[KFZ]) + half:g}])")
    return float(np.clip(a, -1.0, 1.0))


def with_kfz_schedule(policy: Callable, a_entry: float, a_inside: float, switch_mm: float,
                      depth_key=DEPTH_KEYS["true"]) -> Callable:
    """``policy`` with its k_F,z action replaced: ``a_entry`` while ``td[depth_key]`` is less than
    ``switch_mm`` deep, ``a_inside`` below it (residual actions in [−1, 1]); its other actions kept."""

    def scheduled(td):
        td = policy(td)
        depth = td[depth_key].reshape(-1)
        a = td["action"].clone()
        a[:, KFZ] = torch.where(depth < switch_mm * 1e-3, a_entry, a_inside)
        td.set("action", a)
        return td
    return scheduled


def schedule_policy(a_entry: float, a_inside: float, switch_mm: float, depth_key=DEPTH_KEYS["true"]) -> Callable:
    """``policy_for(env)`` of the two-phase schedule: :func:`with_kfz_schedule` on the constant policy
    a = 0, i.e. every other gain at k̂."""
    def policy_for(env):
        return with_kfz_schedule(zero_policy(env.action_spec.shape[-1]), a_entry, a_inside, switch_mm, depth_key)
    return policy_for


def run_setting(tasks, fraction: float, a_entry: float, a_inside: float, switch_mm: float, trials: int, seed: int,
                variation: VariationConfig, depth_key=DEPTH_KEYS["true"]) -> dict:
    policy_for = schedule_policy(a_entry, a_inside, switch_mm, depth_key)

    def make_env(ts, n, slot_tasks):
        return make_agent_env(ts, n, controller=FVFCController(residual_fraction=fraction), vision="analytic",
                              variation=variation, slot_tasks=slot_tasks, seed=seed)

    # one batch per geometry variant (G7's hole, G8's peg), every trial of a variant at once
    _, recs = evaluate_tasks(make_env, policy_for, "oracle", tasks, trials, seed, max_envs=len(tasks) * trials)
    per_task = {}
    for t in tasks:
        rs = [r for r in recs if r.task == t.name]
        fails: dict[str, int] = {}
        for r in rs:
            if not r.success:
                fails[FAILURE_CODES[r.failure_code]] = fails.get(FAILURE_CODES[r.failure_code], 0) + 1
        per_task[t.name] = {"success": float(np.mean([r.success for r in rs])), "failures": fails,
                            "mean_steps": float(np.mean([r.steps for r in rs]))}
    return {"residual_fraction": fraction, "k_Fz_entry": kfz_of(a_entry, fraction),
            "k_Fz_inside": kfz_of(a_inside, fraction), "switch_mm": switch_mm,
            "per_task": per_task, "worst_task_success": min(v["success"] for v in per_task.values())}


def select_tasks(spec: str) -> list[Task]:
    """A comma list of task sets and names: ``subtasks`` (T1–T4 of the default fit range), ``groups``
    (G1–G8 of Table 6), ``sweep`` (9 fits over the trained range, as ``benchmarks/reproduce/seeds.py
    --sweep-points 9``) or single names such as ``G6``; e.g. ``subtasks,groups,sweep`` or ``G6,G7``."""
    fr = FitRange()
    sets = {"subtasks": decompose_fit_range(fr), "groups": batch_groups(), "sweep": fit_sweep(fr.low, fr.high, 9)}
    pool = {t.name: t for ts in sets.values() for t in ts}
    out: dict[str, Task] = {}  # in order of first mention, each task once
    for item in (n.strip() for n in spec.split(",") if n.strip()):
        if item not in sets and item not in pool:
            raise SystemExit(f"oracle_schedule.py: --tasks={spec!r}: unknown {item!r}; allowed: "
                             f"{', '.join(sets)} or names {', '.join(pool)}")
        for t in sets.get(item, [pool.get(item)]):
            out.setdefault(t.name, t)
    if not out:
        raise SystemExit(f"oracle_schedule.py: --tasks={spec!r}: no task")
    return list(out.values())


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--trials", type=int, default=50)
    p.add_argument("--seed", type=int, default=9)
    p.add_argument("--variation", default="realistic")
    p.add_argument("--depth", choices=sorted(DEPTH_KEYS), default="true",
                   help="switch on the true depth (privileged) or on the robot's estimate (observed)")
    p.add_argument("--tasks", default="subtasks",
                   help="comma list of subtasks (T1-T4), groups (G1-G8 of Table 6), sweep (9 fits over the trained "
                        "range) and task names, e.g. G6,G7")
    p.add_argument("--switch-mm", default=None,
                   help="with --depth observed: comma list of switch depths (mm) instead of the default seven")
    p.add_argument("--result", default=None, help="where the JSON goes (default benchmarks/results/"
                   "oracle_schedule[_observed][_groups][_<variation> unless realistic].json; '-': print only)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.time()
    tasks = select_tasks(args.tasks)
    var = VariationConfig.from_name(args.variation)
    settings = SETTINGS if args.depth == "true" else OBSERVED_SETTINGS
    if args.switch_mm is not None:
        if args.depth != "observed":
            raise SystemExit("oracle_schedule.py: --switch-mm sets the observed-depth schedule: give --depth observed")
        try:
            depths = [float(d) for d in args.switch_mm.split(",") if d.strip()]
        except ValueError:
            raise SystemExit(f"oracle_schedule.py: --switch-mm={args.switch_mm!r}: expected comma-separated numbers")
        h_mm = EpisodeConfig().success_depth * 1e3
        bad = [d for d in depths if not 0.0 < d <= h_mm]
        if not depths or bad:
            raise SystemExit(f"oracle_schedule.py: --switch-mm={args.switch_mm!r}: {bad or 'no depth'} outside "
                             f"(0, {h_mm:g}] mm (the success depth)")
        settings = [bang_bang(d) for d in depths]
    rows = [run_setting(tasks, *s, trials=args.trials, seed=args.seed, variation=var, depth_key=DEPTH_KEYS[args.depth])
            for s in settings]
    tag = "".join(["" if args.depth == "true" else f"_{args.depth}",
                   {"subtasks": "", "groups": "_groups"}.get(args.tasks, "_" + args.tasks.replace(",", "-")),
                   "" if args.switch_mm is None else "_switch" + args.switch_mm.replace(",", "-"),
                   "" if args.variation == "realistic" else f"_{args.variation}"])
    result = args.result or RESULTS / f"oracle_schedule{tag}.json"
    write_and_print(result, {"variation": args.variation, "trials": args.trials, "seed": args.seed,
                             "depth": args.depth, "tasks": [t.name for t in tasks], "settings": rows,
                             "seconds": round(time.time() - t0, 1)}, indent=1)


if __name__ == "__main__":
    main()
