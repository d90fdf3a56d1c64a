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
cell. Each method's evaluation per seed and k̂'s are kept in the runs folder (``robustness-K-<method>.json``,
``robustness-fvfc-cp.json``; an older folder's ``robustness-K.json`` with both methods is read too) and reused
when trials, episode seed, grid and run match, so seeds, and DR later, can be added.

``--no-dr`` evaluates the students alone, for a folder whose DR is not trained: each seed's ``dr`` is null,
``misses_90`` counts the cells where k̂ reaches 90 %, and ``pd_minus_dr`` is null.

    python -m benchmarks.reproduce.robustness_seeds --runs-dir runs/seeds-robust --config robust --seed-list 0 --trials 50
    python -m benchmarks.reproduce.robustness_seeds --runs-dir runs/seeds-robust-fbcc --seed-list 0,1 --no-dr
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


def config_root(runs_dir: str | Path, config: str) -> Path:
    """The seeds folder of ``config`` in ``runs_dir``, as an absolute path: the evaluations' cache keys name
    their run folders by it, so a call with a relative ``--runs-dir`` reuses one made with the absolute path.

    >>> config_root("runs/x", "configs/robust.yaml") == config_root(Path.cwd() / "runs" / "x", "robust")
    True
    """
    return (Path(runs_dir) / Path(config).stem).resolve()


def _read_cached(path: Path, key: dict) -> dict | None:
    """The result ``path`` holds for ``key``, else None."""
    if path.is_file():
        d = json.loads(path.read_text())
        if d.get("key") == key:
            return d["result"]
    return None


def _cached(path: Path, key: dict, compute) -> dict:
    """``compute()`` unless ``path`` holds a result with the same ``key``; written atomically."""
    res = _read_cached(path, key)
    if res is not None:
        return res
    res = compute()
    write_json_atomic(path, {"key": key, "result": res}, indent=None)
    return res


def compare(student: dict, dr: dict | None, base: dict, names: list[str]) -> dict:
    """The per-seed checks on the grid's cells ``names`` (rows in the same order in every method); without
    DR (``dr=None``) the 90 % check is on k̂ alone and ``pd_minus_dr`` is None.

    >>> r = lambda *s: {"rows": [{"success_rate": x} for x in s]}
    >>> c = compare(r(0.9, 0.5), r(1.0, 0.95), r(0.8, 0.6), ["a", "b"])
    >>> [m["cell"] for m in c["below_base"]], [m["cell"] for m in c["misses_90"]], round(c["pd_minus_dr"]["mean"], 3)
    (['b'], ['b'], -0.275)
    """
    below, misses, diff = [], [], []
    dr_rows = dr["rows"] if dr is not None else [None] * len(names)
    for n, s, d, b in zip(names, student["rows"], dr_rows, base["rows"]):
        ps, pb = s["success_rate"], b["success_rate"]
        pd = d["success_rate"] if d is not None else None
        if ps < pb:
            below.append({"cell": n, "success": ps, "base": pb})
        if max(pb, pd if pd is not None else 0.0) >= TARGET and ps < TARGET:
            misses.append({"cell": n, "success": ps, "base": pb, "dr": pd})
        if pd is not None:
            diff.append(ps - pd)
    return {"below_base": below, "misses_90": misses,
            "pd_minus_dr": {"mean": sum(diff) / len(diff), "min": min(diff)} if diff else None}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs-dir", required=True, help="the runs folder of benchmarks/reproduce/seeds.py --distill --dr")
    p.add_argument("--config", default="robust", help="its --config (the sub-folder)")
    p.add_argument("--seed-list", default="0", help="comma-separated training seeds")
    p.add_argument("--trials", type=int, default=100, help="episodes per cell")
    p.add_argument("--seed", type=int, default=23456, help="episode seed set (fitrl robustness's default)")
    p.add_argument("--no-dr", action="store_true", help="the students alone (DR not trained in the folder)")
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
    root = config_root(args.runs_dir, args.config)
    methods = ["fvfc-mtrl-pd"] + ([] if args.no_dr else ["dr"])
    runs = {k: {m: d for m, d in (("fvfc-mtrl-pd", root / f"seed{k}" / "student-buffer"), ("dr", root / f"dr-seed{k}"))
                if m in methods} for k in seeds}
    for k, r in runs.items():
        for m, d in r.items():
            if not (d / "actor_meta.json").is_file():
                raise SystemExit(f"robustness_seeds: seed {k}: {d} has no actor_meta.json (run benchmarks/reproduce/"
                                 f"seeds.py --distill{'' if m == 'fvfc-mtrl-pd' else ' --dr'} for it first"
                                 f"{', or pass --no-dr' if m == 'dr' else ''})")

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
                              grid=grid, config=cell_sim_config(cell), variation_name="realistic", echo=_log,
                              cell=cell)

    base = _cached(root / "robustness-fvfc-cp.json", key, lambda: evaluate(["fvfc-cp"], {}))["methods"]["fvfc-cp"]
    per_seed = {}
    for k in seeds:
        _log(f"robustness_seeds: seed {k}")
        both = _read_cached(root / f"robustness-{k}.json", key | {"runs": {m: str(d) for m, d in runs[k].items()}})
        res = {}
        for m in methods:
            res[m] = (both["methods"][m] if both else
                      _cached(root / f"robustness-{k}-{m}.json", key | {"run": str(runs[k][m])},
                              lambda m=m: evaluate([m], {m: runs[k][m]}))["methods"][m])
        per_seed[str(k)] = ({m: {f: res[m][f] for f in ("map", "fit", "chamfer", "offset", "offset_mean")}
                             if m in res else None for m in ("fvfc-mtrl-pd", "dr")}
                            | compare(res["fvfc-mtrl-pd"], res.get("dr"), base, names))
    result = {"config": args.config, "runs_dir": args.runs_dir, "cell": cell, "trials": args.trials, "seed": args.seed,
              "target": TARGET, "grid": {"fits_mm": list(grid.fits_mm), "chamfers": [c.label for c in grid.chamfers],
                                         "offset_scales": list(grid.offset_scales),
                                         "offset_fits_mm": list(grid.offset_fits_mm)},
              "fvfc-cp": {f: base[f] for f in ("map", "fit", "chamfer", "offset", "offset_mean")},
              "seeds": per_seed,
              "summary": {"n_seeds": len(seeds),
                          "seeds_never_below_base": [k for k, r in per_seed.items() if not r["below_base"]],
                          "seeds_meeting_90": [k for k, r in per_seed.items() if not r["misses_90"]],
                          "pd_minus_dr_mean": (None if args.no_dr else
                                               sum(r["pd_minus_dr"]["mean"] for r in per_seed.values()) / len(seeds))},
              "seconds": round(time.time() - t0, 1)}  # this call's; cached evaluations cost nothing here
    out = args.result or RESULTS / f"robustness_{Path(args.config).stem}.json"
    write_and_print(out, result, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
