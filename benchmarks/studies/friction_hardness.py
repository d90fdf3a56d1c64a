"""Does harder friction make the constant controllers fail as on the paper's cell? (issue #31)

MuJoCo's friction is velocity-regularised: a contact loaded below its friction limit still creeps, so the
simulator has no true stiction (docs/simulator.md, "Contact parameters"). The calibration left FVFC-CP and FBCC
with tuned constant gains at 95–97 % on T1–T4 (the paper's: 61 and 42 %) because, in this model, a peg standing
on the hole's top face is recovered by constant force gains (docs/simulator.md, "Cell calibration"). The elliptic
cone's ``impratio`` (``ContactConfig.impratio``, MuJoCo's ``option/impratio``) makes the friction constraint
harder, i.e. less creep at the same friction coefficient. This study moves it over its allowed range and
measures, on common episode seeds in the first fit's cell ``realistic-v1`` (impratio 1; its values recorded)
with that cell's k̂ (``K_HAT_V1``; FBCC: ``configs/gains/fbcc.yaml``, the current cell's since the refit):

* the contact model itself (``fitrl physics``'s straight descents): the interference force slope (N/mm, the
  cell's contact calibration) and the 0.3 mm-offset descents that stop on the top face;
* FVFC-CP (k̂) and FBCC (their tuned constant gains) on T1–T4: success and failure causes per subtask, the
  T2 / T4 maxima of the successful episodes, and for FVFC-CP the calibration objective against the paper's row;
* the seconds each measurement took (a harder constraint can cost the solver iterations).

A setting that cuts the constant controllers' success towards the paper's while the contact model keeps its
interference slope is a candidate free parameter for the next calibration; this study changes no default.
It did: the refit with ``impratio`` free (``benchmarks/tools/calibrate_cell.py``) is the ``realistic`` cell.

    python -m benchmarks.studies.friction_hardness --trials 100
    python -m benchmarks.studies.friction_hardness --impratios 1,10 --methods fvfc-cp --trials 20 --result -
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import torch

from fitrl.common.provenance import write_and_print
from fitrl.envs.cells import cell_values, sim_config_for
from fitrl.envs.config import IMPRATIO_RANGE
from fitrl.evaluation.physics_check import run_physics_check
from fitrl.report.paper_numbers import TABLE3
from fitrl.transforms.controller import K_HAT_V1
from benchmarks import RESULTS
from benchmarks.reproduce.physics import FITS_MM
from benchmarks.tools.calibrate_cell import measure, objective

RESULT = RESULTS / "friction_hardness.json"
#: the cell the study moves impratio in: the first fit, where impratio was 1
CELL = "realistic-v1"
METHODS = ("fvfc-cp", "fbcc")
DEFAULT_IMPRATIOS = "1,3,10,30,100"


def _physics(config) -> dict:
    aligned = run_physics_check(FITS_MM, config=config)
    offset = run_physics_check([0.02, -0.02], offset_mm=0.3, config=config)["cases"]
    return {"slope_n_per_mm": aligned["fit"]["slope_n_per_mm"], "r2": aligned["fit"]["r2"],
            "aligned": [{k: c[k] for k in ("fit_mm", "axial_force_n", "max_lateral_force_n", "outcome")}
                        for c in aligned["cases"]],
            "offset_0.3mm": [{k: c[k] for k in ("fit_mm", "depth_mm", "max_axial_force_n", "outcome")}
                             for c in offset]}


def _impratios(text: str, p: argparse.ArgumentParser) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x]
    except ValueError:
        p.error(f"--impratios={text!r}: expected comma-separated numbers")
    lo, hi = IMPRATIO_RANGE
    bad = [v for v in values if not lo <= v <= hi]
    if bad or not values:
        p.error(f"--impratios={text!r}: each value in [{lo:g}, {hi:g}], at least one")
    return values


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--impratios", default=DEFAULT_IMPRATIOS, help="comma-separated ContactConfig.impratio values")
    p.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated, of {', '.join(METHODS)}")
    p.add_argument("--trials", type=int, default=100, help="episodes per subtask, method and setting (common seeds)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--result", default=str(RESULT), help="result JSON ('-': print only)")
    a = p.parse_args(argv)
    ratios = _impratios(a.impratios, p)
    methods = [m for m in a.methods.split(",") if m]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods or a.trials < 1:
        p.error(f"--methods: unknown {unknown}; allowed {', '.join(METHODS)}" if unknown or not methods
                else f"--trials={a.trials}: expected >= 1")
    torch.set_num_threads(1)
    t0 = time.time()
    base = cell_values(CELL)
    rows = []
    for x in ratios:
        config = sim_config_for(base)
        config = replace(config, contact=replace(config.contact, impratio=x))
        t1 = time.time()
        row = {"impratio": x, "physics": _physics(config), "physics_seconds": round(time.time() - t1, 1)}
        for m in methods:
            t1 = time.time()
            r = measure(base, a.trials, a.seed, contact_extra={"impratio": x}, method=m, k_hat=K_HAT_V1)
            row[m] = {"success": r["success"], "mean_success": sum(r["success"].values()) / 4,
                      "failure_causes": r["failure_causes"], "interference_n": r["interference_n"],
                      "maxima": {t: r[t] for t in ("T2", "T4")}, "seconds": round(time.time() - t1, 1),
                      **({"objective": objective(r)} if m == "fvfc-cp" else {})}
            print(f"[impratio {x:g}] {m}: success {r['success']}", flush=True)
        rows.append(row)
    out = {"question": __doc__.splitlines()[0], "cell": CELL, "cell_values": base,
           "trials_per_subtask": a.trials, "seed": a.seed, "methods": methods,
           "paper": {m: {f"T{j + 1}": TABLE3[m][j][1] / 100 for j in range(4)} for m in methods},
           "settings": rows, "seconds": round(time.time() - t0, 1)}
    write_and_print(None if a.result == "-" else a.result, out)
    return out


if __name__ == "__main__":
    main()
