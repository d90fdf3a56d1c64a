"""Would a longer training budget pay? The trend of each seed's training evaluations in ``seeds.py`` results.

Reads one or more ``benchmarks/reproduce/seeds.py`` result JSONs (``seeds.<k>.train_evals``: the success rate per
subtask of the training-time evaluations, every ``eval.interval`` env steps) and reports per file and seed the mean
success over the subtasks in an early window (steps ≤ ``--early`` env steps) and a late one (≥ ``--late``), the
rise between them, the least-squares slope of the mean success per 10 000 env steps over the late half of the
run (still climbing at the end of the budget or flat), and the step of the best evaluation. Per file: the mean of
each over seeds. No training or evaluation is run: the numbers are those the seed tables already hold.

Prints one JSON object and writes it with its ``provenance`` to ``--result`` (``-``: print only)::

    python -m benchmarks.studies.learning_trend benchmarks/results/seeds_impratio_fig7.json \\
        benchmarks/results/seeds_impratio_residual1.json --result benchmarks/results/learning_trend_impratio.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from fitrl.common.provenance import write_and_print


def mean_success(evaluation: dict) -> float:
    """The mean over subtasks of one training evaluation's success rates.

    >>> mean_success({"step": 0, "success": {"T1": 0.5, "T2": 1.0}})
    0.75
    """
    values = list(evaluation["success"].values())
    return float(sum(values) / len(values))


def seed_trend(evals: list[dict], early: int, late: int) -> dict:
    """Early and late mean success, their difference, and the late-half slope per 10 000 env steps of one seed.

    >>> t = seed_trend([{"step": s, "success": {"T1": s / 100}} for s in (0, 50, 100)], early=50, late=50)
    >>> t["early"], t["late"], round(t["rise"], 3), round(t["late_slope_per_10k"], 1)
    (0.25, 0.75, 0.5, 100.0)
    """
    if not evals:
        raise ValueError("a seed without training evaluations (seeds.<k>.train_evals is empty)")
    steps = np.array([e["step"] for e in evals], dtype=float)
    succ = np.array([mean_success(e) for e in evals])
    first, last = succ[steps <= early], succ[steps >= late]
    if not len(first) or not len(last):
        raise ValueError(f"--early {early} / --late {late}: no training evaluation in a window "
                         f"(this seed's evaluations span steps {int(steps.min())}-{int(steps.max())})")
    half = steps >= steps.max() / 2
    slope = float(np.polyfit(steps[half], succ[half], 1)[0] * 1e4) if half.sum() >= 2 else None
    return {"early": float(first.mean()), "late": float(last.mean()), "rise": float(last.mean() - first.mean()),
            "late_slope_per_10k": slope, "evaluations": int(len(evals)), "last_step": int(steps.max())}


def file_trend(path: Path, early: int, late: int) -> dict:
    """Every seed's trend in one seeds.py result, and their means."""
    data = json.loads(path.read_text())
    seeds = {}
    for k, s in data.get("seeds", {}).items():
        if "train_evals" not in s:
            raise ValueError(f"{path}: seed {k} has no train_evals (not a seeds.py result of a training run)")
        seeds[k] = {**seed_trend(s["train_evals"], early, late), "best_step": s.get("best_step")}
    if not seeds:
        raise ValueError(f"{path}: no seeds")
    keys = ("early", "late", "rise", "late_slope_per_10k")
    vals = {key: [s[key] for s in seeds.values() if s[key] is not None] for key in keys}
    mean = {key: float(np.mean(v)) if v else None for key, v in vals.items()}  # None: no seed has a late slope
    return {"config": data.get("config"), "overrides": data.get("overrides"), "seeds": seeds, "mean": mean}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.studies.learning_trend", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", nargs="+", help="seeds.py result JSONs")
    p.add_argument("--early", type=int, default=10000, help="early window: evaluations at steps <= this")
    p.add_argument("--late", type=int, default=45000, help="late window: evaluations at steps >= this")
    p.add_argument("--result", default="-", help="output JSON (default -: print only)")
    a = p.parse_args(argv)
    try:
        if a.early < 0 or a.late <= a.early:
            raise ValueError(f"--early {a.early} / --late {a.late}: give 0 <= early < late")
        out = {"early_steps": a.early, "late_steps": a.late,
               "files": {Path(f).name: file_trend(Path(f), a.early, a.late) for f in a.results}}
    except (OSError, ValueError, json.JSONDecodeError) as e:
        print(f"learning_trend: error: {e}", file=sys.stderr)
        return 2
    write_and_print(a.result, out, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
