"""Which phase of an episode sets each force maximum of the paper's Tables 4–5, and what Eq. 15 pays there.

Runs FVFC-CP (the cell's k̂) and the actors of ``--run`` folders (a teacher is given the task's id, a student or DR
none) on one subtask with the same episode seeds, and for every successful episode finds the step at which each
axis of the filtered wrench at O_P (``("force", "wrench_p")``, the evaluation's signal) reaches its maximum |·|.
That step's phase is the peg's true depth below the hole's mouth (``("privileged", "depth")``, which no policy
sees): ``above`` (< 0: descending, or standing on the top face or rim), ``chamfer`` (0–0.1 mm, the training
holes' chamfer), ``entry`` (0.1–0.5 mm), ``middle`` (0.5–1.5 mm), ``deep`` (beyond). Per method and axis it
reports the mean maximum (the Tables 4–5 number), the share of episodes whose maximum falls in each phase and its
mean there; per phase the steps spent, Eq. 15's reward earned (the env's own reward, summed over the phase's
steps, mean per episode), the mean |F| per axis and the mean gains k_F,x, k_F,y, k_F,z of the steps.

Prints one JSON object and writes it with its ``provenance`` to ``benchmarks/results/force_phase_<task>.json``
(``--result PATH``; ``-``: print only)::

    python -m benchmarks.studies.force_phase --task T2 --episodes 100 \\
        --run fvfc-mtrl=runs/seeds/default/seed0 --run fvfc-mtrl-pd=runs/seeds/default/seed0/student-buffer
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from fitrl.common.provenance import write_and_print
from fitrl.envs import FitRange, decompose_fit_range
from fitrl.envs.cells import cell_sim_config, cell_variation
from fitrl.episodes import actor_policy, controller_from_meta, make_policy_env, policy_tasks, zero_policy
from fitrl.episodes.policy_env import meta_cell
from fitrl.episodes.rollout import rollout_steps
from fitrl.evaluation.force_metrics import TABLE_AXES
from fitrl.models.saved_actor import load_actor
from fitrl.transforms.agent_env import make_agent_env
from fitrl.transforms.cell_gains import tuned_gains
from fitrl.transforms.controller import GAIN_NAMES, FVFCController
from benchmarks import RESULTS

AXES = tuple(c for c in TABLE_AXES if c != "steps")  # the wrench columns of Tables 4–5, in wrench order
#: (name, lower, upper) of the true depth below the mouth in mm
PHASES = (("above", -np.inf, 0.0), ("chamfer", 0.0, 0.1), ("entry", 0.1, 0.5), ("middle", 0.5, 1.5),
          ("deep", 1.5, np.inf))
LATERAL_AXIAL_GAINS = tuple(GAIN_NAMES.index(n) for n in ("k_Fx", "k_Fy", "k_Fz"))


def phase_of(depth_mm: np.ndarray) -> np.ndarray:
    """The index into :data:`PHASES` of each depth (mm).

    >>> phase_of(np.array([-0.2, 0.0, 0.05, 0.3, 1.0, 2.5])).tolist()
    [0, 1, 1, 2, 3, 4]
    """
    return np.searchsorted(np.array([p[2] for p in PHASES[:-1]]), depth_mm, side="right")


def trace(env, policy, ctrl: FVFCController, n: int) -> list[dict]:
    """Each episode's per-step true depth (mm), wrench at O_P, reward and k_F gains, and whether it succeeded."""
    steps: list[list[tuple]] = [[] for _ in range(n)]
    success = [False] * n
    start = None
    for s in rollout_steps(env, policy, max_steps=10_000):
        td, nxt = s.td, s.td["next"]
        if start is None:
            start = td["privileged", "peg_pose"].numpy().astype(float)
        depth = nxt["privileged", "depth"].reshape(-1).numpy() * 1e3
        wrench = nxt["force", "wrench_p"].numpy()
        reward = nxt["reward"].reshape(-1).numpy()
        gains = ctrl.gains(td["action"]).numpy()[:, list(LATERAL_AXIAL_GAINS)]
        for i in np.flatnonzero(s.live):
            steps[i].append((float(depth[i]), wrench[i].astype(float), float(reward[i]), gains[i].astype(float)))
        for i in np.flatnonzero(s.ended):
            success[i] = bool(nxt["info", "success"].reshape(-1)[i])
    return [{"depth": np.array([x[0] for x in st]), "wrench": np.stack([x[1] for x in st]),
             "reward": np.array([x[2] for x in st]), "gains": np.stack([x[3] for x in st]), "success": ok,
             "start": start[i]} for i, (st, ok) in enumerate(zip(steps, success))]


def common_maxima(per_method: dict[str, list[dict]]) -> dict | None:
    """Each axis's mean maximum per method over the episodes that every method passed, where the methods ran
    the same starts (the same peg pose at step 0 in every slot); None where they did not. The per-method means
    above average each method's own successes, so a method that also passes the hard starts carries their
    larger maxima; these compare like with like."""
    runs = list(per_method.values())
    if not runs or any(len(r) != len(runs[0]) for r in runs) or not all(
            np.allclose(a["start"], b["start"], atol=1e-9) for r in runs[1:] for a, b in zip(runs[0], r)):
        return None
    both = [i for i in range(len(runs[0])) if all(r[i]["success"] for r in runs)]
    if not both:
        return {"episodes": 0, "mean_max": {}}
    return {"episodes": len(both), "mean_max": {
        m: {name: float(np.mean([np.abs(r[i]["wrench"][:, a]).max() for i in both])) for a, name in enumerate(AXES)}
        for m, r in per_method.items()}}


def summarise(episodes: list[dict]) -> dict:
    """Per axis where its maximum falls (successful episodes); per phase steps, reward, |F| and gains."""
    ok = [e for e in episodes if e["success"]]
    out: dict = {"episodes": len(episodes), "successes": len(ok), "axes": {}, "phases": {}}
    if not ok:
        return out
    for a, name in enumerate(AXES):
        at = [int(np.abs(e["wrench"][:, a]).argmax()) for e in ok]  # each episode's step of its maximum
        vals = np.array([abs(e["wrench"][t, a]) for e, t in zip(ok, at)])
        where = np.array([phase_of(e["depth"][t]) for e, t in zip(ok, at)])
        out["axes"][name] = {
            "mean_max": float(vals.mean()),
            "phase_share": {ph: float((where == j).mean()) for j, (ph, _, _) in enumerate(PHASES)},
            "mean_max_by_phase": {ph: float(vals[where == j].mean()) if (where == j).any() else None
                                  for j, (ph, _, _) in enumerate(PHASES)}}
    for j, (ph, _, _) in enumerate(PHASES):
        sel = [phase_of(e["depth"]) == j for e in ok]
        n_steps = np.array([m.sum() for m in sel])
        entry = {"steps_mean": float(n_steps.mean()),
                 "reward_mean": float(np.mean([e["reward"][m].sum() for e, m in zip(ok, sel)]))}
        if n_steps.sum():
            w = np.concatenate([np.abs(e["wrench"][m]) for e, m in zip(ok, sel)])
            g = np.concatenate([e["gains"][m] for e, m in zip(ok, sel)])
            entry["abs_mean"] = {name: float(w[:, a].mean()) for a, name in enumerate(AXES)}
            entry["gains_mean"] = {n: float(g[:, i].mean()) for i, n in enumerate(("k_Fx", "k_Fy", "k_Fz"))}
        out["phases"][ph] = entry
    return out


def run_constant(task_name: str, episodes: int, seed: int, cell: str) -> list[dict]:
    tasks = decompose_fit_range(FitRange())
    task = next(t for t in tasks if t.name == task_name)
    ctrl = FVFCController(mode="constant", k_hat=tuned_gains("fvfc-cp", cell))
    env = make_agent_env([task], episodes, controller=ctrl, vision="analytic", variation=cell_variation(cell),
                         config=cell_sim_config(cell), task_encoding=False, seed=seed)
    return trace(env, zero_policy(env.action_spec.shape[-1]), ctrl, episodes)


def run_actor(run: str, which: str, task_name: str, episodes: int, seed: int) -> tuple[list[dict], str]:
    actor, meta = load_actor(run, which)
    tasks = policy_tasks(meta, "train") if meta["task_encoding"] else policy_tasks(meta, "eval")
    names = [t.name for t in tasks]
    if task_name not in names:
        raise SystemExit(f"--run {run}: task {task_name!r} is not one of its tasks {names}")
    j = names.index(task_name)
    env = make_policy_env(meta, tasks, episodes, seed=seed, slot_tasks=[j] * episodes)
    return trace(env, actor_policy(actor, meta), controller_from_meta(meta), episodes), meta_cell(meta)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--task", default="T4", choices=[t.name for t in decompose_fit_range(FitRange())])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=777)
    p.add_argument("--which", default="best", choices=["best", "final"])
    p.add_argument("--run", action="append", default=[], metavar="METHOD=RUN_DIR",
                   help="a learned method's run folder (repeat: fvfc-mtrl=..., fvfc-mtrl-pd=...)")
    p.add_argument("--result", default=None, help="default benchmarks/results/force_phase_<task>.json; '-': print only")
    a = p.parse_args(argv)
    if a.episodes < 1:
        p.error(f"--episodes={a.episodes}: expected >= 1")
    runs = {}
    for item in a.run:
        method, sep, path = item.partition("=")
        if not sep or not method or not Path(path, "actor_meta.json").is_file():
            p.error(f"--run {item!r}: expected METHOD=RUN_DIR with RUN_DIR/actor_meta.json")
        runs[method] = path
    torch.set_num_threads(1)
    out: dict = {"task": a.task, "episodes": a.episodes, "seed": a.seed, "which": a.which,
                 "phases_mm": {ph: [lo, hi] for ph, lo, hi in PHASES}, "runs": runs, "methods": {}}
    cells, traces = set(), {}
    for method, path in runs.items():
        traces[method], cell = run_actor(path, a.which, a.task, a.episodes, a.seed)
        cells.add(cell)
    if len(cells) > 1:
        raise SystemExit(f"--run folders were trained in different cells {sorted(cells)}")
    out["cell"] = cells.pop() if cells else "realistic"
    traces["fvfc-cp"] = run_constant(a.task, a.episodes, a.seed, out["cell"])
    out["methods"] = {m: summarise(t) for m, t in traces.items()}
    out["common"] = common_maxima(traces)
    write_and_print("-" if a.result == "-" else (a.result or RESULTS / f"force_phase_{a.task}.json"), out, indent=1)


if __name__ == "__main__":
    main()
