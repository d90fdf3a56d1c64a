"""Which factor the calibration does not fit could make the paper's constant controller fail? (issue #31)

The cell's first fit (``benchmarks/tools/calibrate_cell.py`` on 16 episodes per candidate) met FVFC-CP's forces,
moments and steps but not its success: k̂ succeeded on 88–100 % of T1–T4 where the paper's FVFC-CP reached
52–68 %, its only failures T1 timeouts. This study moves one factor at a time that the fit holds — vision noise and
dropout, the command latency, the robot's tracking and offset, the grasp's offset and tilt, the peg's form
error, and the fitted hand-eye error in steps to its bound — to a stressed level, and one probe with every
stressed level at once, and reports for FVFC-CP (k̂) on T1–T4 in the current ``realistic`` cell (its values are
recorded) on common episode seeds: success and failure causes per subtask, the T2/T4 maxima of the successful
episodes against the paper's, and the calibration objective. A factor that cuts success towards the paper's
while leaving the maxima of the successful episodes near the paper's is a candidate free parameter for the
calibration (with a sourced bound); one that cuts success only by raising every maximum is not
(docs/simulator.md, "Cell calibration").

The stressed levels are probes, not sourced bounds.

Usage: python -m benchmarks.studies.failure_probe --trials 25
"""

from __future__ import annotations

import argparse
import time

import torch

from fitrl.common.provenance import write_and_print
from fitrl.envs.cells import cell_values
from benchmarks import RESULTS
from benchmarks.tools.calibrate_cell import PAPER_FVFC_CP, measure, objective, residuals

RESULT = RESULTS / "failure_probe.json"

#: probe name -> (cell parameter overrides, VariationConfig overrides, what the level stands for)
PROBES: dict[str, tuple[dict, dict, str]] = {
    "cell": ({}, {}, "the calibrated cell as it is"),
    "camera_noise_3px": ({}, {"camera_noise_px": 3.0}, "pixel noise σ 1 → 3 px (30 µm at 100 px/mm)"),
    "camera_dropout_0.5": ({}, {"camera_dropout": 0.5}, "lost edge detections 20 → 50 % of frames"),
    "latency_always": ({}, {"latency_prob": 1.0}, "one control step of command latency in every episode (p 0.5 → 1)"),
    "robot_tracking_10um": ({}, {"robot_tracking": 10e-6, "robot_tracking_deg": 0.02},
                            "per-step tracking error σ 3 → 10 µm, 0.005 → 0.02°"),
    "robot_offset_0.1mm": ({}, {"robot_offset": 0.1e-3}, "per-episode position offset U± 0.05 → 0.1 mm "
                           "(UR10 CB3 repeatability ± 0.1 mm)"),
    "grasp_offset_0.1mm": ({}, {"grasp_offset": 0.1e-3}, "peg offset in the cup U± 0.03 → 0.1 mm"),
    "grasp_tilt_0.5deg": ({}, {"grasp_tilt_deg": 0.5}, "peg tilt in the cup U± 0.1 → 0.5°"),
    "form_error_5um": ({}, {"form_error": 5e-6}, "peg side form error U± 2 → 5 µm"),
    "hand_eye_0.28mm": ({"hand_eye_mm": 0.28}, {}, "hand-eye error at its sourced bound 0.28 mm (fitted 0.06)"),
}
#: the hand-eye error between the fitted value and its bound: the success / force trade-off inside the model
for _mm in (0.1, 0.14, 0.18, 0.22):
    PROBES[f"hand_eye_{_mm}mm"] = ({"hand_eye_mm": _mm}, {}, f"hand-eye error {_mm} mm (fitted 0.06, bound 0.28)")
#: every stressed VariationConfig level at once (the hand-eye error stays the fitted one)
ALL_STRESSED = {k: v for _, (_, extra, _) in PROBES.items() for k, v in extra.items()}
#: the probes a plain run measures, in order
DEFAULT_PROBES = [*PROBES, "all_stressed"]


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=25, help="episodes per subtask and probe (common seeds)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--probes", default=",".join(DEFAULT_PROBES),
                   help=f"comma-separated, of {', '.join(DEFAULT_PROBES)}")
    p.add_argument("--result", default=str(RESULT), help="result JSON ('-': print only)")
    a = p.parse_args(argv)
    names = [n for n in a.probes.split(",") if n]
    unknown = [n for n in names if n not in DEFAULT_PROBES]
    if unknown or a.trials < 1:
        p.error(f"--probes: unknown {unknown}; allowed {', '.join(DEFAULT_PROBES)}" if unknown
                else f"--trials={a.trials}: expected >= 1")
    torch.set_num_threads(1)
    t0 = time.time()
    base = cell_values("realistic")
    rows = []
    for name in names:
        cell_over, extra, what = (({}, ALL_STRESSED, "every stressed variation level above at once")
                                  if name == "all_stressed" else PROBES[name])
        t1 = time.time()
        m = measure({**base, **cell_over}, a.trials, a.seed, variation_extra=extra)
        res = residuals(m)
        rows.append({"probe": name, "what": what, "cell_overrides": cell_over, "variation_overrides": extra,
                     "success": m["success"], "mean_success": sum(m["success"].values()) / 4,
                     "failure_causes": m["failure_causes"], "failures": m["failures"],
                     "maxima": {t: m[t] for t in ("T2", "T4")},
                     "maxima_within_35pct": sum(abs(res[f"{t}/{k}"]) <= 1.0 for t in ("T2", "T4")
                                                for k in PAPER_FVFC_CP[t] if k != "steps"),
                     "objective": objective(m), "seconds": round(time.time() - t1, 1)})
        print(f"[{name}] success {m['success']} J={rows[-1]['objective']:.2f}", flush=True)
    out = {"question": __doc__.splitlines()[0], "method": "fvfc-cp (DEFAULT_K_HAT)", "cell": "realistic", "cell_values": base,
           "trials_per_subtask": a.trials, "seed": a.seed, "paper": PAPER_FVFC_CP, "probes": rows,
           "seconds": round(time.time() - t0, 1)}
    write_and_print(None if a.result == "-" else a.result, out)
    return out


if __name__ == "__main__":
    main()
