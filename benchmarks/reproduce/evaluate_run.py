"""Evaluate a trained run folder's actor on fresh episodes and keep the numbers (with provenance).

``fitrl evaluate`` prints rows; this writes them under ``benchmarks/results/`` with the command,
commit, date and cores, so a number quoted from a run folder (which ``runs/`` does not keep) has a
source. The method is read from the run's ``actor_meta.json`` unless given.

    python -m benchmarks.reproduce.evaluate_run runs/default/mtrl --trials 50 --seed 12345 --result benchmarks/results/x.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fitrl.common.provenance import write_and_print
from fitrl.common.validate import check_int


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir")
    p.add_argument("--method", default=None, help="default: the run's algorithm's method")
    p.add_argument("--which", default="best", choices=["best", "final"])
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--seed", type=int, default=777, help="evaluation seed (episode seeds derive from it)")
    p.add_argument("--variation", default="realistic")
    p.add_argument("--result", required=True, help="output JSON ('-': print only)")
    args = p.parse_args(argv)
    check_int("--trials", args.trials, lo=1)
    from fitrl.envs.variation import VariationConfig
    from fitrl.evaluation.evaluate import RUN_METHOD, evaluate_method
    from fitrl.episodes import policy_tasks
    from fitrl.models.saved_actor import read_meta

    meta = read_meta(args.run_dir)
    method = args.method or RUN_METHOD[meta["algo"]]
    tasks = policy_tasks(meta, "train" if meta.get("task_encoding") else "eval")
    cells, _ = evaluate_method(method, tasks, args.trials, args.seed, VariationConfig.from_name(args.variation),
                               run_dir=args.run_dir, which=args.which)
    summary = {}
    run_summary = Path(args.run_dir) / "summary.json"
    if run_summary.exists():
        import json

        s = json.loads(run_summary.read_text())
        summary = {k: s.get(k) for k in ("steps", "updates", "wall_s", "best")}
    write_and_print(args.result, {"run": str(args.run_dir), "method": method, "which": args.which,
                                  "trials": args.trials, "eval_seed": args.seed, "variation": args.variation,
                                  "success": {c.task: c.success_rate for c in cells},
                                  "rows": [c.row() for c in cells], "run_summary": summary})
    return 0


if __name__ == "__main__":
    sys.exit(main())
