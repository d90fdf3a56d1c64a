"""How low can the clearance subtask's axial maximum go with the FVFC's softest axial gain? (issue #31)

The paper's student presses 0.20 N on T4 (Table 5), its FVFC-CP 0.47 N. In the refit cell every fitrl
method presses 1.3–2.0 N there, and the student's maximum is set while the peg stands on the top face at
the mouth (``benchmarks/studies/gain_profile.py``). The axial law of Eq. 13, Δz = Δz_ref + k_F,z·F_P,z
with Δz_ref = −5e-5 m, settles on a blocked peg at F_z* = 5e-5 / k_F,z, so a softer k_F,z lowers the force
a landing on the face builds up. This study holds FVFC-CP's k̂ and sets k_F,z alone to each of
``--k-fz`` (constant over the episode; default: k̂'s own, the top of the default residual range
(``controller.residual_fraction`` 0.4), the top at 1.0, and Table 2's upper bound 3e-5), and reports on
T1–T4 in the default ``realistic`` cell, on common episode seeds:

* success and failure causes per subtask;
* on T2 and T4 the Tables 4–5 maxima (mean over successful episodes of each episode's max |F_x|, |F_y|,
  |F_z|), beside the paper's FVFC-CP and FVFC-MTRL-PD;
* on T2 and T4 the distribution of the successful episodes' max |F_z| (10th / 50th / 90th percentile)
  and the share under 0.5 N (episodes that entered without pressing on the face);
* F_z* of each setting.

A policy inside Table 2 sets k_F,z per step, but on the top face its softest choice is the bound; what
it can add is a faster lateral slide, which this study does not search. So the softest setting's
maxima say how far the cell lets the axial channel alone go towards the paper's 0.20 N.

Prints JSON and writes it with its provenance to ``benchmarks/results/axial_floor.json`` (``--result
PATH``; ``-``: print only).

Usage: python -m benchmarks.studies.axial_floor --trials 100
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from fitrl.common.provenance import write_and_print
from fitrl.envs import FitRange, decompose_fit_range
from fitrl.envs.cells import cell_sim_config, cell_variation, cell_values
from fitrl.evaluation.evaluate import evaluate_method
from fitrl.report import paper_numbers as P
from fitrl.transforms.controller import DEFAULT_K_HAT, GAIN_HIGH, GAIN_LOW, GAIN_NAMES
from benchmarks import RESULTS

RESULT = RESULTS / "axial_floor.json"
DZ_REF_M = 5e-5  # |Δz_ref| of Eq. 13 (Table 2)
I_KFZ = GAIN_NAMES.index("k_Fz")
K_FZ_MAX = float(f"{float(GAIN_HIGH[I_KFZ]):.6g}")  # Table 2's 3e-5 (the float32 bound, rounded)
_HALF = 0.5 * (K_FZ_MAX - float(GAIN_LOW[I_KFZ]))
#: the default k_F,z settings: k̂'s, the tops of the residual ranges 0.4 and 1.0, Table 2's bound
DEFAULT_K_FZ = (float(DEFAULT_K_HAT[I_KFZ]), float(DEFAULT_K_HAT[I_KFZ]) + 0.4 * _HALF,
                float(DEFAULT_K_HAT[I_KFZ]) + 1.0 * _HALF, K_FZ_MAX)
PAPER = {t: {m: dict(zip(("F_x", "F_y", "F_z"), table[m][:3])) for m in ("fvfc-cp", "fvfc-mtrl-pd")}
         for t, table in (("T2", P.TABLE4_T2), ("T4", P.TABLE5_T4))}


def parse_k_fz(text: str) -> list[float]:
    """``--k-fz``: comma-separated k_F,z values (m/N), each inside Table 2's range, > 0 (F_z* is finite).

    Examples:
        >>> parse_k_fz("1e-5,3e-5")
        [1e-05, 3e-05]
        >>> parse_k_fz("4e-5")
        Traceback (most recent call last):
        ...
        ValueError: --k-fz: 4e-05 is outside (0, 3e-05] m/N (Table 2's k_F,z range, above 0)
    """
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            v = float(part)
        except ValueError:
            raise ValueError(f"--k-fz: {part!r} is not a number") from None
        if not (0.0 < v <= K_FZ_MAX):
            raise ValueError(f"--k-fz: {v:g} is outside (0, {K_FZ_MAX:g}] m/N (Table 2's k_F,z range, above 0)")
        out.append(v)
    if not out:
        raise ValueError("--k-fz: no value given")
    return out


def _setting(k_fz: float, trials: int, seed: int) -> dict:
    k_hat = torch.as_tensor(DEFAULT_K_HAT, dtype=torch.float32).clone()
    k_hat[I_KFZ] = k_fz
    tasks = decompose_fit_range(FitRange())
    cells, records = evaluate_method("fvfc-cp", tasks, trials, seed, cell_variation("realistic"), k_hat=k_hat,
                                     config=cell_sim_config("realistic"))
    rows = {c.task: c.row() for c in cells}
    out: dict = {"k_Fz": k_fz, "stall_force_n": round(DZ_REF_M / k_fz, 3),
                 "success": {t: r["success_rate"] for t, r in rows.items()},
                 "failure_causes": {t: r.get("failure_causes") for t, r in rows.items()},
                 "mean_success": round(float(np.mean([r["success_rate"] for r in rows.values()])), 4)}
    for t in ("T2", "T4"):
        fz = np.array([abs(r.max_force[2]) for r in records if r.task == t and r.success])
        f = rows[t]["max_force_n"]
        out[t] = {"F_x": f[0], "F_y": f[1], "F_z": f[2], "steps": rows[t]["mean_steps"],
                  "successful": int(fz.size),
                  "F_z_p10_50_90": [round(float(q), 3) for q in np.percentile(fz, (10, 50, 90))] if fz.size else None,
                  "share_F_z_under_0.5n": round(float((fz < 0.5).mean()), 3) if fz.size else None}
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--k-fz", default=",".join(f"{v:.6g}" for v in DEFAULT_K_FZ),
                   help="comma-separated constant k_F,z values (m/N), the other gains k̂")
    p.add_argument("--trials", type=int, default=100, help="episodes per subtask and setting (common seeds)")
    p.add_argument("--seed", type=int, default=4242)
    p.add_argument("--result", default=str(RESULT), help="result JSON ('-': print only)")
    a = p.parse_args(argv)
    try:
        values = parse_k_fz(a.k_fz)
    except ValueError as e:
        p.error(str(e))
    if a.trials < 1:
        p.error(f"--trials={a.trials}: expected >= 1")
    torch.set_num_threads(1)
    t0 = time.time()
    rows = []
    for v in values:
        rows.append(_setting(v, a.trials, a.seed))
        print(f"[k_Fz {v:.3g}] success {rows[-1]['success']} T4 F_z {rows[-1]['T4']['F_z']}", flush=True)
    out = {"question": __doc__.splitlines()[0], "method": "fvfc-cp (DEFAULT_K_HAT, k_F,z replaced)",
           "cell": "realistic", "cell_values": cell_values("realistic"), "k_hat": [float(x) for x in DEFAULT_K_HAT],
           "trials_per_subtask": a.trials, "seed": a.seed, "paper": PAPER, "settings": rows,
           "seconds": round(time.time() - t0, 1)}
    write_and_print(None if a.result == "-" else a.result, out)
    return out


if __name__ == "__main__":
    main()
