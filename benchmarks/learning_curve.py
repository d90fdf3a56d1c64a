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

    python benchmarks/learning_curve.py --config quick --seeds 0
    python benchmarks/learning_curve.py --config default --seeds 0,1,2 --strl total_steps=50000
    python benchmarks/learning_curve.py --runs runs/a runs/b          # analyse existing runs only
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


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


def run_one(config: str, overrides: list[str], run_dir: Path) -> dict:
    cmd = [sys.executable, "-m", "fitrl.cli", "train", "--config", config, "--run-dir", str(run_dir),
           "logger.progress=false", *overrides]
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
    args = p.parse_args(argv)
    out = Path(args.out)
    runs: list[dict] = []
    if args.runs:
        for r in args.runs:
            meta = json.loads((Path(r) / "actor_meta.json").read_text())
            runs.append({"run_dir": r, "seed": meta.get("seed", 0),
                         "task": meta["train_tasks"][0] if meta["algo"] in ("sac", "mdrl") else None})
        algo = "runs"
    else:
        from fitrl.config import load_config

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
    print(json.dumps({"config": label, "algo": algo, "threshold": args.threshold, "runs": runs, **res,
                      "png": str(png)}, indent=1))


if __name__ == "__main__":
    main()
