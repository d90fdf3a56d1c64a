"""Does the training reward tell the robust k_F,z schedule from the learned one? A swap on a learned actor.

A task-agnostic actor (a student or DR) runs as trained, and again with only its k_F,z replaced by
the bang-bang schedule of ``benchmarks/studies/oracle_schedule.py`` on the robot's depth estimate (1.2e-5 m/N,
soft, until ``--switch-mm``, then 0), its nine other gains its own. Both play the same episodes
(``--seed``, the seed tables' 777 by default) on T1–T4, under the actor's own episode geometry and
reward, and on Table 6's G6 and G7. If the swap costs (almost) no Eq. 15 reward on T1–T4 while it
changes G6 or G7, nothing in training selects one schedule over the other: the groups are decided by
how the actor extrapolates, not by what it was asked to optimise.

Prints JSON::

    {"trials", "seed", "switch_mm", "tasks", "runs": [{"run", "actor": {T: {"success", "mean_reward",
     "mean_steps", "failures"}}, "with_schedule": {...}, "reward_diff": {T: with - actor},
     "success_diff": {T: ...}}], "mean_reward_diff": {T: mean over runs}, "mean_success_diff": {...},
     "seconds"}

written with its provenance to ``benchmarks/results/schedule_on_actor.json`` (``--result PATH``; ``-``:
no file).

    python -m benchmarks.studies.schedule_on_actor --run RUNS/seed0/student-buffer --run RUNS/seed1/student-buffer
"""

from __future__ import annotations

import argparse
import time
from typing import Callable

import torch

from fitrl.episodes.rollout import evaluate_tasks
from fitrl.common.provenance import write_and_print
from fitrl.envs import VariationConfig
from fitrl.envs.config import EpisodeConfig
from fitrl.episodes import actor_policy, make_policy_env
from fitrl.models.saved_actor import load_actor, task_agnostic_problems
from fitrl.transforms.controller import DEFAULT_K_HAT

from benchmarks import RESULTS
from benchmarks.studies import oracle_schedule
from benchmarks.studies.oracle_schedule import DEPTH_KEYS, KFZ, select_tasks

TASKS = "subtasks,G6,G7"


def with_kfz_schedule(policy: Callable, switch_mm: float, fraction: float, entry: float = 1.2e-5,
                      inside: float | None = None) -> Callable:
    """``policy`` with its k_F,z action replaced: ``entry`` while the robot's depth estimate is less than
    ``switch_mm`` deep, ``inside`` below it (default: the residual range's stiff end, a = −1; k_F,z = 0 around the
    k̂ the committed results used) (``oracle_schedule.with_kfz_schedule`` on the observed depth)."""
    a_inside = -1.0 if inside is None else oracle_schedule.action_for(inside, fraction)
    return oracle_schedule.with_kfz_schedule(policy, oracle_schedule.action_for(entry, fraction), a_inside, switch_mm,
                                             DEPTH_KEYS["observed"])


def cells(rows) -> dict:
    return {r.task: {"success": r.success_rate, "mean_reward": r.mean_reward, "mean_steps": r.mean_steps,
                     "failures": r.extra.get("failures", {})} for r in rows}


def swap_one(run: str, tasks, trials: int, seed: int, switch_mm: float, variation: VariationConfig) -> dict:
    actor, meta = load_actor(run, "best")
    ctrl = meta["controller"]
    if ctrl["mode"] != "fvfc" or ctrl["action_map"] != "residual" or not torch.allclose(
            torch.tensor(ctrl["k_hat"]), DEFAULT_K_HAT):
        raise SystemExit(f"schedule_on_actor.py: --run {run!r}: controller {ctrl['mode']!r}, {ctrl['action_map']!r} map; "
                         f"the swap needs the FVFC's residual map around the default k-hat")
    fraction = float(ctrl["residual_fraction"])
    pol = actor_policy(actor, meta)

    def make_env(ts, n, slot_tasks):
        return make_policy_env(meta, ts, n, seed=seed, variation=variation, slot_tasks=slot_tasks)

    own, _ = evaluate_tasks(make_env, lambda env: pol, "actor", tasks, trials, seed)
    swapped, _ = evaluate_tasks(make_env, lambda env: with_kfz_schedule(pol, switch_mm, fraction), "swap",
                                tasks, trials, seed)
    a, b = cells(own), cells(swapped)
    return {"run": run, "residual_fraction": fraction, "actor": a, "with_schedule": b,
            "reward_diff": {t: b[t]["mean_reward"] - a[t]["mean_reward"] for t in a},
            "success_diff": {t: b[t]["success"] - a[t]["success"] for t in a}}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--run", action="append", required=True, help="a task-agnostic actor's run folder; repeatable")
    p.add_argument("--trials", type=int, default=100, help="episodes per cell (>= 1)")
    p.add_argument("--seed", type=int, default=777)
    p.add_argument("--switch-mm", type=float, default=0.9, help="switch depth of the robot's estimate, mm")
    p.add_argument("--variation", default="realistic")
    p.add_argument("--result", default=str(RESULTS / "schedule_on_actor.json"), help="'-': print only")
    a = p.parse_args(argv)
    if a.trials < 1:
        raise SystemExit(f"schedule_on_actor.py: --trials {a.trials}: expected >= 1")
    h_mm = EpisodeConfig().success_depth * 1e3
    if not 0.0 < a.switch_mm <= h_mm:
        raise SystemExit(f"schedule_on_actor.py: --switch-mm {a.switch_mm:g} outside (0, {h_mm:g}] mm (the success depth)")
    problems = task_agnostic_problems(a.run)
    if problems:
        raise SystemExit(f"schedule_on_actor.py: " + "; ".join(problems))
    torch.set_num_threads(1)
    t0 = time.time()
    tasks = select_tasks(TASKS)
    var = VariationConfig.from_name(a.variation)
    runs = [swap_one(r, tasks, a.trials, a.seed, a.switch_mm, var) for r in a.run]
    names = [t.name for t in tasks]
    mean = {key: {t: sum(r[key][t] for r in runs) / len(runs) for t in names} for key in ("reward_diff", "success_diff")}
    write_and_print(a.result, {"trials": a.trials, "seed": a.seed, "switch_mm": a.switch_mm, "variation": a.variation,
                               "tasks": names, "runs": runs, "mean_reward_diff": mean["reward_diff"],
                               "mean_success_diff": mean["success_diff"], "seconds": round(time.time() - t0, 1)},
                    indent=1)


if __name__ == "__main__":
    main()
