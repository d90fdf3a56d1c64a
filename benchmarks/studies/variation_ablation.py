"""What does each realistic-variation factor do to the constant-gain controllers? (issue: realistic variation)

For FVFC-CP (k̂, or ``--gains-json`` from benchmarks/tools/gain_search.py) and FBCC: success, max forces
and steps per subtask with ``variation: none``, ``realistic``, and one factor at a time; plus the
interference-force spread across parts (mean, min, max of the per-episode F_z once inserted) per
interference subtask under ``realistic``. Prints JSON and writes it with its ``provenance`` to
``benchmarks/results/variation_ablation.json`` (``--result PATH``; ``-``: no file).

Usage: python -m benchmarks.studies.variation_ablation --trials 50
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from fitrl.envs import FitRange, VariationConfig, decompose_fit_range
from fitrl.envs.variation import FACTORS
from fitrl.evaluation.evaluate import evaluate_method
from fitrl.transforms.controller import GAIN_NAMES
from fitrl.common.provenance import write_and_print
from benchmarks import RESULTS

RESULT = RESULTS / "variation_ablation.json"


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--trials", type=int, default=50)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--methods", default="fvfc-cp,fbcc")
    p.add_argument("--factors", default=",".join(FACTORS))
    p.add_argument("--gains-json", default=None, help="gain_search.py output: use its best set as k̂")
    p.add_argument("--result", default=str(RESULT),
                   help="where the JSON goes (default benchmarks/results/variation_ablation.json; '-': print only)")
    args = p.parse_args()
    torch.set_num_threads(1)
    t0 = time.time()
    k_hat = None
    if args.gains_json:
        best = json.load(open(args.gains_json))["best"]["gains"]
        k_hat = torch.tensor([best[n] for n in GAIN_NAMES])
    tasks = decompose_fit_range(FitRange())
    settings = [("none", VariationConfig.none()), ("realistic", VariationConfig.realistic())]
    settings += [(f, VariationConfig.only(f)) for f in args.factors.split(",") if f]
    table, spread = [], {}
    for method in args.methods.split(","):
        for name, var in settings:
            cells, recs = evaluate_method(method, tasks, args.trials, args.seed, var, k_hat=k_hat)
            for c in cells:
                table.append({"method": method, "variation": name, "task": c.task, "success_rate": c.success_rate,
                              "max_force_n": c.max_force_n, "max_moment_nm": c.max_moment_nm,
                              "mean_steps": c.mean_steps, **c.extra})
            if method == "fvfc-cp" and name == "realistic":
                for t in tasks:
                    f = [r.interference_force for r in recs if r.task == t.name and r.interference_force is not None]
                    if t.fit < 0 and f:
                        spread[t.name] = {"mean_n": float(np.mean(f)), "min_n": float(np.min(f)),
                                          "max_n": float(np.max(f)), "episodes": len(f)}
    summary = {}
    for r in table:
        summary.setdefault(r["method"], {}).setdefault(r["variation"], []).append(r["success_rate"])
    summary = {m: {v: {"mean": float(np.mean(s)), "worst": float(np.min(s))} for v, s in d.items()}
               for m, d in summary.items()}
    out = {"trials": args.trials, "summary": summary, "rows": table,
           "interference_force_spread_realistic": spread, "seconds": round(time.time() - t0, 1)}
    out = json.loads(json.dumps(out, default=lambda x: None))  # as before: what JSON cannot hold is null
    write_and_print(args.result, out, indent=2)


if __name__ == "__main__":
    main()
