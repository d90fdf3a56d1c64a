"""``fitrl`` command line: one sub-command per stage; each prints a table or, with ``--json``, JSON."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from e


def _cmd_physics(args: argparse.Namespace) -> int:
    from fitrl.physics_check import format_table, run_physics_check

    result = run_physics_check(args.fits, offset_mm=args.offset_mm, tilt_deg=args.tilt_deg)
    print(json.dumps(result, indent=2) if args.json else format_table(result))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fitrl", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    ph = sub.add_parser("physics", help="validate the contact model with straight descents")
    ph.add_argument("--fits", type=_floats, default=[0.005, 0.02, 0.04, -0.005, -0.01, -0.02, -0.03, -0.04],
                    help="fit amounts f = d_hole - d_peg in mm, comma-separated")
    ph.add_argument("--offset-mm", type=float, default=0.0, help="initial lateral offset (x) in mm")
    ph.add_argument("--tilt-deg", type=float, default=0.0, help="initial tilt about y in degrees")
    ph.add_argument("--json", action="store_true")
    ph.set_defaults(func=_cmd_physics)

    from fitrl import distill_cmd, evaluate_cmd, pipeline, report, train_cmd, vision_check

    evaluate_cmd.add_parser(sub)
    train_cmd.add_parser(sub)
    vision_check.add_parser(sub)
    distill_cmd.add_parser(sub)
    report.add_parser(sub)
    pipeline.add_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    import logging

    logging.getLogger("torchrl").setLevel(logging.WARNING)  # its INFO lines go to stdout, where results go
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as e:  # bad input: a clear message, no traceback
        print(f"fitrl {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
