"""``fitrl distill RUN_DIR``: distil a run's MTRL teachers into one task-agnostic student.

Examples::

    fitrl distill runs/NAME                       # student in runs/NAME/student/
    fitrl distill runs/NAME --out student-dagger --dagger-rounds 2   # runs/NAME/student-dagger/
    fitrl distill runs/NAME --json                # the summary as JSON on stdout (nothing else there)

``--out`` is resolved against the run folder, not the working directory (an absolute path is used
as given); a folder that exists and is not empty is refused, so nothing is overwritten.
"""

from __future__ import annotations

import argparse
import json
import logging

from fitrl.common.validate import check_int, check_number
from fitrl.distillation.run import distill
from fitrl.training.kept import check_which_arg


def _check(args: argparse.Namespace) -> None:
    """Every numeric flag, before anything is read (``--name=value: expected …``)."""
    check_int("--epochs", args.epochs, lo=1)
    check_int("--batch-size", args.batch_size, lo=1)
    check_number("--lr", args.lr, lo=0.0, open_lo=True)
    check_int("--patience", args.patience, lo=1)
    check_int("--seed", args.seed, lo=0)
    check_int("--dagger-rounds", args.dagger_rounds, lo=0)
    check_int("--dagger-episodes", args.dagger_episodes, lo=1)
    if args.max_samples is not None:
        check_int("--max-samples", args.max_samples, lo=2)


def _run(args: argparse.Namespace) -> int:
    logging.getLogger("torchrl").setLevel(logging.WARNING)  # its INFO lines go to stdout, the JSON's place
    _check(args)
    s = distill(args.run_dir, out=args.out, epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                patience=args.patience, seed=args.seed, dagger_rounds=args.dagger_rounds,
                dagger_episodes=args.dagger_episodes, teacher=args.teacher, max_samples=args.max_samples)
    brief = {k: v for k, v in s.items() if k != "histories"}
    print(json.dumps(brief, indent=2) if args.json else "\n".join(f"{k}: {v}" for k, v in brief.items()))
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("distill", help="distil the MTRL teachers of a run into one task-agnostic student",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", help="the MTRL (mtsac) run folder: the teachers and their saved replay buffers")
    p.add_argument("--out", default="student",
                   help="student folder, resolved against RUN_DIR (not the working directory; an absolute path "
                        "is used as given); must not exist or be empty (default: student -> RUN_DIR/student)")
    p.add_argument("--epochs", type=int, default=60)
    p.add_argument("--batch-size", type=int, default=512)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--patience", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--teacher", default="best", type=check_which_arg,
                   help="the teachers' actor: best | final | step:N (a run trained with eval.keep_actors=true) | "
                        "kept:MODE (the step eval.select=MODE would have kept, fitrl.training.kept)")
    p.add_argument("--dagger-rounds", type=int, default=0, help="DAgger refinement rounds (0: off)")
    p.add_argument("--dagger-episodes", type=int, default=25, help="student episodes per subtask per round")
    p.add_argument("--max-samples", type=int, default=None)
    p.add_argument("--json", action="store_true", help="print the summary as JSON (stdout holds only the JSON)")
    p.set_defaults(func=_run)
