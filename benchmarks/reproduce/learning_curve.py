"""Learning curves of ``fitrl train``: steps-to-threshold and final evaluation success per task.

Runs ``fitrl train`` (one subprocess per run) for a config and one or more seeds — or, with
``--strl``, one single-task SAC run per task of the config's task set (FVFC-STRL) — then reads each
run's ``logs/eval.jsonl`` and prints one JSON object::

    {"config", "algo", "threshold", "runs": [{"run_dir", "seed", "task"?, "wall_s"}],
     "tasks": {T: {"steps_to_threshold": [per seed, null if never], "final_success": [...],
                   "best_success": [...], "mean_final_success"}},
     "mean": {"steps_to_threshold": [...], "final_success": [...]},   # mean over tasks per eval
     "total_env_steps": [per seed: all runs summed (STRL: the sum over the task runs)], "png"}

Steps are the run's collected env transitions (MTSAC: shared by all tasks; STRL: that task's run), so
compare MTSAC's total against ``total_env_steps`` of the STRL runs. The PNG has one panel per task:
success vs. steps, the mean over seeds with a min-max band (paper Fig. 7).

Examples::

    python -m benchmarks.reproduce.learning_curve --config quick --seeds 0
    python -m benchmarks.reproduce.learning_curve --config default --seeds 0,1,2 --strl total_steps=50000
    python -m benchmarks.reproduce.learning_curve --runs runs/a runs/b          # analyse existing runs only
    python -m benchmarks.reproduce.learning_curve --compare-mtsac runs/m0 runs/m1 --compare-strl runs/s-T*-s0

``--compare-mtsac/--compare-strl`` (paper §4.2, Fig. 7) print instead::

    {"fraction", "final_window", "mtsac": {"runs", "steps_to_fraction": [per seed], "final_mean_reward",
     "final_success": {T: [...]}}, "strl": {same, "steps_to_fraction_per_task": {T: [...]}},
     "ratio_mtsac_over_strl", "mtsac_steps_to_strl_final", "strl_steps_to_mtsac_final", "png"}

Steps there are *total* env transitions over all subtasks: MTSAC's own count, and for STRL the
number of subtasks times the per-task step (the task runs progress side by side). "Steps to 90 % of
the final reward" (the paper's efficiency claim: MTSAC needs >= 50 % fewer) is the first evaluation
at which the mean reward over the subtasks has covered ``fraction`` of the way from its first
evaluation (step 0 with ``eval.at_start=true``) to its final value (the mean of the last
``final_window`` evaluations); ``null`` where the final value is not above the first.
``ratio_mtsac_over_strl`` is ``null`` unless every seed of both has a value.
``mtsac_steps_to_strl_final`` (per MTSAC seed) is the first evaluation at which MTSAC's mean reward
reaches STRL's final one (mean over STRL seeds), and the other way round; ``null``: never.

The printed JSON is also written, with its ``provenance``, to ``benchmarks/results/``:
``learning_curve_<config or runs>_<run|strl>.json``, with ``--compare-*`` ``mtrl_vs_strl.json``
(``--result PATH``; ``-``: no file).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from fitrl.common.provenance import write_and_print
from benchmarks import RESULTS



def read_curve(run_dir: str | Path) -> list[dict]:
    f = Path(run_dir) / "logs" / "eval.jsonl"
    if not f.exists():
        raise FileNotFoundError(f"{f} not found: did the run evaluate (eval.trials > 0)?")
    return [json.loads(x) for x in f.read_text().splitlines() if x.strip()]


def steps_to_threshold(steps: list[int], values: list[float], threshold: float) -> int | None:
    for s, v in zip(steps, values):
        if v >= threshold:
            return int(s)
    return None


def steps_to_fraction(steps: list[int], rewards: list[float], fraction: float = 0.9,
                      final_window: int = 3) -> int | None:
    """First step at which ``rewards`` covered ``fraction`` of the way from ``rewards[0]`` to the final
    value (mean of the last ``final_window`` points); ``None`` if the final value is not above the first.

    >>> steps_to_fraction([0, 10, 20, 30], [-10.0, -1.0, 0.0, 0.0], 0.9, final_window=2)
    10
    """
    if len(rewards) < 2:
        return None
    r0, rf = float(rewards[0]), float(np.mean(rewards[-max(1, final_window):]))
    if rf <= r0:
        return None
    target = r0 + fraction * (rf - r0)
    for st, r in zip(steps, rewards):
        if r >= target:
            return int(st)
    return None  # pragma: no cover - the final window's mean is reached by one of its points


def _run_tasks(run_dir: str | Path) -> list[str]:
    meta = json.loads((Path(run_dir) / "actor_meta.json").read_text())
    return list(meta["train_tasks"])


def mean_reward_curve(run_dirs: list[str], strl: bool) -> tuple[list[int], list[float], dict[str, list[float]],
                                                                  dict[str, tuple[list[int], list[float]]]]:
    """Mean reward over the subtasks vs *total* env steps for one seed.

    MTSAC: one run. STRL: one run per subtask, evaluated at its own steps; the curves are interpolated
    on the first run's grid and the step axis is multiplied by the number of subtasks.
    Returns (steps, mean reward, final success per task, per-task (steps, success) curves)."""
    per_task: dict[str, tuple[list[int], list[float], list[float]]] = {}
    for r in run_dirs:
        evals = read_curve(r)
        steps = [e["step"] for e in evals]
        names = _run_tasks(r)[:1] if strl else _run_tasks(r)
        for name in names:
            per_task[name] = (steps, [e["tasks"][name]["reward"] for e in evals],
                              [e["tasks"][name]["success"] for e in evals])
    names = sorted(per_task)
    final_success = {t: per_task[t][2][-1] for t in names}
    curves = {t: (per_task[t][0], per_task[t][2]) for t in names}
    if not strl:
        steps = per_task[names[0]][0]
        return steps, [float(np.mean([per_task[t][1][i] for t in names])) for i in range(len(steps))], \
            final_success, curves
    grid = sorted(set.intersection(*[set(per_task[t][0]) for t in names])) or per_task[names[0]][0]
    mean = [float(np.mean([np.interp(g, per_task[t][0], per_task[t][1]) for t in names])) for g in grid]
    n = len(names)
    return [g * n for g in grid], mean, final_success, {t: ([s * n for s in c[0]], c[1]) for t, c in curves.items()}


def compare(mtsac_runs: list[str], strl_runs: list[str], fraction: float, final_window: int, png: Path) -> dict:
    """MTSAC vs STRL (paper Fig. 7): steps to ``fraction`` of the final mean reward, per seed."""
    def seed_of(r: str) -> int:
        return int(json.loads((Path(r) / "actor_meta.json").read_text()).get("seed", 0))

    out: dict = {"fraction": fraction, "final_window": final_window}
    plot_data: dict[str, list[tuple[list[int], list[float]]]] = {}
    success_curves: dict[str, dict[str, list]] = {}
    for label, runs, strl in (("mtsac", mtsac_runs, False), ("strl", strl_runs, True)):
        groups: dict[int, list[str]] = {}
        for r in runs:
            groups.setdefault(seed_of(r), []).append(r)
        res = {"runs": {str(k): v for k, v in sorted(groups.items())}, "steps_to_fraction": [],
               "final_mean_reward": [], "final_success": {}}
        if strl:
            res["steps_to_fraction_per_task"] = {}
        for seed, rs in sorted(groups.items()):
            steps, mean, fin, curves = mean_reward_curve(rs, strl)
            res["steps_to_fraction"].append(steps_to_fraction(steps, mean, fraction, final_window))
            res["final_mean_reward"].append(float(np.mean(mean[-final_window:])))
            for t, v in fin.items():
                res["final_success"].setdefault(t, []).append(v)
                success_curves.setdefault(label, {}).setdefault(t, []).append(curves[t])
            if strl:
                for r in rs:
                    t = _run_tasks(r)[0]
                    ev = read_curve(r)
                    res["steps_to_fraction_per_task"].setdefault(t, []).append(steps_to_fraction(
                        [e["step"] for e in ev], [e["tasks"][t]["reward"] for e in ev], fraction, final_window))
            plot_data.setdefault(label, []).append((steps, mean))
        out[label] = res
    m = [x for x in out["mtsac"]["steps_to_fraction"] if x is not None]
    st = [x for x in out["strl"]["steps_to_fraction"] if x is not None]
    # only where every seed of both methods improved on its start: a mean over the seeds that did would
    # compare MTSAC with STRL's luckiest seeds
    complete = len(m) == len(out["mtsac"]["steps_to_fraction"]) and len(st) == len(out["strl"]["steps_to_fraction"])
    out["ratio_mtsac_over_strl"] = round(float(np.mean(m)) / float(np.mean(st)), 3) if m and st and complete else None
    # defined even where one method never improves on its start: the steps one method needs to
    # reach the other's final mean reward (mean over that method's seeds), per seed
    for a, b in (("mtsac", "strl"), ("strl", "mtsac")):
        level = float(np.mean(out[b]["final_mean_reward"]))
        out[f"{a}_steps_to_{b}_final"] = [steps_to_threshold(st_, mean, level) for st_, mean in plot_data[a]]
    plot_compare(plot_data, success_curves, png, fraction)
    out["png"] = str(png)
    return out


def _band(ax, curves: list[tuple[list[int], list[float]]], label: str, color: str) -> None:
    grid = sorted({s for steps, _ in curves for s in steps})
    ys = np.array([np.interp(grid, steps, vals) for steps, vals in curves])
    ax.plot(grid, ys.mean(0), lw=1.5, color=color, label=f"{label} (n={len(ys)})")
    if len(ys) > 1:
        ax.fill_between(grid, ys.min(0), ys.max(0), alpha=0.2, color=color)


def plot_compare(rewards: dict, success: dict, path: Path, fraction: float) -> None:
    """Fig. 7 style: mean reward over the subtasks (mean over seeds, min-max band) and per-task success."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted({t for d in success.values() for t in d})
    fig, axes = plt.subplots(1, 1 + len(names), figsize=(3.3 * (1 + len(names)), 2.9), squeeze=False)
    colors = {"mtsac": "tab:blue", "strl": "tab:orange"}
    labels = {"mtsac": "FVFC-MTRL", "strl": "FVFC-STRL"}
    for label, curves in rewards.items():
        _band(axes[0][0], curves, labels[label], colors[label])
    axes[0][0].set_title("mean reward over subtasks")
    axes[0][0].set_ylabel("eval reward")
    axes[0][0].legend(fontsize=7)
    for ax, t in zip(axes[0][1:], names):
        for label, d in success.items():
            if t in d:
                _band(ax, d[t], labels[label], colors[label])
        ax.set_title(f"{t} success")
        ax.set_ylim(-0.02, 1.02)
    for ax in axes[0]:
        ax.set_xlabel("total env steps")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_one(config: str, overrides: list[str], run_dir: Path) -> dict:
    cmd = [sys.executable, "-m", "fitrl", "train", "--config", config, "--run-dir", str(run_dir),
           "logger.progress=false", "eval.at_start=true", *overrides]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stderr[-3000:]}")
    text = out.stdout
    summary = json.loads(text[text.index("{"):])
    summary["wall_s_total"] = round(time.perf_counter() - t0, 1)
    return summary


def analyse(runs: list[dict], threshold: float) -> dict:
    """``runs``: [{"run_dir", "seed", "task" (STRL) or None}] → per-task curves and metrics."""
    tasks: dict[str, dict] = {}
    curves: dict[str, list[tuple[list[int], list[float]]]] = {}
    totals: dict[int, int] = {}
    mean_curves: dict[int, dict[int, list[float]]] = {}
    for r in runs:
        evals = read_curve(r["run_dir"])
        steps = [e["step"] for e in evals]
        totals[r["seed"]] = totals.get(r["seed"], 0) + (steps[-1] if steps else 0)
        for name in evals[0]["tasks"] if evals else []:
            if r.get("task") and name != r["task"]:
                continue
            vals = [e["tasks"][name]["success"] for e in evals]
            curves.setdefault(name, []).append((steps, vals))
            t = tasks.setdefault(name, {"steps_to_threshold": [], "final_success": [], "best_success": []})
            t["steps_to_threshold"].append(steps_to_threshold(steps, vals, threshold))
            t["final_success"].append(vals[-1])
            t["best_success"].append(max(vals))
            for s, v in zip(steps, vals):
                mean_curves.setdefault(r["seed"], {}).setdefault(s, []).append(v)
    for t in tasks.values():
        t["mean_final_success"] = float(np.mean(t["final_success"]))
    mean = {"steps_to_threshold": [], "final_success": []}
    n_tasks = len(tasks)
    for seed, by_step in sorted(mean_curves.items()):
        if any(r.get("task") for r in runs):  # STRL: task runs evaluate at their own steps
            mean["steps_to_threshold"].append(None)
            mean["final_success"].append(float(np.mean([tasks[t]["final_success"][-1] for t in tasks])))
            continue
        steps = sorted(s for s, v in by_step.items() if len(v) == n_tasks)
        vals = [float(np.mean(by_step[s])) for s in steps]
        mean["steps_to_threshold"].append(steps_to_threshold(steps, vals, threshold))
        mean["final_success"].append(vals[-1] if vals else None)
    return {"tasks": tasks, "mean": mean, "total_env_steps": [totals[s] for s in sorted(totals)],
            "_curves": curves}


def plot(curves: dict, path: Path, title: str, threshold: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted(curves)
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 2.8), squeeze=False, sharey=True)
    for ax, name in zip(axes[0], names):
        grid = sorted({s for steps, _ in curves[name] for s in steps})
        ys = np.array([np.interp(grid, steps, vals) for steps, vals in curves[name]])
        ax.plot(grid, ys.mean(0), lw=1.5)
        if len(ys) > 1:
            ax.fill_between(grid, ys.min(0), ys.max(0), alpha=0.25)
        ax.axhline(threshold, ls=":", c="gray", lw=0.8)
        ax.set_title(name)
        ax.set_xlabel("env steps")
        ax.set_ylim(-0.02, 1.02)
    axes[0][0].set_ylabel("eval success")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("overrides", nargs="*", metavar="key=value", help="passed to fitrl train")
    p.add_argument("--config", default="quick")
    p.add_argument("--seeds", default="0", help="comma-separated")
    p.add_argument("--strl", action="store_true", help="one algo=sac run per task of the config's tasks")
    p.add_argument("--threshold", type=float, default=0.8, help="success rate that counts as learned")
    p.add_argument("--out", default="runs/learning_curve", help="parent folder of the runs and the PNG")
    p.add_argument("--runs", nargs="*", default=None, help="analyse these existing run folders instead")
    p.add_argument("--compare-mtsac", nargs="*", default=None, help="MTSAC run folders (one per seed)")
    p.add_argument("--compare-strl", nargs="*", default=None, help="STRL run folders (one per task and seed)")
    p.add_argument("--fraction", type=float, default=0.9, help="--compare: fraction of the final reward")
    p.add_argument("--final-window", type=int, default=3, help="--compare: evaluations averaged as final")
    p.add_argument("--result", default=None, help="where the JSON goes (default benchmarks/results/"
                   "learning_curve_<config>_<run|strl>.json, with --compare-* mtrl_vs_strl.json; '-': print only)")
    args = p.parse_args(argv)
    out = Path(args.out)
    if args.compare_mtsac or args.compare_strl:
        if not (args.compare_mtsac and args.compare_strl):
            p.error("--compare-mtsac and --compare-strl go together")
        png = out / f"fig7_mtrl_vs_strl-{time.strftime('%H%M%S')}.png"
        write_and_print(args.result or RESULTS / "mtrl_vs_strl.json",
                        compare(args.compare_mtsac, args.compare_strl, args.fraction, args.final_window, png),
                        indent=1)
        return
    runs: list[dict] = []
    if args.runs:
        for r in args.runs:
            meta = json.loads((Path(r) / "actor_meta.json").read_text())
            runs.append({"run_dir": r, "seed": meta.get("seed", 0),
                         "task": meta["train_tasks"][0] if meta["algo"] in ("sac", "mdrl") else None})
        algo = "runs"
    else:
        from fitrl.training.config import load_config

        cfg = load_config(args.config, args.overrides)
        algo = "sac (STRL)" if args.strl else str(cfg.algo)
        stamp = time.strftime("%Y%m%d-%H%M%S")
        for seed in [int(s) for s in args.seeds.split(",") if s.strip()]:
            jobs = [(t, ["algo=sac", f"task={t}"]) for t in cfg.tasks] if args.strl else [(None, [])]
            for task, extra in jobs:
                tag = f"{args.config}-{'strl-' + task if task else cfg.algo}-s{seed}-{stamp}"
                s = run_one(args.config, [*args.overrides, *extra, f"seed={seed}"], out / tag)
                runs.append({"run_dir": str(out / tag), "seed": seed, "task": task, "wall_s": s["wall_s"],
                             "env_steps_per_s": s["env_steps_per_s"]})
    res = analyse(runs, args.threshold)
    curves = res.pop("_curves")
    out.mkdir(parents=True, exist_ok=True)
    label = "runs" if args.runs else args.config
    png = out / f"learning_curve-{label}-{'strl' if args.strl else 'run'}-{time.strftime('%H%M%S')}.png"
    plot(curves, png, f"{label}: {algo}", args.threshold)
    tag = f"learning_curve_{Path(str(label)).stem}_{'strl' if args.strl else 'run'}.json"
    write_and_print(args.result or RESULTS / tag,
                    {"config": label, "algo": algo, "threshold": args.threshold, "runs": runs, **res,
                     "png": str(png)}, indent=1)


if __name__ == "__main__":
    main()
