"""What sets the moment maxima of Tables 4–5 here: the FVFC's gains, FBCC's law, or the landing force?

In every seed table FBCC's moments (about 0.0045 N·m) lie below every learned FVFC student's
(0.0057–0.0068 N·m), so PD is never the lowest-moment method. This script asks which part of each
controller sets the moments, on T1–T4 under the realistic variation, with the seed tables' metric
(:mod:`fitrl.evaluation.force_metrics`: per-episode maxima of the filtered wrench at O_P over the
successful episodes, averaged over the cells):

* ``fvfc_gains``: FVFC-CP (k̂) with one gain group changed at a time, inside and beyond the range the
  learner reaches (``controller.residual_fraction`` 0.4 around k̂): k_M,x,y, k_M,z, k_V,α,β, k_F,x,y.
* ``fbcc_gains``: the tuned FBCC with one part of its law switched off or set to FVFC-CP's gains:
  k_C = 0 (no contact-feature walk), d_ins at its lower bound, k_F,x,y, k_F,z or k_M at k̂.
* ``landing``: the two-phase k_F,z schedule of ``benchmarks/studies/oracle_schedule.py`` on the robot's depth
  estimate (``entry`` until ``switch_mm``, 0 below), every other gain at k̂; the entry gain from k̂ up
  to 2e-5 m/N (1.2e-5 is the top of the residual range; above it needs ``residual_fraction`` 1.0).
  Success also on G6 and G7 (Table 6), whose targets bound how soft the landing may be.
* ``peak``: where each successful episode's largest |M_x|, |M_y| happens: the true depth, F_z at that
  step and the lever |M|/F_z; for FVFC-CP, FBCC and any ``--run`` actor (a task-agnostic student).

Every row uses the same episodes (``--seed``, the seed tables' 777 by default). Prints JSON::

    {"trials", "seed", "variation", "cells", "fvfc_gains": [{"name", "gains", "per_task": {T: {"success",
     "failures"}}, "forces": {"lateral_n", "axial_n", "moment_nm"}}], "fbcc_gains": [...],
     "landing": [{..., "k_Fz_entry", "switch_mm", "residual_fraction"}], "peak": [{"method", "task",
     "episodes", "success", "peak_moment_nm_median", "peak_depth_mm_p10_50_90", "peak_fz_n_median",
     "lever_mm_median"}], "seconds"}

written with its provenance to ``benchmarks/results/moment_sources.json`` (``--result PATH``; ``-``: no file).

    python -m benchmarks.studies.moment_sources --trials 100 --run runs/default-mtsac-s0-.../student-buffer
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict
from typing import Callable, Sequence

import numpy as np
import torch

from fitrl.episodes.rollout import FILTERED_KEY, episode_seed, evaluate_tasks, rollout_steps, zero_policy
from fitrl.common.provenance import write_and_print
from fitrl.envs import FitRange, SimConfig, VariationConfig, decompose_fit_range
from fitrl.envs.tasks import Task, batch_groups
from fitrl.evaluation.force_metrics import force_means
from fitrl.episodes import actor_policy, make_policy_env
from fitrl.models.saved_actor import load_actor, task_agnostic_problems
from fitrl.transforms.agent_env import make_agent_env
from fitrl.transforms.controller import DEFAULT_K_HAT, GAIN_NAMES, FVFCController
from fitrl.transforms.fbcc import FBCC_GAIN_NAMES, FBCC_LOW
from fitrl.transforms.methods import tuned_gains

from benchmarks import RESULTS
from benchmarks.studies.oracle_schedule import DEPTH_KEYS, action_for, schedule_policy

G = {n: i for i, n in enumerate(GAIN_NAMES)}
F = {n: i for i, n in enumerate(FBCC_GAIN_NAMES)}


def with_gains(base: torch.Tensor, index: dict[str, int], **values: float) -> torch.Tensor:
    """``base`` with the named gains replaced, e.g. ``with_gains(DEFAULT_K_HAT, G, k_Mx=0.0)``."""
    k = base.clone()
    for name, v in values.items():
        k[index[name]] = v
    return k


def fvfc_settings() -> list[tuple[str, torch.Tensor]]:
    k = DEFAULT_K_HAT
    return [("k-hat (FVFC-CP)", k),
            ("k_Mxy -0.031 (residual low end)", with_gains(k, G, k_Mx=-0.031, k_My=-0.031)),
            ("k_Mxy 0", with_gains(k, G, k_Mx=0.0, k_My=0.0)),
            ("k_Mxy +0.026 (FBCC's sign)", with_gains(k, G, k_Mx=0.026, k_My=0.026)),
            ("k_Mz 0.0098 (FBCC's)", with_gains(k, G, k_Mz=0.0098)),
            ("k_Valpha,beta 0", with_gains(k, G, k_Valpha=0.0, k_Vbeta=0.0)),
            ("k_Fxy 1.54e-5 (residual high end)", with_gains(k, G, k_Fx=1.54e-5, k_Fy=1.54e-5)),
            ("k_Fxy 5.73e-5 / 1.43e-5 (FBCC's)", with_gains(k, G, k_Fx=5.73e-5, k_Fy=1.43e-5))]


def fbcc_settings() -> list[tuple[str, torch.Tensor]]:
    g, k = tuned_gains("fbcc"), DEFAULT_K_HAT
    return [("tuned (configs/gains/fbcc.yaml)", g),
            ("k_C 0 (no contact-feature walk)", with_gains(g, F, k_Cx=0.0, k_Cy=0.0)),
            ("d_ins at its lower bound", with_gains(g, F, d_ins=float(FBCC_LOW[F["d_ins"]]))),
            ("k_Fxy at k-hat", with_gains(g, F, k_Fx=float(k[G["k_Fx"]]), k_Fy=float(k[G["k_Fy"]]))),
            ("k_Fz at k-hat", with_gains(g, F, k_Fz=float(k[G["k_Fz"]]))),
            ("k_M at k-hat", with_gains(g, F, k_Mx=float(k[G["k_Mx"]]), k_My=float(k[G["k_My"]]),
                                        k_Mz=float(k[G["k_Mz"]])))]


#: (residual_fraction, k_Fz until the switch, switch depth of the robot's estimate in mm); 0 below it
LANDING = [(0.4, 6e-6, 0.9), (0.4, 9e-6, 0.9), (0.4, 1.2e-5, 0.9), (1.0, 1.6e-5, 0.9), (1.0, 1.6e-5, 0.6),
           (1.0, 2e-5, 0.9), (1.0, 2e-5, 0.6), (1.0, 2e-5, 0.3)]


def landing_policy(fraction: float, entry: float, switch_mm: float) -> Callable:
    """The schedule's ``policy_for``: k_F,z = ``entry`` until the robot's depth estimate reaches ``switch_mm``, then 0."""
    return schedule_policy(action_for(entry, fraction), action_for(0.0, fraction), switch_mm, DEPTH_KEYS["observed"])


def constant_env(mode: str, gains: torch.Tensor, variation: VariationConfig, seed: int, fraction: float = 0.4,
                 config: SimConfig | None = None):
    """``make_env`` for :func:`evaluate_tasks`: ``"constant"`` (FVFC-CP's law with ``gains``), ``"fbcc"``
    (FBCC's with its nine ``gains``), or ``"fvfc"``: the residual FVFC around ``gains`` (k̂, ``fraction``)
    that a schedule policy drives; in ``config`` (default: the default cell's :class:`SimConfig`)."""
    def make_env(ts, n, slot_tasks):
        ctrl = (FVFCController(mode=mode, k_hat=gains) if mode != "fvfc"
                else FVFCController(k_hat=gains, residual_fraction=fraction))
        return make_agent_env(ts, n, controller=ctrl, vision="analytic", variation=variation,
                              slot_tasks=slot_tasks, seed=seed, config=config)
    return make_env


def zero_for(env):
    return zero_policy(env.action_spec.shape[-1])


def cell_rows(make_env, policy_for, tasks: Sequence[Task], trials: int, seed: int, name: str,
              force_cells: Sequence[Task] | None = None) -> dict:
    """Success and failures per task, and the force metric over ``force_cells`` (default all ``tasks``)."""
    rows, _ = evaluate_tasks(make_env, policy_for, name, list(tasks), trials, seed)
    rows = [asdict(r) for r in rows]
    return {"per_task": {r["task"]: {"success": r["success_rate"], "failures": r["extra"].get("failures", {})}
                         for r in rows},
            "forces": force_means(rows, [t.name for t in (force_cells or tasks)])}


def peak_row(make_env, policy_for, tasks: Sequence[Task], ti: int, trials: int, seed: int, method: str) -> dict:
    """Per-episode largest |M_x|, |M_y| (filtered, at O_P) of task ``ti``'s episodes, and where it happens."""
    env = make_env(list(tasks), trials, [ti] * trials)
    base = getattr(env, "base_env", env)
    base.queue_reset(task_id=np.full(trials, ti), episode_seed=np.array(
        [episode_seed(seed, ti, k) for k in range(trials)], dtype=np.int64))
    td = env.reset()
    policy = policy_for(env)
    best = np.zeros(trials)
    at_depth, at_fz = np.zeros(trials), np.zeros(trials)
    success = np.zeros(trials, dtype=bool)
    for s in rollout_steps(env, policy, td):
        nxt = s.td["next"]
        w = nxt.get(FILTERED_KEY).numpy()
        m = np.abs(w[:, 3:5]).max(-1)
        new = s.live & (m > best)
        best[new], at_fz[new] = m[new], w[new, 2]
        at_depth[new] = nxt["privileged", "depth"].reshape(-1).numpy()[new] * 1e3
        success[s.ended] = nxt["info", "success"].reshape(-1).numpy()[s.ended]
    ok = success
    out = {"method": method, "task": tasks[ti].name, "episodes": trials, "success": float(ok.mean())}
    if ok.any():
        lever = best[ok] / np.maximum(np.abs(at_fz[ok]), 1e-3) * 1e3
        out.update(peak_moment_nm_median=float(np.median(best[ok])),
                   peak_depth_mm_p10_50_90=np.percentile(at_depth[ok], [10, 50, 90]).round(3).tolist(),
                   peak_fz_n_median=float(np.median(at_fz[ok])), lever_mm_median=float(np.median(lever)))
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--trials", type=int, default=50, help="episodes per cell (>= 1)")
    p.add_argument("--seed", type=int, default=777)
    p.add_argument("--variation", default="realistic")
    p.add_argument("--run", action="append", default=[],
                   help="a task-agnostic actor's run folder (student or DR) for the peak section; repeatable")
    p.add_argument("--sections", default="fvfc_gains,fbcc_gains,landing,peak")
    p.add_argument("--result", default=str(RESULTS / "moment_sources.json"), help="'-': print only")
    a = p.parse_args(argv)
    if a.trials < 1:
        raise SystemExit(f"moment_sources.py: --trials {a.trials}: expected >= 1")
    allowed = ("fvfc_gains", "fbcc_gains", "landing", "peak")
    sections = [s.strip() for s in a.sections.split(",") if s.strip()]
    bad = [s for s in sections if s not in allowed]
    if bad or not sections:
        raise SystemExit(f"moment_sources.py: --sections {a.sections!r}: {bad or 'none given'}; allowed: "
                         f"{', '.join(allowed)}")
    problems = task_agnostic_problems(a.run)
    if problems:
        raise SystemExit(f"moment_sources.py: " + "; ".join(problems))
    torch.set_num_threads(1)
    t0 = time.time()
    var = VariationConfig.from_name(a.variation)
    tasks = decompose_fit_range(FitRange())
    out: dict = {"trials": a.trials, "seed": a.seed, "variation": a.variation, "cells": [t.name for t in tasks]}
    if "fvfc_gains" in sections:
        out["fvfc_gains"] = [{"name": n, "gains": dict(zip(GAIN_NAMES, k.tolist())),
                              **cell_rows(constant_env("constant", k, var, a.seed), zero_for, tasks, a.trials,
                                          a.seed, "fvfc-cp")} for n, k in fvfc_settings()]
    if "fbcc_gains" in sections:
        out["fbcc_gains"] = [{"name": n, "gains": dict(zip(FBCC_GAIN_NAMES, g.tolist())),
                              **cell_rows(constant_env("fbcc", g, var, a.seed), zero_for, tasks, a.trials,
                                          a.seed, "fbcc")} for n, g in fbcc_settings()]
    if "landing" in sections:  # T1-T4 (the force cells) first, so their episodes are the other sections'
        groups = {g.name: g for g in batch_groups()}
        cells = [*tasks, groups["G6"], groups["G7"]]
        out["landing"] = [{"name": f"k_Fz {e:g} until {s:g} mm, then 0", "residual_fraction": fr,
                           "k_Fz_entry": e, "switch_mm": s,
                           **cell_rows(constant_env("fvfc", DEFAULT_K_HAT, var, a.seed, fr), landing_policy(fr, e, s),
                                       cells, a.trials, a.seed, "landing", force_cells=tasks)} for fr, e, s in LANDING]
    if "peak" in sections:
        methods: list[tuple[str, Callable, Callable]] = [
            ("fvfc-cp", constant_env("constant", DEFAULT_K_HAT, var, a.seed), zero_for),
            ("fbcc", constant_env("fbcc", tuned_gains("fbcc"), var, a.seed), zero_for)]
        for run in a.run:
            actor, meta = load_actor(run, "best")
            pol = actor_policy(actor, meta)
            methods.append((run, lambda ts, n, st, meta=meta: make_policy_env(
                meta, ts, n, seed=a.seed, variation=var, slot_tasks=st), lambda env, pol=pol: pol))
        out["peak"] = []
        for name, make_env, policy_for in methods:
            out["peak"] += [peak_row(make_env, policy_for, tasks, ti, a.trials, a.seed, name)
                            for ti in range(len(tasks))]
    out["seconds"] = round(time.time() - t0, 1)
    write_and_print(a.result, out, indent=1)


if __name__ == "__main__":
    main()
