"""Contact-model validation as a result file: ``fitrl physics`` straight descents, with provenance.

Writes ``benchmarks/results/physics.json``: the aligned descents at every fit amount of the default
``fitrl physics`` set (interference force linear in |f|, clearance without side force) and the
0.3 mm-offset descents (stopped on the top face), the same rows as ``fitrl physics --json``.

    python -m benchmarks.reproduce.physics
"""

from __future__ import annotations

import argparse
import sys

from fitrl.common.provenance import write_and_print
from fitrl.evaluation.physics_check import run_physics_check
from benchmarks import RESULTS

RESULT = RESULTS / "physics.json"
FITS_MM = [0.005, 0.02, 0.04, -0.005, -0.01, -0.02, -0.03, -0.04]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--result", default=str(RESULT), help="output JSON ('-': print only)")
    args = p.parse_args(argv)
    res = run_physics_check(FITS_MM)
    res["offset_0.3mm"] = run_physics_check([0.02, -0.02], offset_mm=0.3)["cases"]
    write_and_print(args.result, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
