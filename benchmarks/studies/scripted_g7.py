"""Is G7 (hole without chamfer) physically solvable? A privileged scripted controller says how.

The controller knows the true peg-bottom pose (the env's ``("privileged", "peg_pose")``, i.e. perfect
vision and no calibration error) and pushes softly, the way a careful operator would:

1. above the hole: lateral and angular correction to the true pose (gain ``gain`` per step, so a
   1-step latency stays stable), descending freely to ``hover`` above the mouth and below it only
   once aligned (|e_xy| < ``align_tol``, all angles < ``tilt_tol``);
2. inside (depth > ``inside``): no more lateral/angular commands (the walls guide the peg; an
   integrating lateral command would wind up against them), constant descent of ``descent`` per
   step (Δz_ref = 50 µm, docs/method.md §3.4), and a soft force cap: the mean-filtered measured F'_z
   (Eq. 4, :class:`fitrl.transforms.force.InsertionPointForce`) over ``force_cap`` at the rim (above ``rim``) backs the flange
   off by ``backoff`` instead of pressing on.

Every episode runs under the realistic per-episode variation (``VariationConfig.realistic()``:
friction, cup stiffness, grasp offset, F/T noise/bias/drift, robot error, latency, form error) and
the paper's failure limits (|F'_S| ≤ (2, 2, 5 N, 0.2 Nm), vision limits, T_max). Reported per group:
success rate, failures by cause, the mean interference force (raw F'_z at 1.5–4 mm depth) and, over
the successful episodes, the mean and largest max |F_z| and the mean max lateral force ‖(F_x, F_y)‖
of the mean-filtered wrench at O_P (the paper's Tables 4–5 signal), and the raw max |F_z|.

Also written: the same G7 episodes with mathematically sharp edges (``g7_sharp_edges``) and the
no-chamfer straight descents at 0 / 0.02 / 0.05 mm offset with and without edge breaks
(``no_chamfer_descents``, rows of ``fitrl physics --json``).

    python -m benchmarks.studies.scripted_g7                    # G1–G8, 50 episodes each
    python -m benchmarks.studies.scripted_g7 --groups G7 --trials 8 --result -
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Callable, Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv

from fitrl.episodes.rollout import evaluate_tasks
from fitrl.common.provenance import write_and_print
from fitrl.envs.config import GeometryConfig, SimConfig
from fitrl.envs.peg_env import PegInHoleEnv
from fitrl.envs.tasks import Task, batch_groups
from fitrl.envs.variation import VariationConfig
from fitrl.evaluation.physics_check import descent_config, run_physics_check
from fitrl.transforms.force import InsertionPointForce
from benchmarks import RESULTS

RESULT = RESULTS / "scripted_g7.json"
GROUPS = ("G1", "G2", "G3", "G4", "G5", "G6", "G7", "G8")


def privileged_push(gain: float = 0.5, descent: float = 50e-6, hover: float = 30e-6, align_tol: float = 10e-6,
                    tilt_tol_deg: float = 0.03, inside: float = 0.15e-3, force_cap: float = 4.0,
                    backoff: float = 10e-6, rim: float = 0.02e-3) -> Callable[[TensorDictBase], TensorDictBase]:
    """The scripted policy: a flange increment [Δx, Δy, Δz, Δα, Δβ, Δγ] from the true peg pose (SI units)."""
    if not 0 < gain < 1:
        raise ValueError(f"gain={gain}: expected (0, 1) (a 1-step latency makes gain >= 1 unstable)")
    tilt_tol = np.radians(tilt_tol_deg)

    def policy(td: TensorDictBase) -> TensorDictBase:
        pose = td.get(("privileged", "peg_pose")).double()  # bottom centre rel. to the mouth, z > 0 above
        fz = td.get(("force", "wrench_s"))[..., 2].double()  # mean-filtered F'_z (Eq. 4); > 0: pushed up
        n = pose.shape[0]
        outside = -pose[:, 2] < inside
        a = torch.zeros(n, 6, dtype=torch.float64)
        a[:, 0:2] = torch.where(outside[:, None], -gain * pose[:, 0:2], 0.0)
        a[:, 3:6] = torch.where(outside[:, None], -gain * pose[:, 3:6], 0.0)
        aligned = (pose[:, 0:2].norm(dim=1) < align_tol) & (pose[:, 3:6].abs().amax(dim=1) < tilt_tol)
        # above the mouth and not aligned: go no lower than `hover`
        to_hover = -(pose[:, 2] - hover).clamp(min=0.0)
        dz = torch.where(outside & ~aligned, torch.maximum(to_hover, torch.tensor(-descent, dtype=torch.float64)),
                         torch.tensor(-descent, dtype=torch.float64))
        # the cap guards the rim landing only: inside the hole F'_z is the fit's interference force, which
        # the failure rule exempts (fitrl.envs.limits) and which pressing harder does not raise
        at_rim = -pose[:, 2] < rim  # the top face's depth: the failure rule's rim (fitrl.envs.limits)
        dz = torch.where(at_rim & (fz > force_cap), torch.tensor(backoff, dtype=torch.float64), dz)
        a[:, 2] = dz
        td.set("action", a.float())
        return td

    return policy


def run(groups: Sequence[str] = GROUPS, trials: int = 50, seed: int = 0, variation: VariationConfig | None = None,
        config: SimConfig | None = None, **policy_kw) -> dict:
    """Scripted episodes on the batch groups; one summary row per group."""
    tasks_all = {t.name: t for t in batch_groups()}
    unknown = [g for g in groups if g not in tasks_all]
    if unknown:
        raise ValueError(f"groups={unknown}: expected names among {', '.join(GROUPS)}")
    if trials < 1:
        raise ValueError(f"trials={trials}: expected an integer >= 1")
    tasks: list[Task] = [tasks_all[g] for g in groups]
    variation = VariationConfig.realistic() if variation is None else variation
    config = config or SimConfig()

    def make_env(ts, n, slot_tasks):
        base = PegInHoleEnv(ts, num_envs=n, config=config, slot_tasks=slot_tasks, variation=variation, seed=seed)
        return TransformedEnv(base, InsertionPointForce.from_env(base))  # the filtered force the metrics read

    policy = privileged_push(**policy_kw)
    t0 = time.perf_counter()
    cells, recs = evaluate_tasks(make_env, lambda env: policy, "scripted-privileged", tasks, trials, seed,
                                 groups=list(groups))
    rows = []
    for task, cell in zip(tasks, cells):
        ok = [r for r in recs if r.task == task.name and r.success]
        fz = [r.max_force[2] for r in ok]  # mean-filtered F_P (the paper's tables)
        lat = [float(np.hypot(r.max_force[0], r.max_force[1])) for r in ok]
        raw_fz = [r.raw_max_force[2] for r in ok if getattr(r, "raw_max_force", None) is not None]
        rows.append({
            "group": task.name, "fit_mm": task.fit * 1e3, "geometry": dict(task.geometry), "trials": cell.trials,
            "success_rate": cell.success_rate, "failures": cell.extra["failures"],
            "interference_force_n": cell.interference_force_n, "mean_steps": cell.mean_steps,
            "mean_max_fz_n": float(np.mean(fz)) if fz else None, "max_max_fz_n": float(np.max(fz)) if fz else None,
            "mean_max_lateral_n": float(np.mean(lat)) if lat else None,
            "max_max_lateral_n": float(np.max(lat)) if lat else None,
            "raw_mean_max_fz_n": float(np.mean(raw_fz)) if raw_fz else None,
            "raw_max_max_fz_n": float(np.max(raw_fz)) if raw_fz else None,
        })
    g = config.geometry
    return {
        "controller": {"kind": "privileged true-pose soft push", **policy_kw_defaults(policy_kw)},
        "variation": "realistic", "seed": seed, "trials_per_group": trials,
        "geometry": {"chamfer_mm": g.chamfer * 1e3, "peg_edge_break_mm": g.peg_edge_break * 1e3,
                     "hole_edge_break_mm": g.hole_edge_break * 1e3},
        "groups": rows, "wall_s": time.perf_counter() - t0,
    }


#: The old model: mathematically sharp peg and hole edges (no edge break anywhere).
SHARP = SimConfig(geometry=GeometryConfig(peg_edge_break=0.0, hole_edge_break=0.0))


def no_chamfer_descents(fits_mm: Sequence[float] = (0.02, -0.01, -0.02, -0.03),
                        offsets_mm: Sequence[float] = (0.0, 0.02, 0.05)) -> dict:
    """``fitrl physics --chamfer-mm 0`` straight descents, with the default edge breaks and with none."""
    out = {}
    for label, edge in (("edge_break", None), ("sharp", 0.0)):
        cfg = descent_config(chamfer_mm=0.0, edge_break_mm=edge)
        out[label] = [c for off in offsets_mm for c in run_physics_check(list(fits_mm), off, config=cfg)["cases"]]
    return out


def policy_kw_defaults(overrides: dict) -> dict:
    """The controller's parameters as run (defaults of :func:`privileged_push` updated by ``overrides``)."""
    import inspect

    params = {k: v.default for k, v in inspect.signature(privileged_push).parameters.items()}
    params.update(overrides)
    return params


def format_rows(rows: Sequence[dict]) -> str:
    head = (f"{'group':<6}{'fit mm':>9}{'success':>9}{'F_int N':>9}{'max Fz':>8}{'(max)':>7}{'max Flat':>9}"
            f"{'steps':>7}  failures")
    out = [head, "-" * len(head)]
    f = lambda v, w, p: f"{'-':>{w}}" if v is None else f"{v:>{w}.{p}f}"  # noqa: E731
    for r in rows:
        fails = ", ".join(f"{k} {v}" for k, v in r["failures"].items() if v)
        out.append(f"{r['group']:<6}{r['fit_mm']:>9.4f}{r['success_rate']:>9.2f}{f(r['interference_force_n'], 9, 3)}"
                   f"{f(r['mean_max_fz_n'], 8, 3)}{f(r['max_max_fz_n'], 7, 2)}{f(r['mean_max_lateral_n'], 9, 3)}"
                   f"{f(r['mean_steps'], 7, 1)}  {fails}")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--groups", default=",".join(GROUPS), help="comma-separated batch groups (G1..G8)")
    p.add_argument("--trials", type=int, default=50, help="episodes per group")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--result", default=str(RESULT), help="output JSON ('-': print only)")
    p.add_argument("--no-contrast", action="store_true",
                   help="skip the sharp-edge G7 run and the no-chamfer straight descents")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    out = run([g.strip() for g in args.groups.split(",") if g.strip()], args.trials, args.seed)
    print(format_rows(out["groups"]), file=sys.stderr)
    if not args.no_contrast:
        out["g7_sharp_edges"] = run(["G7"], args.trials, args.seed, config=SHARP)["groups"][0]
        out["no_chamfer_descents"] = no_chamfer_descents()
        print("G7, sharp edges:\n" + format_rows([out["g7_sharp_edges"]]), file=sys.stderr)
    write_and_print(args.result, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
