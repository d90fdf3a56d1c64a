"""The F/T noise floor under the force metrics, before and after the sensor recalibration (issue 14, item 5).

1. Noise floor: a peg held still in free air (zero flange increment from the start pose, 0.2 mm above
   the mouth, realistic variation), ``--episodes`` episodes over the four subtasks, for each length in
   ``--still-steps``: mean over episodes of the per-episode max |F_x|, |F_y|, |F_z| (N), |M_x|, |M_y|,
   |M_z| (Nm), filtered (the controller's signal: mean-filtered wrench at O_P, ``max_*``) and raw
   (unfiltered readings at O_P, ``raw_max_*``); plus the worst episode.
2. The constant baseline FVFC-CP on T2 and T4 (``--trials`` each, as ``fitrl evaluate --method fvfc-cp
   --tasks T2,T4 --trials 25 --json``), filtered vs raw maxima, beside the paper's Tables 4–5.

Both under ``legacy`` (the F/T model before: σ 0.05 N / 2.5e-3 Nm, tare ±0.1 N / ±5e-3 Nm, drift
±0.1 N/s / ±5e-3 Nm/s, ``fitrl.envs.variation.LEGACY_FT``) and ``calibrated`` (``FT_SENSOR``, ATI Gamma
SI-65-5, the default). Prints JSON and writes it with its provenance to
``benchmarks/results/force_floor.json`` (``--result PATH``; ``-``: no file).

Usage: python -m benchmarks.studies.force_floor
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict

import numpy as np
import torch
from torchrl.envs import TransformedEnv

from fitrl.episodes.rollout import episode_seed, run_episodes
from fitrl.common.provenance import write_and_print
from fitrl.envs import FitRange, PegInHoleEnv, VariationConfig, decompose_fit_range
from fitrl.envs.variation import FT_SENSOR, LEGACY_FT
from fitrl.evaluation.evaluate import evaluate_method, select_tasks
from fitrl.report import paper_numbers as P
from fitrl.transforms.force import InsertionPointForce
from benchmarks import RESULTS

RESULT = RESULTS / "force_floor.json"
AXES = ("x", "y", "z")


def _axes(v) -> dict:
    return {a: (None if x is None else float(x)) for a, x in zip(AXES, v)}


def still_floor(variation: VariationConfig, episodes: int, steps: int, seed: int) -> dict:
    """Mean (and worst) per-episode max of a still peg in free air, filtered and raw, at O_P."""
    tasks = decompose_fit_range(FitRange())
    slots = [k % len(tasks) for k in range(episodes)]
    base = PegInHoleEnv(tasks, num_envs=episodes, variation=variation, slot_tasks=slots, seed=seed)
    env = TransformedEnv(base, InsertionPointForce.from_env(base))
    zero = torch.zeros(episodes, 6)
    recs = run_episodes(env, lambda td: td.set("action", zero), [episode_seed(seed, j, k) for k, j in enumerate(slots)],
                        slots, tasks, list(range(episodes)), keep_traces=True, max_steps=steps)
    depth_max = max(float(np.nanmax(r.trace["depth"])) for r in recs)
    out = {"episodes": episodes, "steps": steps, "max_depth_mm": depth_max * 1e3}
    for label, fk, mk in (("filtered", "max_force", "max_moment"), ("raw", "raw_max_force", "raw_max_moment")):
        f = np.array([getattr(r, fk) for r in recs])
        m = np.array([getattr(r, mk) for r in recs])
        out[label] = {"mean_max_force_n": _axes(f.mean(0)), "mean_max_moment_nm": _axes(m.mean(0)),
                      "worst_max_force_n": _axes(f.max(0)), "worst_max_moment_nm": _axes(m.max(0))}
    return out


def fvfc_cp(variation: VariationConfig, trials: int, seed: int) -> list[dict]:
    tasks = select_tasks(["T2", "T4"], decompose_fit_range(FitRange()))
    cells, _ = evaluate_method("fvfc-cp", tasks, trials, seed, variation)
    rows = []
    for c in cells:
        paper = (P.TABLE4_T2 if c.task == "T2" else P.TABLE5_T4)["fvfc-cp"]
        rows.append({"task": c.task, "trials": c.trials, "success_rate": c.success_rate, "mean_steps": c.mean_steps,
                     "filtered": {"max_force_n": _axes(c.max_force_n), "max_moment_nm": _axes(c.max_moment_nm)},
                     "raw": {"max_force_n": _axes(c.raw_max_force_n), "max_moment_nm": _axes(c.raw_max_moment_nm)},
                     "paper": {"max_force_n": _axes(paper[:3]), "max_moment_nm": _axes(paper[3:6]),
                               "mean_steps": paper[6]}})
    return rows


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--still-steps", default="50,150", help="episode lengths for the still peg (control steps)")
    p.add_argument("--trials", type=int, default=25)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--result", default=str(RESULT),
                   help="where the JSON goes (default benchmarks/results/force_floor.json; '-': print only)")
    args = p.parse_args()
    torch.set_num_threads(1)
    t0 = time.time()
    steps = [int(s) for s in args.still_steps.split(",") if s.strip()]
    models = {"legacy": VariationConfig.realistic(**LEGACY_FT), "calibrated": VariationConfig.realistic()}
    out: dict = {
        "sensor": {"name": FT_SENSOR.name, "resolution": list(FT_SENSOR.resolution), "source": FT_SENSOR.source,
                   "noise_sigma_per_step": FT_SENSOR.noise_per_step, "tare_residual_steps": FT_SENSOR.bias_steps,
                   "drift_steps_per_s": FT_SENSOR.drift_steps_per_s},
        "ft_models": {k: {f: v for f, v in asdict(c).items() if f.startswith("ft_")} for k, c in models.items()},
        "paper_smallest_peaks": {"force_n": 0.18, "moment_nm": 0.002},
        "still_peg": {k: [still_floor(c, args.episodes, s, args.seed) for s in steps] for k, c in models.items()},
        "fvfc_cp": {k: fvfc_cp(c, args.trials, args.seed) for k, c in models.items()},
        "command_equivalent": f"fitrl evaluate --method fvfc-cp --tasks T2,T4 --trials {args.trials} --seed {args.seed} "
                              "--json (the 'calibrated' rows)",
    }
    out["seconds"] = round(time.time() - t0, 1)
    write_and_print(args.result, out, indent=2)


if __name__ == "__main__":
    main()
