"""``fitrl run``: the whole method end to end, each stage resumable (``make run``).

Stages (folder ``runs_dir/<name>/``): ``physics`` → ``train`` (MTRL) → ``baselines`` → ``distill`` →
``evaluate`` → ``report``; ``stages.json`` records the finished ones and a restart skips them.
``jobs: N`` (run config) with N >= 2 runs them as up to N job processes. The pipeline itself is
:func:`fitrl.pipeline.run_pipeline`; this module parses the arguments and prints the summary.

    fitrl run                          # configs/run/default.yaml
    fitrl run --config quick seed=1    # configs/run/quick.yaml over it, then key=value overrides
"""

from __future__ import annotations

import argparse
import sys

from fitrl.common.jobs import JobsFailed
from fitrl.pipeline.run import run_pipeline
from fitrl.pipeline.summary import print_summary

__all__ = ["add_parser"]


def _run(args: argparse.Namespace) -> int:
    try:
        res = run_pipeline(args.config, args.overrides, echo=lambda m: print(m, file=sys.stderr, flush=True))
    except JobsFailed as e:  # the jobs that could run have finished; a restart resumes the rest
        print(f"fitrl run: error: {e}", file=sys.stderr)
        return 1
    print_summary(res)
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="the whole method end to end (resumable): train, distill, evaluate, report",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("overrides", nargs="*", metavar="key=value")
    p.add_argument("--config", default="default", help="configs/run/NAME.yaml merged over configs/run/default.yaml")
    p.set_defaults(func=_run)
