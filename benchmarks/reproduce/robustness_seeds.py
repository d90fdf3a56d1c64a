"""The robustness report over the seeds of a ``benchmarks/reproduce/seeds.py --distill --dr`` runs folder.

Per seed K the student (``<runs-dir>/<config>/seedK/student-buffer``) and DR (``.../dr-seedK``) are evaluated
on the report's grid (:mod:`fitrl.evaluation.robustness`: fit × hole edge, start-offset scales); FVFC-CP (k̂,
no learning) once, on the same seeded episodes. Written with provenance to ``--result``::

    {"config", "trials", "seed", "grid", "fvfc-cp": {map, fit, chamfer, offset, offset_mean},
     "seeds": {K: {"fvfc-mtrl-pd": {...}, "dr": {...}, "below_base": [{"cell", "success", "base"}],
                   "misses_90": [{"cell", "success", "base", "dr"}], "pd_minus_dr": {"mean", "min"}}},
     "summary": {"n_seeds", "seeds_never_below_base", "seeds_meeting_90", "pd_minus_dr_mean"}, "seconds"}

``below_base``: the student's cells under k̂'s success (the robust recipe's "never below k̂"); ``misses_90``:
cells where k̂ or DR reach 90 % and the student does not; ``pd_minus_dr``: student − DR over every grid
cell. Each seed's and k̂'s evaluation is kept in the runs folder (``robustness-K.json``,
``robustness-fvfc-cp.json``) and reused when trials, episode seed and grid match, so seeds can be added.

    python -m benchmarks.reproduce.robustness_seeds --runs-dir runs/seeds-robust --config robust --seed-list 0 --trials 50
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from fitrl.common.io import write_json_atomic
from fitrl.common.validate import check_int

#: the student's success needed where k̂ or DR reaches it (issue 32's grid target)
TARGET = 0.9


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)  # stdout is the result JSON alone


def _cached(path: Path, key: dict, compute) -> dict:
    """``compute()`` unless ``path`` holds a result with the same ``key``; written atomically."""
    if path.is_file():
        d = json.loads(path.read_text())
        if d.get("key") == key:
            return d["result"]
    res = compute()
    write_json_atomic(path, {"key": key, "result": res}, indent=None)
    return res


def compare(student: dict, dr: dict, base: dict, names: list[str]) -> dict:
    """The per-seed checks on the grid's cells ``names`` (rows in the same order in every method).

    >>> r = lambda *s: {"rows": [{"success_rate": x} for x in s]}
    >>> c = compare(r(0.9, 0.5), r(1.0, 0.95), r(0.8, 0.6), ["a", "b"])
    >>> [m["cell"] for m in c["below_base"]], [m["cell"] for m in c["misses_90"]], round(c["pd_minus_dr"]["mean"], 3)
    (['b'], ['b'], -0.275)
    """
    below, misses, diff = [], [], []
    for n, s, d, b in zip(names, student["rows"], dr["rows"], base["rows"]):
        ps, pd, pb = s["success_rate"], d["success_rate"], b["success_rate"]
        if ps < pb:
            below.append({"cell": n, "success": ps, "base": pb})
        if max(pb, pd) >= TARGET and ps < TARGET:
            misses.append({"cell": n, "success": ps, "base": pb, "dr": pd})
        diff.append(ps - pd)
    return {"below_base": below, "misses_90": misses,
            "pd_minus_dr": {"mean": sum(diff) / len(diff), "min": min(diff)}}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs-dir", required=True, help="the runs folder of benchmarks/reproduce/seeds.py --distill --dr")
    p.add_argument("--config", default="robust", help="its --config (the sub-folder)")
    p.add_argument("--seed-list", default="0", help="comma-separated training seeds")
    p.add_argument("--trials", type=int, default=100, help="episodes per cell")
    p.add_argument("--seed", type=int, default=23456, help="episode seed set (fitrl robustness's default)")
    p.add_argument("--result", default=None, help="output JSON (default benchmarks/results/robustness_<config>.json; "
                                                  "-: print only)")
    args = p.parse_args(argv)
    check_int("--trials", args.trials, lo=1)
    try:
        seeds = [int(s) for s in args.seed_list.split(",") if s.strip()]
    except ValueError:
        raise SystemExit(f"robustness_seeds: --seed-list={args.seed_list!r}: expected comma-separated integers")
    if not seeds:
        raise SystemExit(f"robustness_seeds: --seed-list={args.seed_list!r}: no seed")
    root = Path(args.runs_dir) / Path(args.config).stem
    runs = {k: {"fvfc-mtrl-pd": root / f"seed{k}" / "student-buffer", "dr": root / f"dr-seed{k}"} for k in seeds}
    for k, r in runs.items():
        for m, d in r.items():
            if not (d / "actor_meta.json").is_file():
                raise SystemExit(f"robustness_seeds: seed {k}: {d} has no actor_meta.json (run benchmarks/reproduce/"
                                 f"seeds.py --distill --dr for it first)")

    from fitrl.common.provenance import write_and_print
    from fitrl.envs.cells import cell_sim_config, cell_variation
    from fitrl.episodes.policy_env import meta_cell
    from fitrl.evaluation.robustness import RobustnessGrid, grid_tasks, run_robustness
    from fitrl.models.saved_actor import read_meta
    from benchmarks import RESULTS

    t0 = time.time()
    grid = RobustnessGrid().check()
    cells, offsets = grid_tasks(grid)
    names = [t.name for t in cells + offsets]
    cell = meta_cell(read_meta(str(runs[seeds[0]]["fvfc-mtrl-pd"])))
    variation = cell_variation(cell, "realistic")
    key = {"trials": args.trials, "seed": args.seed, "cells": names, "cell": cell}

    def evaluate(methods, run_dirs):
        return run_robustness(methods, {m: str(d) for m, d in run_dirs.items()}, args.trials, args.seed, variation,
                              grid=grid, config=cell_sim_config(cell), variation_name="realistic", echo=_log)

    base = _cached(root / "robustness-fvfc-cp.json", key, lambda: evaluate(["fvfc-cp"], {}))["methods"]["fvfc-cp"]
    per_seed = {}
    for k in seeds:
        _log(f"robustness_seeds: seed {k}")
        res = _cached(root / f"robustness-{k}.json", key | {"runs": {m: str(d) for m, d in runs[k].items()}},
                      lambda: evaluate(["fvfc-mtrl-pd", "dr"], runs[k]))["methods"]
        per_seed[str(k)] = {m: {f: res[m][f] for f in ("map", "fit", "chamfer", "offset", "offset_mean")}
                            for m in ("fvfc-mtrl-pd", "dr")} | compare(res["fvfc-mtrl-pd"], res["dr"], base, names)
    result = {"config": args.config, "runs_dir": args.runs_dir, "cell": cell, "trials": args.trials, "seed": args.seed,
              "target": TARGET, "grid": {"fits_mm": list(grid.fits_mm), "chamfers": [c.label for c in grid.chamfers],
                                         "offset_scales": list(grid.offset_scales),
                                         "offset_fits_mm": list(grid.offset_fits_mm)},
              "fvfc-cp": {f: base[f] for f in ("map", "fit", "chamfer", "offset", "offset_mean")},
              "seeds": per_seed,
              "summary": {"n_seeds": len(seeds),
                          "seeds_never_below_base": [k for k, r in per_seed.items() if not r["below_base"]],
                          "seeds_meeting_90": [k for k, r in per_seed.items() if not r["misses_90"]],
                          "pd_minus_dr_mean": sum(r["pd_minus_dr"]["mean"] for r in per_seed.values()) / len(seeds)},
              "seconds": round(time.time() - t0, 1)}  # this call's; cached evaluations cost nothing here
    out = args.result or RESULTS / f"robustness_{Path(args.config).stem}.json"
    write_and_print(out, result, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
