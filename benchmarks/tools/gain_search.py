"""Constant-gain search for a constant baseline: FVFC-CP (k̂, 10 FVFC gains) or FBCC (9 FBCC gains).

Both methods get the same seeded search and the same budget (``--sets`` × ``--trials`` per subtask):

1. random: ``--sets`` − ``--local-sets`` sets — the method's prior (FVFC-CP: k̂; FBCC: FBCC_PRIOR),
   then half uniform over the gain box, half uniform within ±30 % of the half-range around the prior;
2. refinement: ``--local-sets`` sets drawn around the ``--refine`` best of stage 1 (uniform within
   ±``--local-radius`` of the half-range), each set on every subtask with ``--trials`` episodes
   (the same episode seeds in both stages and for both methods);
3. final: the ``--refine`` best of stages 1–2 re-run with ``--refine-trials`` on fresh seeds (seed +
   1000) with the method's reference sets; the best by worst-subtask success (mean breaks ties);
4. hold-out (``--holdout-trials`` > 0): the chosen set and the references on a third seed set
   (``--holdout-seed``), free of the selection's bias — the numbers to report.

Score of a set: worst-subtask success + 1e-3 · mean success. References: FVFC-CP ``default_k_hat``
(k̂); FBCC ``prior`` (FBCC_PRIOR) and ``old_fbcc`` (fitrl ≤ 0.2's FBCC: FVFC-CP with k_V = 0).

Writes ``benchmarks/results/gain_search_<method>_<variation>[_ground_truth][_<cell>][_impratio<X>].json`` with its
``provenance``: {"method", "variation", "gain_names", "budget": {"evaluated_sets", "trials_per_set",
"final_sets", "final_trials", "holdout_trials", "episodes"}, "best", "top", "references",
"holdout", "best_per_task_success", "seed", "seconds"} (plus the older keys "sets", "trials",
"refine_trials", and for FVFC-CP "default_k_hat"). ``--write-gains`` also writes the chosen set and
the budget to the ``--cell``'s gains file (:mod:`fitrl.transforms.cell_gains`: ``configs/gains/<method>.yaml`` in
the default cell, ``configs/gains/<cell>/<method>.yaml`` in another; in the default cell FVFC-CP's k̂ stays in
code as the MTRL prior); ``--gains-from RESULT_JSON`` writes that file from a saved result of that cell without
searching (:func:`gains_yaml`: the committed gains files are what it writes from their results, e.g.
``configs/gains/fbcc.yaml`` from ``benchmarks/results/gain_search_fbcc_realistic.json``, checked by
``tests/test_gain_search.py``).

Usage:
    python -m benchmarks.tools.gain_search --method fbcc --sets 96 --trials 8 --refine-trials 50 --write-gains
    python -m benchmarks.tools.gain_search --method fvfc-cp --sets 96 --trials 8 --refine-trials 50
    python -m benchmarks.tools.gain_search --gains-from benchmarks/results/gain_search_fbcc_realistic.json
    python -m benchmarks.tools.gain_search --gains-from benchmarks/results/gain_search_fvfc-cp_realistic_v1.json --cell realistic-v1
    python -m benchmarks.tools.gain_search --method fvfc-cp --impratio 100 --holdout-trials 100   # harder friction
"""

from __future__ import annotations

import argparse
import shlex
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
import yaml

from fitrl.episodes.rollout import episode_seed, run_episodes, zero_policy
from fitrl.common.io import read_json_object, write_text_atomic
from fitrl.common.provenance import write_and_print
from fitrl.envs import FitRange, decompose_fit_range
from fitrl.envs.cells import CELL_NAMES, cell_sim_config, cell_values, cell_variation
from fitrl.envs.config import IMPRATIO_RANGE
from fitrl.transforms.agent_env import make_agent_env
from fitrl.transforms.controller import DEFAULT_FBCC, DEFAULT_K_HAT, GAIN_HIGH, GAIN_LOW, GAIN_NAMES, FVFCController
from fitrl.transforms.fbcc import FBCC_GAIN_NAMES, FBCC_HIGH, FBCC_LOW, FBCC_PRIOR, FBCCController
from fitrl.transforms.methods import DEFAULT_CELL, gains_file
from benchmarks import RESULTS, ROOT, cell_suffix

SEED_DEFAULT = 0  # --seed


#: per method: gain names, box, prior, reference sets (name -> (controller kind, gains))
SPACES = {
    "fvfc-cp": (GAIN_NAMES, GAIN_LOW, GAIN_HIGH, DEFAULT_K_HAT, {"default_k_hat": ("fvfc", DEFAULT_K_HAT)}),
    "fbcc": (FBCC_GAIN_NAMES, FBCC_LOW, FBCC_HIGH, FBCC_PRIOR,
             {"prior": ("fbcc", FBCC_PRIOR), "old_fbcc": ("fvfc", DEFAULT_FBCC)}),
}


def sample_random(n: int, lo: np.ndarray, hi: np.ndarray, prior: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The prior, then half uniform over [lo, hi], half within ±30 % of the half-range around the prior."""
    m = n - 1
    wide = rng.uniform(lo, hi, size=(m // 2, len(lo)))
    near = np.clip(prior + rng.uniform(-1, 1, size=(m - m // 2, len(lo))) * 0.3 * (hi - lo) / 2, lo, hi)
    return np.concatenate([prior[None], wide, near])[:n]


def sample_local(n: int, centres: np.ndarray, radius: float, lo: np.ndarray, hi: np.ndarray,
                 rng: np.random.Generator) -> np.ndarray:
    """``n`` sets uniform within ±radius·half-range around the centres (round-robin), clipped to the box."""
    c = centres[np.arange(n) % len(centres)]
    return np.clip(c + rng.uniform(-1, 1, size=c.shape) * radius * (hi - lo) / 2, lo, hi)


def make_controller(kind: str, gains: torch.Tensor):
    """``fvfc``: FVFC constant mode (k̂ per env); ``fbcc``: the FBCC law (gains per env)."""
    return FVFCController(mode="constant", k_hat=gains) if kind == "fvfc" else FBCCController(gains)


def evaluate_sets(kind: str, sets: np.ndarray, tasks, trials: int, seed: int, variation, vision: str,
                  max_envs: int, config=None) -> np.ndarray:
    """Success rate ``[n_sets, n_tasks]`` of each constant gain set, trial k of task j from
    ``episode_seed(seed, j, k)`` for every set."""
    sets_t = torch.as_tensor(np.asarray(sets), dtype=torch.float32)
    jobs = [(s, j, k) for s in range(len(sets_t)) for j in range(len(tasks)) for k in range(trials)]
    wins = np.zeros((len(sets_t), len(tasks)))
    for start in range(0, len(jobs), max_envs):
        chunk = jobs[start:start + max_envs]
        ctrl = make_controller(kind, sets_t[[s for s, _, _ in chunk]])
        env = make_agent_env(tasks, len(chunk), controller=ctrl, vision=vision, variation=variation,
                             slot_tasks=[j for _, j, _ in chunk], seed=seed, config=config)
        recs = run_episodes(env, zero_policy(1), [episode_seed(seed, j, k) for _, j, k in chunk],
                            [j for _, j, _ in chunk], tasks, [k for _, _, k in chunk])
        for (s, j, _), r in zip(chunk, recs):
            wins[s, j] += r.success
    return wins / trials


def score(success: np.ndarray) -> np.ndarray:
    return success.min(-1) + 1e-3 * success.mean(-1)


def row(names, tasks, gains, success) -> dict:
    return {"gains": dict(zip(names, map(float, gains))),
            "per_task": dict(zip([t.name for t in tasks], map(float, success))),
            "worst_task_success": float(success.min()), "mean_success": float(success.mean())}


def _seed(result: dict) -> int:
    """The search's ``--seed``: the result's ``seed`` key, else read from its provenance command (results
    written before the key), else the flag's default."""
    if "seed" in result:
        return int(result["seed"])
    argv = shlex.split((result.get("provenance") or {}).get("command") or "")
    return int(argv[argv.index("--seed") + 1]) if "--seed" in argv else SEED_DEFAULT


def gains_yaml(result: dict, result_path: str | Path, cell: str = DEFAULT_CELL) -> str:
    """The text of cell ``cell``'s gains file (``configs/gains/[<cell>/]<method>.yaml``) for a search result (the
    JSON this script writes): the chosen set (``best.gains``), the budget, the search's variation / vision / seed,
    the chosen set's final per-subtask success and the result file it came from (``result_path``, relative to
    the repo); another cell than the default is named in the file."""
    method, best = result["method"], result["best"]
    path = Path(result_path)
    if path.is_absolute() and path.is_relative_to(ROOT):
        path = path.relative_to(ROOT)
    doc = {"method": method, **({} if cell == DEFAULT_CELL else {"cell": cell}), "gains": best["gains"],
           "search": {**result["budget"], "variation": result["variation"], "vision": result["vision"],
                      "seed": _seed(result), "final_per_task": best["per_task"], "result": path.as_posix()}}
    flag = "" if cell == DEFAULT_CELL else f" --cell {cell}"
    head = (f"# {method} gains tuned by benchmarks/tools/gain_search.py (loaded by fitrl.transforms.methods.tuned_gains).\n"
            f"# Re-tune: python -m benchmarks.tools.gain_search --method {method}{flag} --write-gains (see its docstring).\n")
    return head + yaml.safe_dump(doc, sort_keys=False)


def write_gains_file(result: dict, result_path: str | Path, path: Path | None = None,
                     cell: str = DEFAULT_CELL) -> Path:
    """Write :func:`gains_yaml` to ``path`` (default: cell ``cell``'s gains file of the method); returns it."""
    path = gains_file(result["method"], cell) if path is None else Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, gains_yaml(result, result_path, cell))
    return path


def check_result_cell(result: dict, result_path: str | Path, cell: str) -> str | None:
    """Why ``result`` is not a search of cell ``cell`` (None: it is): its ``cell`` key names the cell, or its file
    name carries the cell's suffix (results renamed when their cell was renamed, e.g. ``_v1``); its recorded
    ``impratio``, where it has one, is the cell's (a search run with ``--impratio`` is a probe, not the cell's)."""
    stem, suffix = Path(result_path).stem, cell_suffix(cell)
    other = [c for c in CELL_NAMES if c != cell and cell_suffix(c) and stem.endswith(cell_suffix(c))]
    if other:
        return f"its file name {Path(result_path).name} names cell {other[0]!r}, not {cell!r}"
    if result.get("cell", DEFAULT_CELL) != cell and not (suffix and stem.endswith(suffix)):
        return f"it is a search of cell {result.get('cell')!r}, not {cell!r}"
    want = cell_values(cell)["impratio"]
    if "impratio" in result and abs(float(result["impratio"]) - want) > 1e-9:
        return f"it ran at impratio={result['impratio']:g}, not cell {cell!r}'s {want:g}"
    return None


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--method", default="fvfc-cp", choices=sorted(SPACES))
    p.add_argument("--sets", type=int, default=96, help="evaluated sets in stages 1-2 (the budget)")
    p.add_argument("--local-sets", type=int, default=None, help="of --sets, drawn in stage 2 (default: a third)")
    p.add_argument("--local-radius", type=float, default=0.1)
    p.add_argument("--trials", type=int, default=8, help="episodes per set and subtask in stages 1-2")
    p.add_argument("--refine", type=int, default=6)
    p.add_argument("--refine-trials", type=int, default=50)
    p.add_argument("--holdout-trials", type=int, default=0)
    p.add_argument("--holdout-seed", type=int, default=12345)
    p.add_argument("--variation", default="realistic")
    p.add_argument("--cell", default="realistic", choices=list(CELL_NAMES),
                   help="the simulated cell (fitrl.envs.cells); another cell than realistic adds its suffix "
                   "(realistic-v1: _v1)")
    p.add_argument("--seed", type=int, default=SEED_DEFAULT)
    p.add_argument("--vision", default="analytic", choices=["analytic", "ground_truth"])
    p.add_argument("--max-envs", type=int, default=192)
    p.add_argument("--impratio", type=float, default=None,
                   help="ContactConfig.impratio over the cell's (benchmarks/studies/friction_hardness.py; "
                        "the result gets an _impratio<X> suffix)")
    p.add_argument("--write-gains", action="store_true", help="write --cell's gains file of the method "
                   "(configs/gains/[<cell>/]<method>.yaml; FVFC-CP: another cell than realistic only)")
    p.add_argument("--gains-from", default=None, metavar="RESULT_JSON",
                   help="no search: write --cell's gains file from a saved search result of that cell and exit")
    p.add_argument("--result", default=None, help="where the JSON goes (default benchmarks/results/"
                   "gain_search_<method>_<variation>[_ground_truth].json; '-': print only)")
    args = p.parse_args(argv)
    if args.gains_from is not None:
        src = Path(args.gains_from)
        try:
            result = read_json_object(src, "a result JSON written by python -m benchmarks.tools.gain_search")
        except (OSError, ValueError) as e:
            p.error(f"--gains-from={src}: {e}")
        if result.get("method") not in ("fvfc-cp", "fbcc") or "best" not in result or "budget" not in result:
            p.error(f"--gains-from={src}: expected a search result of method fvfc-cp or fbcc (keys method, best, budget)")
        if result["method"] == "fvfc-cp" and args.cell == DEFAULT_CELL:
            p.error(f"--gains-from={src}: FVFC-CP's k̂ in cell {DEFAULT_CELL!r} is DEFAULT_K_HAT in "
                    "fitrl.transforms.controller (the MTRL prior); name another --cell")
        why = check_result_cell(result, src, args.cell)
        if why:
            p.error(f"--gains-from={src}: {why}")
        print(write_gains_file(result, src, cell=args.cell))
        return
    n_local = args.sets // 3 if args.local_sets is None else args.local_sets
    for name, v, lo in (("sets", args.sets, 2), ("trials", args.trials, 1), ("refine", args.refine, 1),
                        ("refine-trials", args.refine_trials, 1), ("max-envs", args.max_envs, 1)):
        if v < lo:
            p.error(f"--{name}={v}: expected >= {lo}")
    if not 0 <= n_local < args.sets:
        p.error(f"--local-sets={n_local}: expected 0 <= local-sets < --sets={args.sets}")
    sim = cell_sim_config(args.cell)
    if args.impratio is not None:
        lo_r, hi_r = IMPRATIO_RANGE
        if not lo_r <= args.impratio <= hi_r:
            p.error(f"--impratio={args.impratio}: expected in [{lo_r:g}, {hi_r:g}]")
        if args.write_gains:
            p.error("--write-gains: configs/gains/ hold the cell's own gains; drop --impratio")
        sim = replace(sim, contact=replace(sim.contact, impratio=args.impratio))
    if args.write_gains and args.method == "fvfc-cp" and args.cell == DEFAULT_CELL:
        p.error(f"--write-gains: FVFC-CP's k̂ in cell {DEFAULT_CELL!r} is DEFAULT_K_HAT in fitrl.transforms.controller "
                "(the MTRL prior); name another --cell")
    torch.set_num_threads(1)
    t0 = time.time()
    names, lo_t, hi_t, prior_t, refs = SPACES[args.method]
    kind = "fvfc" if args.method == "fvfc-cp" else "fbcc"
    lo, hi, prior = lo_t.numpy().astype(np.float64), hi_t.numpy().astype(np.float64), prior_t.numpy().astype(np.float64)
    tasks = decompose_fit_range(FitRange())
    var = cell_variation(args.cell, args.variation)
    rng = np.random.default_rng(args.seed)
    ev = lambda k, s, trials, seed: evaluate_sets(k, s, tasks, trials, seed, var, args.vision, args.max_envs, sim)  # noqa: E731

    sets = sample_random(args.sets - n_local, lo, hi, prior, rng)
    coarse = ev(kind, sets, args.trials, args.seed)
    if n_local:
        centres = sets[np.argsort(-score(coarse))[: args.refine]]
        local = sample_local(n_local, centres, args.local_radius, lo, hi, rng)
        sets = np.concatenate([sets, local])
        coarse = np.concatenate([coarse, ev(kind, local, args.trials, args.seed)])
    order = np.argsort(-score(coarse))[: args.refine]
    fine = ev(kind, sets[order], args.refine_trials, args.seed + 1000)
    best = int(np.argmax(score(fine)))
    ref_rows = {n: row(GAIN_NAMES if k == "fvfc" else FBCC_GAIN_NAMES, tasks, g.numpy(),
                       ev(k, g.numpy()[None], args.refine_trials, args.seed + 1000)[0]) for n, (k, g) in refs.items()}
    best_row = row(names, tasks, sets[order[best]], fine[best])
    holdout = None
    if args.holdout_trials > 0:
        hs = args.holdout_seed
        holdout = {"seed": hs, "trials": args.holdout_trials,
                   "best": row(names, tasks, sets[order[best]], ev(kind, sets[order[best]][None], args.holdout_trials, hs)[0])}
        for n, (k, g) in refs.items():
            holdout[n] = row(GAIN_NAMES if k == "fvfc" else FBCC_GAIN_NAMES, tasks, g.numpy(),
                             ev(k, g.numpy()[None], args.holdout_trials, hs)[0])
    n_tasks = len(tasks)
    budget = {"evaluated_sets": int(len(sets)), "random_sets": int(args.sets - n_local), "local_sets": int(n_local),
              "trials_per_set": args.trials, "final_sets": int(len(order)), "final_trials": args.refine_trials,
              "holdout_trials": args.holdout_trials,
              "episodes": int(n_tasks * (len(sets) * args.trials + (len(order) + len(refs)) * args.refine_trials
                                         + (1 + len(refs)) * args.holdout_trials * (args.holdout_trials > 0)))}
    out = {
        "method": args.method, "variation": args.variation, "cell": args.cell, "vision": args.vision, "seed": args.seed,
        "impratio": sim.contact.impratio,
        "gain_names": list(names),
        "budget": budget, "sets": int(len(sets)), "trials": args.trials, "refine_trials": args.refine_trials,
        "best": best_row, "top": [row(names, tasks, sets[i], fine[r]) for r, i in enumerate(order)],
        "references": ref_rows, "holdout": holdout,
        "best_per_task_success": dict(zip([t.name for t in tasks], map(float, coarse.max(0)))),
    }
    if args.method == "fvfc-cp":
        out["default_k_hat"] = ref_rows["default_k_hat"]
    result = Path(args.result) if args.result and args.result != "-" else RESULTS / (
        f"gain_search_{args.method}_{args.variation}{'' if args.vision == 'analytic' else '_' + args.vision}"
        f"{cell_suffix(args.cell)}"
        f"{'' if args.impratio is None else f'_impratio{args.impratio:g}'}.json")
    if args.write_gains:
        out["gains_file"] = str(write_gains_file(out, result, cell=args.cell))
    out["seconds"] = round(time.time() - t0, 1)
    write_and_print("-" if args.result == "-" else result, out, indent=2)


if __name__ == "__main__":
    main()
