"""Calibrate the simulated cell on the paper's constant controller: FVFC-CP with k̂ against its printed rows.

The paper's FVFC-CP (§3.2, constant gains, no learning) is the instrument: its Table 3 success and reward
per subtask and its Tables 4–5 maxima (F_x, F_y, F_z, M_x, M_y, M_z) and control steps on T2 and T4 are the
calibration targets (24 numbers), with §4.4's two interference forces. The free parameters are
:data:`fitrl.envs.cells.CELL_PARAMETERS`, each inside its sourced bounds; k̂ (``DEFAULT_K_HAT``), Table 2's reward coefficients, failure thresholds and
pose ranges are held. Every other row of Tables 3–6 is a prediction, not a target.

Fit (common random numbers: every candidate runs the same episode seeds):

1. the pre-calibration cell (``realistic-v0``), the ``--start`` points and ``--design`` Latin-hypercube points
   over the normalised bounds;
2. a pattern search from the best of them: each parameter in turn moved by ± the step (``--radius`` at
   first, halved after a sweep that improves nothing), the first improvement kept, ``--rounds`` sweeps;
3. the best point and ``realistic-v0`` re-run with ``--final-trials`` on a fresh seed (``--seed + 1000``):
   the reported fit;
4. sensitivity: each parameter moved ± ``--step`` of its bound range from the best, on the fit's seeds:
   the objective and the numbers that move most.

Objective: the mean square of the residuals, each scaled by the issue's tolerance — success (points)/8,
steps/5, ln(x_fit / x_paper)/ln(1.35) for each force and moment maximum, reward/3. Moments are read at the
sensor origin (``sensor_max_moment_nm``: the paper's |M|/|F| ratios, 48–60 mm for every method, are a
lever to the sensor, not to the contact); forces are the same at O_S and O_P.

Writes ``benchmarks/results/calibrate_cell.json`` (the design, the best values, the fit table paper vs
fitrl with each residual, the sensitivity table) with provenance, and with ``--write-cell`` the values
to ``configs/cells/realistic.yaml``.

Usage:
    python -m benchmarks.tools.calibrate_cell --write-cell
    python -m benchmarks.tools.calibrate_cell --cell-from benchmarks/results/calibrate_cell.json
    python -m benchmarks.tools.calibrate_cell --design 6 --rounds 1 --trials 6 --final-trials 8 --out -
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
import yaml

from fitrl.common.io import write_text_atomic
from fitrl.common.provenance import write_and_print
from fitrl.envs.cells import CELL_PARAMETERS, PARAMETER_NAMES, cell_file, check_cell_values, sim_config_for, variation_for
from fitrl.envs.tasks import FitRange, decompose_fit_range
from fitrl.evaluation.evaluate import evaluate_method
from fitrl.transforms.controller import DEFAULT_K_HAT
from benchmarks import RESULTS

#: The paper's FVFC-CP rows: Table 3 (reward / success per subtask), Table 4 (T2) and Table 5 (T4).
PAPER_FVFC_CP = {
    "success": {"T1": 0.62, "T2": 0.62, "T3": 0.68, "T4": 0.52},
    "reward": {"T1": 6.9, "T2": 9.6, "T3": 11.7, "T4": 6.2},
    "T2": {"F_x": 0.349, "F_y": 0.231, "F_z": 1.214, "M_x": 0.011, "M_y": 0.020, "M_z": 0.002, "steps": 88.9},
    "T4": {"F_x": 0.315, "F_y": 0.271, "F_z": 0.468, "M_x": 0.013, "M_y": 0.017, "M_z": 0.002, "steps": 81.2},
}
#: §4.4: "the interference forces in T1 and T2 are approximately 3N and 1N" (a property of the parts, not of a
#: method; fitrl's ``interference_force_n``: mean F_z at 1.5–4 mm depth), held to the same ± 35 %
PAPER_INTERFERENCE_N = {"T1": 3.0, "T2": 1.0}
#: the issue's targets: success ± 8 points, steps ± 5, each maximum within ± 35 %; reward (no target) ± 3
TOLERANCE = {"success": 0.08, "steps": 5.0, "ratio": 1.35, "reward": 3.0}
AXES = ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")


def measure(values: dict, trials: int, seed: int, max_envs: int = 200,
            variation_extra: dict | None = None, contact_extra: dict | None = None,
            method: str = "fvfc-cp", k_hat: torch.Tensor | None = None) -> dict:
    """FVFC-CP (k̂) on T1–T4 in the cell ``values``: the target numbers (moments at O_S) and failure counts.

    ``variation_extra``: :class:`~fitrl.envs.variation.VariationConfig` fields set over the cell's (a factor the
    cell does not fit, e.g. ``{"camera_dropout": 0.5}``; ``benchmarks/studies/failure_probe.py``);
    ``contact_extra``: :class:`~fitrl.envs.config.ContactConfig` fields (e.g. ``{"impratio": 10.0}``;
    ``benchmarks/studies/friction_hardness.py``); ``method``: another constant controller (``fbcc``) measured
    the same way; ``k_hat``: FVFC-CP's gains (default ``DEFAULT_K_HAT``)."""
    tasks = decompose_fit_range(FitRange())
    variation = replace(variation_for(values), **dict(variation_extra or {}))
    config = sim_config_for(values)
    if contact_extra:
        config = replace(config, contact=replace(config.contact, **contact_extra))
    cells, _ = evaluate_method(method, tasks, trials, seed, variation, config=config, max_envs=max_envs, k_hat=k_hat)
    rows = {c.task: c.row() for c in cells}
    out = {"success": {t: r["success_rate"] for t, r in rows.items()},
           "reward": {t: r["mean_reward"] for t, r in rows.items()},
           "failures": {t: r["failures"] for t, r in rows.items()},
           "failure_causes": {t: r.get("failure_causes") for t, r in rows.items()},
           "interference_n": {t: rows[t]["interference_force_n"] for t in PAPER_INTERFERENCE_N}}
    for t in ("T2", "T4"):
        r = rows[t]
        f, m = r["max_force_n"], r["sensor_max_moment_nm"]
        out[t] = {**dict(zip(AXES[:3], f)), **dict(zip(AXES[3:], m)), "steps": r["mean_steps"]}
    return out


def residuals(m: dict) -> dict[str, float]:
    """Each target's scaled residual (module doc); a maximum with no successful episode counts 3 tolerances."""
    res = {}
    for t in ("T1", "T2", "T3", "T4"):
        res[f"success/{t}"] = (m["success"][t] - PAPER_FVFC_CP["success"][t]) / TOLERANCE["success"]
        res[f"reward/{t}"] = (m["reward"][t] - PAPER_FVFC_CP["reward"][t]) / TOLERANCE["reward"]
    for t, target in PAPER_INTERFERENCE_N.items():
        v = m["interference_n"][t]
        res[f"interference/{t}"] = 3.0 if v is None else math.log(max(v, 1e-9) / target) / math.log(TOLERANCE["ratio"])
    for t in ("T2", "T4"):
        for k, target in PAPER_FVFC_CP[t].items():
            v = m[t][k]
            if v is None:
                res[f"{t}/{k}"] = 3.0
            elif k == "steps":
                res[f"{t}/{k}"] = (v - target) / TOLERANCE["steps"]
            else:
                res[f"{t}/{k}"] = math.log(max(v, 1e-9) / target) / math.log(TOLERANCE["ratio"])
    return res


def objective(m: dict) -> float:
    r = np.array(list(residuals(m).values()))
    return float(np.mean(r ** 2))


def to_values(u: np.ndarray) -> dict[str, float]:
    """Normalised point u ∈ [0, 1]^P → parameter values."""
    return {p.name: float(p.lo + np.clip(x, 0, 1) * (p.hi - p.lo)) for p, x in zip(CELL_PARAMETERS, u)}


def to_unit(values: dict) -> np.ndarray:
    return np.array([(values[p.name] - p.lo) / (p.hi - p.lo) for p in CELL_PARAMETERS])


def latin_hypercube(n: int, d: int, rng: np.random.Generator) -> np.ndarray:
    u = (rng.permuted(np.tile(np.arange(n), (d, 1)), axis=1).T + rng.uniform(size=(n, d))) / n
    return u


def fit_table(m: dict) -> list[dict]:
    """Paper vs fitrl per target, with the scaled residual and whether it meets the issue's tolerance."""
    res = residuals(m)
    rows = []
    for t in ("T1", "T2", "T3", "T4"):
        for k in ("success", "reward"):
            rows.append({"number": f"{k}/{t}", "paper": PAPER_FVFC_CP[k][t], "fitrl": m[k][t],
                         "residual": res[f"{k}/{t}"], "within_target": abs(res[f"{k}/{t}"]) <= 1.0})
    for t, target in PAPER_INTERFERENCE_N.items():
        rows.append({"number": f"interference/{t}", "paper": target, "fitrl": m["interference_n"][t],
                     "residual": res[f"interference/{t}"], "within_target": abs(res[f"interference/{t}"]) <= 1.0})
    for t in ("T2", "T4"):
        for k, target in PAPER_FVFC_CP[t].items():
            rows.append({"number": f"{t}/{k}", "paper": target, "fitrl": m[t][k], "residual": res[f"{t}/{k}"],
                         "within_target": abs(res[f"{t}/{k}"]) <= 1.0})
    return rows


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--design", type=int, default=0, help="Latin-hypercube points (stage 1, beside v0 and --start)")
    p.add_argument("--rounds", type=int, default=3, help="pattern-search sweeps over the parameters (stage 2)")
    p.add_argument("--radius", type=float, default=0.125, help="the search's first step, normalised; halved after a "
                   "sweep that improves nothing")
    p.add_argument("--trials", type=int, default=24, help="episodes per subtask and candidate")
    p.add_argument("--final-trials", type=int, default=50, help="episodes per subtask of the reported fit (paper: 50)")
    p.add_argument("--step", type=float, default=0.1, help="sensitivity step, fraction of each bound range")
    p.add_argument("--start", default=None,
                   help="JSON {parameter: value} (or a list of them): starting points evaluated beside v0 (e.g. from "
                   "one-at-a-time probes)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-envs", type=int, default=200)
    p.add_argument("--out", default=str(RESULTS / "calibrate_cell.json"), help="result JSON ('-': print only)")
    p.add_argument("--write-cell", action="store_true", help="write the best values to configs/cells/realistic.yaml")
    p.add_argument("--cell-from", default=None, metavar="RESULT_JSON",
                   help="write configs/cells/realistic.yaml from a saved result, without fitting")
    a = p.parse_args(argv)
    if a.cell_from:
        saved = json.loads(Path(a.cell_from).read_text())
        if "best" not in saved or "values" not in saved.get("best", {}):
            p.error(f"--cell-from {a.cell_from}: not a calibrate_cell result (no best.values)")
        print(write_cell(saved["best"]["values"], saved))
        return saved
    for name, v, lo in (("design", a.design, 0), ("rounds", a.rounds, 0),
                        ("trials", a.trials, 1), ("final-trials", a.final_trials, 1)):
        if v < lo:
            p.error(f"--{name}={v}: expected an integer >= {lo}")
    if not 0 < a.radius <= 1 or not 0 < a.step <= 0.5:
        p.error(f"--radius={a.radius} must be in (0, 1] and --step={a.step} in (0, 0.5]")
    torch.set_num_threads(1)
    t0 = time.time()
    rng = np.random.default_rng(a.seed)
    d = len(CELL_PARAMETERS)
    v0 = {q.name: q.v0 for q in CELL_PARAMETERS}
    points = [to_unit(v0)]
    if a.start:
        try:
            starts = json.loads(a.start)
            starts = [starts] if isinstance(starts, dict) else list(starts)
            points += [to_unit({**v0, **check_cell_values(st)}) for st in starts]
        except (ValueError, TypeError, AttributeError) as e:
            p.error(f"--start={a.start!r}: {e}")
    n_fixed = len(points)
    points += list(latin_hypercube(a.design, d, rng))
    evaluated: list[dict] = []

    def run(u: np.ndarray, stage: str) -> float:
        vals = to_values(u)
        m = measure(vals, a.trials, a.seed, a.max_envs)
        j = objective(m)
        evaluated.append({"stage": stage, "values": vals, "objective": j, "measured": m})
        print(f"[{stage}] J={j:.3f} " + " ".join(f"{k}={v:.4g}" for k, v in vals.items()), flush=True)
        return j

    scores = [run(u, "v0" if i == 0 else "start" if i < n_fixed else "design") for i, u in enumerate(points)]
    best_u, best_j = points[int(np.argmin(scores))], float(min(scores))
    # pattern search: each parameter in turn moved by ± step (normalised); the step halves after a sweep
    # that improves nothing; stops after --rounds sweeps
    step = a.radius
    for r in range(a.rounds):
        improved = False
        for i in range(d):
            for sign in (1, -1):
                u = best_u.copy()
                u[i] = np.clip(u[i] + sign * step, 0, 1)
                if np.isclose(u[i], best_u[i]):
                    continue
                j = run(u, f"sweep{r + 1}")
                if j < best_j:
                    best_u, best_j, improved = u, j, True
                    break
        if not improved:
            step /= 2
    best = to_values(best_u)
    check_cell_values(best)
    final = measure(best, a.final_trials, a.seed + 1000, a.max_envs)
    v0_final = measure(v0, a.final_trials, a.seed + 1000, a.max_envs)
    base_m = next(e["measured"] for e in evaluated if e["values"] == best)
    sens = []
    for i, q in enumerate(CELL_PARAMETERS):
        entry = {"parameter": q.name, "value": best[q.name], "step": a.step * (q.hi - q.lo)}
        for sign, key in ((-1, "minus"), (1, "plus")):
            u = best_u.copy()
            u[i] = np.clip(u[i] + sign * a.step, 0, 1)
            if np.isclose(u[i], best_u[i]):
                entry[key] = None
                continue
            m = measure(to_values(u), a.trials, a.seed, a.max_envs)
            res, res0 = residuals(m), residuals(base_m)
            moved = sorted(res, key=lambda k: -abs(res[k] - res0[k]))[:3]
            entry[key] = {"objective": objective(m), "most_moved": {k: round(res[k] - res0[k], 3) for k in moved}}
        deltas = [e["objective"] - best_j for e in (entry["minus"], entry["plus"]) if e]
        entry["max_objective_change"] = max(np.abs(deltas)) if deltas else None
        sens.append(entry)
    result = {
        "parameters": [{"name": q.name, "lo": q.lo, "hi": q.hi, "v0": q.v0, "unit": q.unit, "source": q.source,
                        "fitted": best[q.name]} for q in CELL_PARAMETERS],
        "targets": PAPER_FVFC_CP, "tolerance": TOLERANCE, "k_hat": "DEFAULT_K_HAT (held)",
        "k_hat_values": [float(f"{g:.7g}") for g in DEFAULT_K_HAT.tolist()],
        "budget": {"start": json.loads(a.start) if a.start else None, "design": a.design, "rounds": a.rounds,
                   "radius": a.radius, "trials": a.trials,
                   "final_trials": a.final_trials, "evaluated": len(evaluated), "seed": a.seed},
        "best": {"values": best, "objective_fit_seeds": best_j, "objective_final": objective(final),
                 "fit": fit_table(final), "failures": final["failures"],
                 "within_target": sum(r["within_target"] for r in fit_table(final)
                                      if not r["number"].startswith("reward"))},
        "v0": {"values": v0, "objective_final": objective(v0_final), "fit": fit_table(v0_final),
               "failures": v0_final["failures"]},
        "sensitivity": sorted(sens, key=lambda e: -(e["max_objective_change"] or 0)),
        "evaluated": [{k: e[k] for k in ("stage", "values", "objective")} for e in evaluated],
        "seconds": round(time.time() - t0, 1),
    }
    if a.write_cell:
        write_cell(best, result)
    write_and_print(None if a.out == "-" else Path(a.out), result)
    return result


def write_cell(values: dict, result: dict) -> Path:
    """``configs/cells/realistic.yaml``: the fitted values and how they were fitted (a parameter the fit did not
    hold, one added after it ran, at its ``v0``)."""
    path = cell_file("realistic")
    v0 = {p.name: p.v0 for p in CELL_PARAMETERS}
    body = {"values": {k: round(float(values.get(k, v0[k])), 6) for k in PARAMETER_NAMES},
            "fit": {"script": "python -m benchmarks.tools.calibrate_cell --write-cell",
                    "result": "benchmarks/results/calibrate_cell.json",
                    "objective_final": round(result["best"]["objective_final"], 4), **result["budget"]}}
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, "# the calibrated cell (fitrl.envs.cells): written by benchmarks/tools/calibrate_cell.py\n"
                      + yaml.safe_dump(body, sort_keys=False))
    return path


if __name__ == "__main__":
    main()
