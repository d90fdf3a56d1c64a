"""``fitrl physics``: straight descents that validate the contact model (one row per fit amount).

``--chamfer-mm 0`` gives a hole without chamfer (paper G7); ``--edge-break-mm`` sets the edge breaks
(peg bottom edge, and the hole edge when it has no chamfer). Example::

    fitrl physics --chamfer-mm 0 --fits 0.02,-0.01,-0.02 --offset-mm 0.05
"""

from __future__ import annotations

import argparse
import json
import re


def floats(text: str) -> list[float]:
    """``"0.01,-0.02"`` → ``[0.01, -0.02]`` (an argparse ``type``); empty or non-numeric: an error."""
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers (mm), got {text!r}") from e
    if not vals:
        raise argparse.ArgumentTypeError(f"{text!r}: expected at least one fit amount in mm, e.g. --fits 0.02,-0.03")
    return vals


# argparse takes "-0.02,-0.03" for an option (its negative-number pattern covers single numbers only);
# this parser has no option that starts with "-<digit>", so any such token is a value.
NEGATIVE_VALUES = re.compile(r"^-\.?\d")


def check_chamfer_mm(value: float | None) -> float | None:
    """``--chamfer-mm`` within GeometryConfig's chamfer range (in mm), or None; else a ValueError naming it."""
    from fitrl.envs.config import GeometryConfig

    top = min(1.0, GeometryConfig().wall_thickness * 1e3)
    if value is not None and not 0.0 <= value <= top:  # False for NaN
        raise ValueError(f"--chamfer-mm={value!r}: expected a number in [0, {top:g}] mm")
    return value


def _run(args: argparse.Namespace) -> int:
    from fitrl.envs.config import MAX_EDGE_BREAK
    from fitrl.evaluation.physics_check import check_start, descent_config, format_table, run_physics_check

    if not args.fits:
        raise ValueError("--fits: expected at least one fit amount (mm)")
    check_chamfer_mm(args.chamfer_mm)
    for flag, value in (("--edge-break-mm", args.edge_break_mm), ("--peg-edge-break-mm", args.peg_edge_break_mm),
                        ("--hole-edge-break-mm", args.hole_edge_break_mm)):
        if value is not None and not (isinstance(value, float) and 0.0 <= value <= MAX_EDGE_BREAK * 1e3):
            raise ValueError(f"{flag}={value!r}: expected a number in [0, {MAX_EDGE_BREAK * 1e3:g}] mm (ISO 13715 "
                             "edge-break sizes; a larger edge is a chamfer: --chamfer-mm)")
    config = descent_config(args.chamfer_mm, args.edge_break_mm, args.peg_edge_break_mm, args.hole_edge_break_mm)
    check_start(args.offset_mm, args.tilt_deg, config, names=("--offset-mm", "--tilt-deg"))
    result = run_physics_check(args.fits, offset_mm=args.offset_mm, tilt_deg=args.tilt_deg, config=config)
    print(json.dumps(result, indent=2) if args.json else format_table(result))
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("physics", help="validate the contact model with straight descents")
    p._negative_number_matcher = NEGATIVE_VALUES  # --fits -0.02,-0.03 is a value, not an option
    p.add_argument("--fits", type=floats, default=[0.005, 0.02, 0.04, -0.005, -0.01, -0.02, -0.03, -0.04],
                   help="fit amounts f = d_hole - d_peg in mm, comma-separated")
    p.add_argument("--offset-mm", type=float, default=0.0, help="initial lateral offset (x) in mm")
    p.add_argument("--tilt-deg", type=float, default=0.0, help="initial tilt about y in degrees")
    p.add_argument("--chamfer-mm", type=float, default=None,
                   help="45° chamfer on the hole edge in mm (default 0.1; 0 = no chamfer, paper G7)")
    p.add_argument("--edge-break-mm", type=float, default=None,
                   help="edge break in mm on the peg's bottom edge and on the hole edge when it has no chamfer "
                        "(default 0.03, ISO 13715; 0 = mathematically sharp edges)")
    p.add_argument("--peg-edge-break-mm", type=float, default=None, help="peg bottom edge break only (mm)")
    p.add_argument("--hole-edge-break-mm", type=float, default=None,
                   help="hole edge break only (mm; used when the chamfer is 0)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_run)
