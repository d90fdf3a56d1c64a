"""What gain schedule did a trained actor learn? k_F,z and |F_z| by true insertion depth, per outcome.

Runs the deterministic actor of a ``fitrl train`` run on one subtask and bins every step by the true
depth (``("privileged", "depth")``, which the policy does not see); a task-agnostic actor (a student,
DR) also runs on a batch group of Table 6 (``--task G7``); separately for the episodes that
succeed and for each failure kind. With dz = dz_ref + k_F,z F_z (Eq. 8, dz_ref = −50 µm per step) a
peg held back settles at F_z* = −dz_ref / k_F,z, so the printed ``equilibrium_force_n`` says whether a
stuck peg would stay under the 5 N limit (``benchmarks/studies/oracle_schedule.py``: 1.2e-5 at the rim → 4.2 N,
then 0 inside, reaches 100 % on every subtask). Prints one JSON object and writes it with its
``provenance`` to ``benchmarks/results/gain_profile_<run>_<which>_<task>.json`` (``--result PATH``;
``-``: no file). Example::

    python -m benchmarks.studies.gain_profile --run runs/default/mtrl --which best --task T1 --episodes 40
"""

from __future__ import annotations

import argparse
import re

import numpy as np
import torch

from fitrl.episodes.rollout import rollout_steps
from fitrl.envs.peg_env import FAILURE_CODES
from fitrl.episodes import actor_policy, controller_from_meta, make_policy_env, policy_tasks
from fitrl.models.saved_actor import load_actor
from fitrl.transforms.controller import GAIN_NAMES
from fitrl.common.provenance import write_and_print
from benchmarks import RESULTS


KFZ = GAIN_NAMES.index("k_Fz")
DEPTH_BINS_MM = (-1.0, 0.0, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 3.0, 5.1)


def profile(run: str, which: str, task: str, episodes: int, seed: int) -> dict:
    actor, meta = load_actor(run, which)
    tasks = policy_tasks(meta, "train") if meta["task_encoding"] else policy_tasks(meta, "eval")
    names = [t.name for t in tasks]
    if task not in names:
        from fitrl.envs.tasks import batch_groups

        groups = {g.name: g for g in batch_groups()}
        if task not in groups or meta["task_encoding"]:  # a group has no task id: task-agnostic actors only
            allowed = names + ([] if meta["task_encoding"] else list(groups))
            raise SystemExit(f"--task {task!r}: expected one of {allowed}")
        tasks, names = [groups[task]], [task]
    j = names.index(task)
    env = make_policy_env(meta, tasks, episodes, seed=seed, slot_tasks=[j] * episodes)
    ctrl = controller_from_meta(meta)
    pol = actor_policy(actor, meta)
    n = episodes
    outcome = [None] * n
    end_step = [None] * n
    rows: list[list[tuple[float, float, float]]] = [[] for _ in range(n)]
    for s in rollout_steps(env, pol, max_steps=10_000):  # root: the state acted on; "next": its result
        td, nxt = s.td, s.td["next"]
        k_fz = ctrl.gains(td["action"])[:, KFZ].numpy()
        depth = td["privileged", "depth"].reshape(-1).numpy() * 1e3
        fz = nxt["force", "wrench_p"][:, 2].numpy()
        for i in np.flatnonzero(s.live):
            rows[i].append((float(depth[i]), float(k_fz[i]), float(fz[i])))
        code = nxt["info", "failure_code"].reshape(-1).numpy()
        for i in np.flatnonzero(s.ended):
            outcome[i] = "success" if bool(nxt["info", "success"].reshape(-1)[i]) else FAILURE_CODES[int(code[i])]
            end_step[i] = s.t + 1
    result = {"run": run, "which": which, "task": task, "episodes": n, "seed": seed, "outcomes": {}}
    for kind in sorted(set(outcome), key=str):
        sel = [i for i in range(n) if outcome[i] == kind]
        arr = np.array([r for i in sel for r in rows[i]])
        bins = []
        for lo, hi in zip(DEPTH_BINS_MM[:-1], DEPTH_BINS_MM[1:]):
            m = (arr[:, 0] >= lo) & (arr[:, 0] < hi)
            if m.any():
                k = float(arr[m, 1].mean())
                bins.append({"depth_mm": [lo, hi], "steps": int(m.sum()), "k_Fz": k,
                             "equilibrium_force_n": (5e-5 / k) if k > 0 else None,
                             "abs_Fz_n": float(np.abs(arr[m, 2]).mean())})
        result["outcomes"][str(kind)] = {
            "count": len(sel), "end_step_median": float(np.median([end_step[i] for i in sel])),
            "end_depth_mm_p10_50_90": np.percentile([rows[i][-1][0] for i in sel], [10, 50, 90]).round(3).tolist(),
            "by_depth": bins,
        }
    return result


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", required=True, help="a fitrl train run folder")
    p.add_argument("--which", default="best", choices=["best", "final"])
    p.add_argument("--task", default="T1")
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--seed", type=int, default=4242)
    p.add_argument("--result", default=None, help="where the JSON goes (default benchmarks/results/"
                   "gain_profile_<run>_<which>_<task>.json, <run> the folder with / as _; '-': print only)")
    a = p.parse_args(argv)
    if a.episodes < 1:
        raise SystemExit(f"--episodes {a.episodes}: expected >= 1")
    torch.set_num_threads(1)
    run_tag = re.sub(r"[^A-Za-z0-9.-]+", "_", a.run).strip("_.")
    result = a.result or RESULTS / f"gain_profile_{run_tag}_{a.which}_{a.task}.json"
    write_and_print(result, profile(a.run, a.which, a.task, a.episodes, a.seed), indent=1)


if __name__ == "__main__":
    main()
