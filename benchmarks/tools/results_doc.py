"""Write ``docs/results.md`` from the result JSONs under ``benchmarks/results/`` (so the page cannot drift).

Tables: the default run (``default_run.json``: success per method beside the paper's Table 3 mean,
control steps, wall-clock and memory per stage), other default-run results side by side, the seed table
(``seeds_default_l2.json``: per seed teacher, student, groups, fit sweep, DR, PD − DR, forces), every
seed table side by side (``seeds_*.json``), Table 3 over seeds in the refit cell (``TABLE3_SEEDS``), the
refit cell's default and robust recipes per seed (``RECIPES``), the robust recipe end to end
(``ROBUST_RUNS``), the robust recipe's robustness grid (``ROBUSTNESS``), and the observed-depth oracle schedule
(``ORACLE_CELLS``). Each table names its file and the commit
and date of that file's ``provenance``. ``tests/test_results_doc.py`` checks that the committed page is what this writes.

Usage:
    python -m benchmarks.tools.results_doc            # writes docs/results.md
    python -m benchmarks.tools.results_doc --check    # exit 1 if docs/results.md is stale
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from benchmarks import RESULTS, ROOT, cell_suffix
from fitrl.evaluation.force_metrics import TABLE_AXES
from fitrl.report.paper_numbers import TABLE3, TABLE4_T2, TABLE5_T4, TABLE6

__all__ = ["DOC", "main", "render"]

#: the page this script writes
DOC: Path = ROOT / "docs" / "results.md"
DEFAULT_RUN = "default_run.json"
SEED_TABLE = "seeds_default_l2.json"
SUBTASKS = ("T1", "T2", "T3", "T4")
GROUPS = tuple(f"G{i}" for i in range(1, 9))
#: (key in default_run.json, label) in the order of the paper's Table 3
METHODS = (("fbcc", "FBCC (tuned constant gains)"), ("mdrl", "MDRL (SAC on FBCC's gains, after [16])"),
           ("fvfc-cp", "FVFC-CP (k̂)"), ("dr", "DR (domain randomisation)"),
           ("fvfc-mtrl", "FVFC-MTRL (teacher)"), ("fvfc-mtrl-pd", "FVFC-MTRL-PD (student)"))


def _load(results: Path, name: str) -> dict[str, Any]:
    f = results / name
    if not f.is_file():
        raise FileNotFoundError(f"{f}: result file missing (results_doc needs it; re-run its benchmark)")
    return json.loads(f.read_text())


def pct(x: float | None) -> str:
    """0.9775 → ``97.75 %``, 1.0 → ``100 %``; None → ``–``."""
    if x is None:
        return "–"
    s = f"{100 * x:.2f}".rstrip("0").rstrip(".")
    return f"{'0' if s in ('', '-0') else s} %"


def pts(x: float) -> str:
    """A success difference in percentage points with its sign: −0.0825 → ``−8.25``."""
    s = f"{100 * abs(x):.2f}".rstrip("0").rstrip(".")
    return ("−" if x < 0 and s != "0" else "+") + s


def ints(values: Iterable[float]) -> str:
    """Success rates as whole percents joined by `` / ``."""
    return " / ".join(f"{100 * v:.0f}" for v in values)


def source(name: str, d: dict[str, Any]) -> str:
    """``file`` (commit, date): the citation every table carries."""
    p = d.get("provenance", {})
    return f"`benchmarks/results/{name}` (commit `{p.get('commit', '?')[:7]}`, {p.get('date', '?')[:10]})"


def table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out + [""]


def _span(values: Sequence[float]) -> str:
    return f"{100 * min(values):.0f}–{100 * max(values):.0f} %" if values else "–"


def _run_header(title: str, name: str, d: dict[str, Any], detail: str) -> list[str]:
    """A ``fitrl run`` result's heading, citation, command and cores (then ``detail``), and its wall-clock."""
    p = d["provenance"]
    return [title, "", f"{source(name, d)}: `{p['command']}`; {p['cores']['usable']} cores{detail}", "",
            f"Wall-clock **{d['wall_clock_s'] / 60:.1f} min** at {d['cpu_percent']:.0f} % CPU, peak RSS "
            f"{d['peak_rss_mib_children']:.0f} MiB.", ""]


def _success_row(d: dict[str, Any], key: str, label: str, groups: Sequence[str]) -> list[str]:
    """``label``, the method's success per subtask, its G1–G8 mean and the ``groups``' success (``–`` without)."""
    g = d["groups"].get(key)
    return [label, *(pct(d["subtasks"][key][t]["success_rate"]) for t in SUBTASKS),
            pct(g["mean_success"]) if g else "–", *((pct(g["cells"][x]["success_rate"]) if g else "–") for x in groups)]


def default_run(results: Path) -> list[str]:
    d = _load(results, DEFAULT_RUN)
    sub, p = d["subtasks"], d["provenance"]
    out = _run_header("## The default run (`make run`)", DEFAULT_RUN, d,
                      f", torch {p['torch']}, torchrl {p['torchrl']}, MuJoCo {p['mujoco']}. Config `{d['config']}`"
                      f"{' ' + ' '.join(d['overrides']) if d['overrides'] else ''}; {d['trials_per_cell']} trials per "
                      f"cell, {d['variation']} variation, evaluation seed {d['eval_seed']}. One run is one seed.")
    rows = [[*_success_row(d, key, label, ["G7"]), f"{TABLE3[key][4][1]:g} %" if key in TABLE3 else "–"]
            for key, label in METHODS]
    out += ["Success rate per subtask (E1–E4 = T1–T4), over the Table 6 groups, and the paper's real-robot "
            "Table 3 mean:", ""]
    out += table(["method", *SUBTASKS, "G1–G8 mean", "G7 (no chamfer)", "paper T1–T4 mean"], rows)
    pd = d["groups"]["fvfc-mtrl-pd"]["cells"]
    out += ["The student per group, and its mean control steps per subtask:", ""]
    out += table(["", *GROUPS], [["FVFC-MTRL-PD", *(pct(pd[g]["success_rate"]) for g in GROUPS)]])
    out += table(["", *SUBTASKS], [["mean steps", *(f"{sub['fvfc-mtrl-pd'][t]['mean_steps']:.1f}" for t in SUBTASKS)]])
    out += ["Per stage (stages run as parallel jobs where independent):", ""]
    out += table(["stage", "seconds", "peak RSS (MiB)"],
                 [[k, f"{s['seconds']:.1f}", f"{s['peak_rss_mib']:.0f}"] for k, s in d["stages"].items()])
    return out


def default_runs(results: Path) -> list[str]:
    """Every ``default_run*.json`` side by side (nothing when the default run is the only one)."""
    files = sorted(results.glob("default_run*.json"))
    if len(files) < 2:
        return []
    rows = []
    for f in files:
        d = json.loads(f.read_text())
        pd = d["subtasks"]["fvfc-mtrl-pd"]
        g = d.get("groups", {}).get("fvfc-mtrl-pd")
        rows.append([source(f.name, d), " ".join(d.get("overrides", [])) or "–", f"{d['wall_clock_s'] / 60:.1f} min",
                     f"{d['cpu_percent']:.0f} %", ints(pd[t]["success_rate"] for t in SUBTASKS),
                     pct(g["mean_success"]) if g else "–"])
    return (["## Every default-run result", "",
             "Each run is one `fitrl run --config default` on a 2-core machine; runs at other commits trained "
             "other code (see `CHANGELOG.md`).", ""]
            + table(["file", "overrides", "wall-clock", "CPU", "student T1 / T2 / T3 / T4", "student G1–G8 mean"],
                    rows))


def seed_table(results: Path) -> list[str]:
    d = _load(results, SEED_TABLE)
    seeds, p = d["seeds"], d["provenance"]
    out = ["## Seeds: the seed table", "",
           f"{source(SEED_TABLE, d)}: `{p['command']}`. {d['trials_per_task']} fresh episodes per cell, "
           f"evaluation seed {d['eval_seed']}, the `{d['which']}` actor of each run; target {pct(d['target'])}.", ""]
    rows = []
    for s, r in seeds.items():
        sweep = r["student_sweep"]
        low = min(sweep, key=sweep.get)
        where = f" ({low[1:].replace('-', '−')} mm)" if sweep[low] < d["target"] else ""
        rows.append([s, ints(r["teacher"][t] for t in SUBTASKS), ints(r["student"][t] for t in SUBTASKS),
                     ints(r["student_groups"][g] for g in GROUPS), pct(sweep[low]) + where,
                     ints(r["dr_groups"][g] for g in GROUPS)])
    out += table(["seed", "teacher T1 / T2 / T3 / T4", "student T1 / T2 / T3 / T4", "student G1 … G8",
                  "student fit sweep, lowest point", "DR G1 … G8"], rows)
    sets = {"teacher": "teacher, T1–T4", "student": "student, T1–T4", "student_groups": "student, G1–G8",
            "student_sweep": "student, fit sweep", "dr_groups": "DR, G1–G8", "dr_sweep": "DR, fit sweep"}
    summary = [(label, d[k]) for k, label in sets.items()]
    out += ["Seeds meeting the target on every cell of a set:", ""]
    out += table(["set", "seeds meeting the target", "lowest cell over seeds"],
                 [[k, f"{v['n_meeting_target']} of {v['n_seeds']}",
                   f"{pct(min(v['min'].values()))} ({min(v['min'], key=v['min'].get).replace('-', '−')})"]
                  for k, v in summary])
    pdr, f = d["pd_minus_dr"], d["forces"]
    out += [f"PD − DR (student minus DR, percentage points) and the force maxima ({f['metric']}; cells "
            f"{', '.join(f['cells'])}):", ""]
    rows = [[s, pts(pdr["groups"]["per_seed"][s]["mean"]), pts(pdr["sweep"]["per_seed"][s]["mean"]),
             *(f"{f['per_seed'][s][m]['lateral_n']:.3f}" for m in ("fvfc-mtrl-pd", "dr", "fvfc-cp", "fbcc")),
             *(f"{f['per_seed'][s][m]['moment_nm']:.4f}" for m in ("fvfc-mtrl-pd", "fbcc"))] for s in seeds]
    rows.append(["mean", pts(pdr["groups"]["mean"]), pts(pdr["sweep"]["mean"]), *["–"] * 6])
    out += table(["seed", "PD − DR, G1–G8", "PD − DR, sweep", "lateral N: PD", "DR", "FVFC-CP", "FBCC",
                  "moment N·m: PD", "FBCC"], rows)
    return out


def seed_tables(results: Path) -> list[str]:
    rows = []
    for f in sorted(results.glob("seeds_*.json")):
        d = json.loads(f.read_text())
        seeds = d["seeds"]

        def over(key: str, cells: Sequence[str] | None = None) -> str:
            vals = [r[key][c] for r in seeds.values() if key in r for c in (cells or r[key])]
            return _span(vals)

        def met(key: str) -> str:
            return f"{d[key]['n_meeting_target']} / {d[key]['n_seeds']}" if key in d else "–"

        sweep_low = [min(r["student_sweep"].values()) for r in seeds.values() if "student_sweep" in r]
        rows.append([source(f.name, d), " ".join(d.get("overrides", [])) or "–", len(seeds), met("teacher"),
                     met("student"), over("student_groups", ["G6"]), over("student_groups", ["G7"]),
                     pct(min(sweep_low)) if sweep_low else "–",
                     pts(d["pd_minus_dr"]["groups"]["mean"]) if "pd_minus_dr" in d else "–"])
    return (["## Every seed table side by side", "",
             "`seeds meeting`: seeds whose teacher (or student) reaches the target on all of T1–T4. G6 / G7: the "
             "students' range over seeds. Overrides are `key=value` over `configs/default.yaml` at that commit.", ""]
            + table(["file", "overrides", "seeds", "teachers meeting", "students meeting", "student G6",
                     "student G7", "student sweep lowest", "PD − DR, G1–G8 mean"], rows))

#: the refit cell's recipes over the same seeds and episodes: (label, result file); the first two are required,
#: a later one is shown when its file exists
RECIPES = (("default", "seeds_calibrated_5.json"), ("robust", "seeds_robust.json"),
           ("robust, FBCC law", "seeds_robust_fbcc.json"))
#: the same in the calibrated cell (``impratio`` fitted): the default recipe's seed table, the robust one's and, when
#: their files exist, the robust recipe's on FBCC's law, with 20 and with 100 episodes per validation cell
RECIPES_IMPRATIO = (("default", "seeds_impratio_default5.json"), ("robust", "seeds_robust_impratio.json"),
                    ("robust, FBCC law", "seeds_robust_fbcc_impratio.json"),
                    ("robust, FBCC law, 100 validation episodes", "seeds_robust_fbcc_v100_impratio.json"),
                    ("robust, FBCC law, 100 validation episodes, LayerNorm critics",
                     "seeds_robust_fbcc_v100_ln_impratio.json"))
#: every recipe comparison: (heading's cell, its files)
RECIPE_SETS = (("The calibrated cell", RECIPES_IMPRATIO), ("The refit cell", RECIPES))
FORCE_KEYS = (("axial_n", "axial N"), ("lateral_n", "lateral N"), ("moment_nm", "moment N·m"))


def recipes(results: Path) -> list[str]:
    """The paper-faithful default recipe beside the robust ones in each cell (:data:`RECIPE_SETS`)."""
    return [line for cell, files in RECIPE_SETS for line in _recipes(results, cell, files)]


def _recipes(results: Path, cell: str, files: Sequence[tuple[str, str]]) -> list[str]:
    """The default recipe beside the robust ones (``files``), per seed: the student on T1–T4, G1–G8 and the fit
    sweep, DR where it was trained, PD − DR, and the student's force maxima with each recipe's ratio to the
    default's per seed (the seeds both files hold). Nothing unless the first two files exist."""
    if not all((results / f).is_file() for _, f in files[:2]):
        return []
    present = [(label, f) for label, f in files if (results / f).is_file()]
    ds = {label: _load(results, f) for label, f in present}
    out = [f"## {cell}: the default recipe beside the robust ones", ""]
    for label, f in present:
        d = ds[label]
        out += [f"- {label}: {source(f, d)}: `{d['provenance']['command']}`; {d['trials_per_task']} episodes per "
                f"cell, evaluation seed {d['eval_seed']}."]
    out += [""]
    rows = []
    for label, _ in present:
        d = ds[label]
        for s, r in d["seeds"].items():
            g = r.get("student_groups", {})
            sweep = r.get("student_sweep")
            dr_g = r.get("dr_groups")
            rows.append([label, s, ints(r["student"][t] for t in SUBTASKS), ints(g[x] for x in GROUPS) if g else "–",
                         pct(sum(g.values()) / len(g)) if g else "–", pct(min(sweep.values())) if sweep else "–",
                         pct(sum(dr_g.values()) / len(dr_g)) if dr_g else "–",
                         pct(min(r["dr_sweep"].values())) if r.get("dr_sweep") else "–"])
    out += ["The student (FVFC-MTRL-PD) per seed, and DR where the recipe trained it:", ""]
    out += table(["recipe", "seed", "student T1 / T2 / T3 / T4", "student G1 … G8", "student G1–G8 mean",
                  "student sweep lowest", "DR G1–G8 mean", "DR sweep lowest"], rows)
    for label, _ in present:
        pdr = ds[label].get("pd_minus_dr")
        if pdr:
            out += [f"PD − DR under the {label} recipe (percentage points, mean over the cells; spread over seeds):", ""]
            parts = [k for k in ("groups", "sweep") if pdr.get(k)]
            out += table(["seed", *(f"PD − DR, {'G1–G8' if k == 'groups' else 'sweep'}" for k in parts)],
                         [[s, *(pts(pdr[k]["per_seed"][s]["mean"]) for k in parts)] for s in pdr[parts[0]]["per_seed"]]
                         + [["mean (min … max)", *(f"{pts(pdr[k]['mean'])} ({pts(pdr[k]['min'])} … {pts(pdr[k]['max'])})"
                                                  for k in parts)]])
    base = ds["default"]["forces"]["per_seed"]
    for label, _ in present[1:]:
        rob = ds[label]["forces"]["per_seed"]
        rows = [[s, *(f"{base[s]['fvfc-mtrl-pd'][k]:.3g} → {rob[s]['fvfc-mtrl-pd'][k]:.3g} "
                      f"({rob[s]['fvfc-mtrl-pd'][k] / base[s]['fvfc-mtrl-pd'][k]:.3f}×)" for k, _ in FORCE_KEYS)]
                for s in rob if s in base]
        out += [f"The student's force maxima, default → {label} ({ds[label]['forces']['metric']}; cells "
                f"{', '.join(ds[label]['forces']['cells'])}):", ""]
        out += table(["seed", *(name for _, name in FORCE_KEYS)], rows)
    return out

#: the robustness grids over seeds: (result file, the recipe it measures)
ROBUSTNESS = (("robustness_robust_impratio.json", "the robust recipe in the calibrated cell"),
              ("robustness_robust_fbcc_impratio.json",
               "the robust recipe on FBCC's law (`controller.law=fbcc`) in the calibrated cell"),
              ("robustness_robust_fbcc_v100_impratio.json",
               "the same with `eval.validation_trials=100`: seed 3, the one seed whose kept step changed"),
              ("robustness_robust.json", "the robust recipe"),
              ("robustness_robust_fbcc.json", "the robust recipe on FBCC's law (`controller.law=fbcc`)"))


def robustness_grid(results: Path) -> list[str]:
    """The robust recipes' robustness grids (``ROBUSTNESS``, ``benchmarks/reproduce/robustness_seeds.py``):
    success per fit × hole edge for k̂ (FVFC-CP) and, per seed, the student and DR (where the file has it);
    the cells under k̂, the cells where k̂ or DR reach 90 % and the student does not, and student − DR.
    A file that is absent gives nothing."""
    out: list[str] = []
    for name, recipe in ROBUSTNESS:
        if (results / name).is_file():
            out += _robustness_grid(name, recipe, _load(results, name))
    return out


def _robustness_grid(name: str, recipe: str, d: dict) -> list[str]:
    g = d["grid"]
    fits = [f"{f:+.3f}".replace("-", "−") for f in g["fits_mm"]]
    out = [f"## The robustness grid of {recipe} (hole geometries no training draw holds)", "",
           f"{source(name, d)}: `{d['provenance']['command']}`; {d['trials']} episodes per cell, episode seed "
           f"{d['seed']}, cell `{d['cell']}`. Success per fit (mm) and hole edge; the start-offset rows are the "
           f"start-error range scaled {', '.join(f'{x:g}' for x in g['offset_scales'])}× at fits "
           f"{', '.join(f'{x:g}' for x in g['offset_fits_mm'])} mm.", ""]
    methods = (("fvfc-mtrl-pd", "student"), ("dr", "DR"))

    def block(label: str, m: dict) -> list[list[str]]:
        return [[label, c, *(ints([v]) for v in row)] for c, row in zip(g["chamfers"], m["map"])]

    rows = block("FVFC-CP (k̂)", d["fvfc-cp"])
    for k, r in d["seeds"].items():
        rows += [line for m, label in methods if r.get(m) for line in block(f"{label}, seed {k}", r[m])]
    out += table(["method", "hole edge", *fits], rows)
    rows = [["FVFC-CP (k̂)", *(" / ".join(ints([v]) for v in o) for o in d["fvfc-cp"]["offset"])]]
    for k, r in d["seeds"].items():
        rows += [[f"{label}, seed {k}", *(" / ".join(ints([v]) for v in o) for o in r[m]["offset"])]
                 for m, label in methods if r.get(m)]
    out += ["Start-offset scales, success per scale at each fit:", ""]
    out += table(["method", *(f"fit {f:g} mm" for f in g["offset_fits_mm"])], rows)
    n_cells = len(g["fits_mm"]) * len(g["chamfers"]) + len(g["offset_fits_mm"]) * len(g["offset_scales"])
    with_dr = all(r.get("pd_minus_dr") for r in d["seeds"].values())
    out += table(["seed", "student cells under k̂ (of " + str(n_cells) + ")", "largest deficit to k̂",
                  f"cells {'k̂ or DR reach' if with_dr else 'k̂ reaches'} {pct(d['target'])} and the student not",
                  "student − DR, mean (min)"],
                 [[k, len(r["below_base"]),
                   pts(min((b["success"] - b["base"] for b in r["below_base"]), default=0.0)),
                   len(r["misses_90"]),
                   f"{pts(r['pd_minus_dr']['mean'])} ({pts(r['pd_minus_dr']['min'])})" if r.get("pd_minus_dr") else "–"]
                  for k, r in d["seeds"].items()])
    return out


#: the schedule re-run in later cells, each under its own name (the ``_switch`` files are the first cell's,
#: 2026-12-17): file pattern, the cell it ran in
ORACLE_CELLS = (("oracle_schedule_observed*_switch*.json", "the first cell"),
                ("oracle_schedule_observed_refit*.json", "`realistic-v1`"),
                ("oracle_schedule_observed_impratio*.json", "`realistic`"))


def oracle(results: Path) -> list[str]:
    rows = []
    for f, cell in ((f, cell) for pattern, cell in ORACLE_CELLS for f in sorted(results.glob(pattern))):
        d = json.loads(f.read_text())
        for s in d["settings"]:
            per = s["per_task"]
            rows.append([source(f.name, d), cell, f"{s['switch_mm']:g}", f"{s['k_Fz_entry']:.3g} / {s['k_Fz_inside']:.3g}",
                         d["trials"],
                         *(pct(per[c]["success"]) if c in per else "–" for c in (*SUBTASKS, *GROUPS)),
                         pct(min((v["success"] for k, v in per.items() if k.startswith("f")), default=None))
                         if any(k.startswith("f") for k in per) else "–"])
    return (["## A fixed k_F,z schedule on the robot's own depth estimate", "",
             "`python -m benchmarks.studies.oracle_schedule --depth observed`: k_F,z at the soft end of the residual "
             "range until the switch depth, at its stiff end after, every other gain at k̂ (the cell's at the "
             "file's commit) — no learning; how far the benchmark's targets are reachable.",
             ""]
            + table(["file", "cell", "switch (mm)", "k_F,z entry / inside", "trials", *SUBTASKS, *GROUPS, "sweep lowest"], rows))


CALIBRATION = "calibrate_cell.json"
#: the calibrations rendered, newest first: result file, the cell it wrote, what it held
CALIBRATIONS = ((CALIBRATION, "realistic", "every parameter free"),
                ("calibrate_cell_v1.json", "realistic-v1", "the first fit, `impratio` held at 1"))


def _num(x: Any) -> str:
    if x is None:
        return "–"
    return f"{x:.3g}" if abs(x) < 1 else f"{x:.1f}"


def calibration(results: Path) -> list[str]:
    """The cell calibrations (:data:`CALIBRATIONS`): each one's fitted values beside their bounds, the fit table
    paper vs fitrl with residuals, the sensitivity ranking, and the seeded gain searches on the cell it wrote.
    Nothing for a file that is absent."""
    out: list[str] = []
    for name, cell, held in CALIBRATIONS:
        if (results / name).is_file():
            out += _calibration(results, name, cell, held)
    return out


def _calibration(results: Path, name: str, cell: str, held: str) -> list[str]:
    d = _load(results, name)
    b = d["best"]
    out = [f"## The cell calibration `{cell}` ({held}; FVFC-CP with k̂ against the paper's FVFC-CP rows)", "",
           f"{source(name, d)}: `{d['provenance']['command']}`; {d['budget']['evaluated']} candidate cells at "
           f"{d['budget']['trials']} trials per subtask, the fit re-run at {d['budget']['final_trials']} on fresh seeds. "
           f"Objective (mean squared tolerance-scaled residual): {b['objective_final']:.2f} fitted, "
           f"{d['v0']['objective_final']:.2f} for the cell before (`realistic-v0`)."
           + ("" if f"benchmarks/results/{name}" in d["provenance"]["command"] else
              f" The file its command wrote was renamed `{name}` when a later fit became `realistic`."), ""]
    out += table(["parameter", "bounds", "before (v0)", "fitted", "unit"],
                 [[q["name"], f"[{q['lo']:g}, {q['hi']:g}]", f"{q['v0']:g}", f"{q['fitted']:.4g}", q["unit"] or "–"]
                  for q in d["parameters"]])
    v0 = {r["number"]: r for r in d["v0"]["fit"]}
    out += ["Each calibration number, paper vs fitrl (residual in tolerances: success 8 points, steps 5, maxima "
            "±35 %, reward 3; |residual| ≤ 1 meets the target):", ""]
    out += table(["number", "paper", "fitted cell", "residual", "target met", "v0 cell", "v0 residual"],
                 [[r["number"], _num(r["paper"]), _num(r["fitrl"]), f"{r['residual']:+.2f}",
                   "yes" if r["within_target"] else "no", _num(v0[r["number"]]["fitrl"]),
                   f"{v0[r['number']]['residual']:+.2f}"] for r in b["fit"]])
    out += ["Sensitivity (each parameter moved ± one step of its bound range from the fit; change of the objective "
            "and the three numbers that moved most, in tolerances):", ""]
    rows = []
    for e in d["sensitivity"]:
        moved = "; ".join(f"{side}: " + ", ".join(f"{k} {v:+.2f}" for k, v in e[side]["most_moved"].items())
                          for side in ("minus", "plus") if e.get(side))
        rows.append([e["parameter"], f"{e['step']:.3g}", _num(e["max_objective_change"]), moved])
    out += table(["parameter", "step", "max objective change", "most moved"], rows)
    names = (f"gain_search_{m}_realistic{cell_suffix(cell)}.json" for m in ("fvfc-cp", "fbcc"))
    searches = [results / n for n in names if (results / n).is_file()]
    if searches:
        out += [f"The seeded constant-gain search on `{cell}` (`benchmarks/tools/gain_search.py`), on its hold-out: the "
                "chosen set and a reference (FVFC-CP: the k̂ the calibration held, `default_k_hat`; FBCC: the "
                "search's centre, `prior`):", ""]
        out += table(["file", "method", "best set T1 / T2 / T3 / T4 (%)", "mean", "reference (%)"],
                     [_search_row(f) for f in searches])
    return out


def _search_row(f: Path) -> list[str]:
    g = json.loads(f.read_text())
    h = g["holdout"]
    ref = "default_k_hat" if g["method"] == "fvfc-cp" else "prior"
    return [source(f.name, g), g["method"], ints(h["best"]["per_task"][t] for t in SUBTASKS),
            pct(h["best"]["mean_success"]), f"{ref}: {ints(h[ref]['per_task'][t] for t in SUBTASKS)}"]


FRICTION = "friction_hardness.json"
#: the seeded constant-gain searches on the cell with harder friction (``gain_search --impratio X``)
FRICTION_SEARCHES = "gain_search_*_realistic_v1_impratio*.json"


def friction_hardness(results: Path) -> list[str]:
    """The friction-hardness probe (``benchmarks/studies/friction_hardness.py``): the contact model's interference
    slope and the constant controllers' success per ``impratio``, and the gain searches re-run at a harder friction
    (their hold-out). Nothing when the probe's file is absent."""
    if not (results / FRICTION).is_file():
        return []
    d = _load(results, FRICTION)
    methods = d["methods"]
    out = ["## Harder friction: the constant controllers over `ContactConfig.impratio`", "",
           f"{source(FRICTION, d)}: `{d['provenance']['command']}`; {d['trials_per_subtask']} episodes per subtask, "
           f"method and setting, common seeds (seed {d['seed']}); cell `{d['cell']}`. The slope is the aligned "
           "descents' interference force (`fitrl physics`). Paper: "
           + "; ".join(f"{m} {ints(d['paper'][m][t] for t in SUBTASKS)} %" for m in methods) + ".", ""]
    rows = []
    for r in d["settings"]:
        row = [f"{r['impratio']:g}", f"{r['physics']['slope_n_per_mm']:.1f}"]
        for m in methods:
            row += [ints(r[m]["success"][t] for t in SUBTASKS), pct(r[m]["mean_success"])]
        row.append(_num(r["fvfc-cp"].get("objective")) if "fvfc-cp" in methods else "–")
        rows.append(row)
    out += table(["impratio", "slope (N/mm)",
                  *(h for m in methods for h in (f"{m} T1 / T2 / T3 / T4 (%)", f"{m} mean")), "FVFC-CP objective"], rows)
    searches = sorted(results.glob(FRICTION_SEARCHES))
    if searches:
        out += ["The seeded constant-gain search (`benchmarks/tools/gain_search.py`, same budget as on the cell) "
                "re-run on `realistic-v1` at a harder friction; on the search's hold-out, the chosen set and a reference "
                "(FVFC-CP: that cell's k̂, `K_HAT_V1`, then `default_k_hat`; FBCC: the search's centre, `prior`):", ""]
        rows = []
        for f in searches:
            row = _search_row(f)
            rows.append([*row[:2], f"{json.loads(f.read_text())['impratio']:g}", *row[2:]])
        out += table(["file", "method", "impratio", "best set T1 / T2 / T3 / T4 (%)", "mean", "reference (%)"],
                     rows)
    return out


HARD_FRICTION_SEEDS = "seeds_hard_friction.json"
#: the default cell's table on the same seeds and episodes (``seeds.py --config default --baselines``)
DEFAULT_CELL_SEEDS = "seeds_calibrated_5.json"


def hard_friction_training(results: Path) -> list[str]:
    """MTRL, its student and the constant baselines in ``realistic-hard-friction`` (``HARD_FRICTION_SEEDS``) beside
    the same seeds in the default cell (``DEFAULT_CELL_SEEDS``): success per subtask and the force maxima. Nothing
    when the file is absent."""
    if not (results / HARD_FRICTION_SEEDS).is_file():
        return []
    hard = _load(results, HARD_FRICTION_SEEDS)
    ref = _load(results, DEFAULT_CELL_SEEDS) if (results / DEFAULT_CELL_SEEDS).is_file() else None
    out = ["## Learning in the cell with harder friction (`env.cell=realistic-hard-friction`)", "",
           f"{source(HARD_FRICTION_SEEDS, hard)}: `{hard['provenance']['command']}`; {hard['trials_per_task']} episodes "
           f"per cell, evaluation seed {hard['eval_seed']}"
           + (f"; beside the same seeds in the default cell, {source(DEFAULT_CELL_SEEDS, ref)}" if ref else "")
           + ". Forces: the mean over T1–T4 of the successful episodes' maxima.", ""]
    rows = []
    for label, d in (("hard friction", hard), ("default cell", ref)):
        if d is None:
            continue
        for k in hard["seeds"]:
            r, f = d["seeds"].get(k), d["forces"]["per_seed"].get(k, {})
            if r is None:
                continue
            for m, name, cells in (("fvfc-mtrl", "FVFC-MTRL (teacher)", r["teacher"]),
                                   ("fvfc-mtrl-pd", "FVFC-MTRL-PD (student)", r.get("student")),
                                   ("fvfc-cp", "FVFC-CP (k̂)", d.get("baselines", {}).get("fvfc-cp")),
                                   ("fbcc", "FBCC", d.get("baselines", {}).get("fbcc"))):
                if not cells:
                    continue
                fm = f.get(m, {})
                rows.append([label, k, name, ints(cells[t] for t in SUBTASKS), pct(sum(cells[t] for t in SUBTASKS) / 4),
                             *(f"{fm[key]:.3g}" if key in fm else "–" for key, _ in FORCE_KEYS)])
    out += table(["cell", "seed", "method", "T1 / T2 / T3 / T4 (%)", "mean", *(n for _, n in FORCE_KEYS)], rows)
    return out


#: ``fitrl run`` with a robust recipe, newest first: result file, the run config, the cell it ran in
_IN_CALIBRATED_CELL = "in the calibrated cell (`realistic`, `impratio` fitted)"
ROBUST_RUNS = (("robust_fbcc_run_impratio.json", "robust-fbcc", _IN_CALIBRATED_CELL),
               ("robust_run_impratio.json", "robust", _IN_CALIBRATED_CELL),
               ("robust_run.json", "robust", "in the refit cell (`realistic-v1`)"))
TABLE3_SEEDS = "seeds_calibrated_mdrl.json"
#: every Table 3 over seeds, newest cell first: result file, the cell it was measured in
TABLE3_SEEDS_FILES = (("seeds_impratio_mdrl.json", "the calibrated cell (`realistic`, `impratio` fitted)"),
                      (TABLE3_SEEDS, "the first calibration (`realistic-v1`)"))
#: Table 3's order (paper §4.3) and where each method's success sits in ``TABLE3_SEEDS``
TABLE3_ORDER = (("fbcc", "FBCC"), ("mdrl", "MDRL"), ("fvfc-cp", "FVFC-CP"), ("fvfc-mtrl", "FVFC-MTRL"),
                ("fvfc-mtrl-pd", "FVFC-MTRL-PD"))


def robust_run(results: Path) -> list[str]:
    """``fitrl run --config robust`` / ``robust-fbcc`` end to end in each cell (:data:`ROBUST_RUNS`): wall-clock,
    success per method, stages. Nothing for a file that is absent."""
    return [line for name, config, where in ROBUST_RUNS if (results / name).is_file()
            for line in _robust_run(results, name, config, where)]


def _robust_run(results: Path, name: str, config: str, where: str) -> list[str]:
    d = _load(results, name)
    out = _run_header(f"## The robust recipe end to end (`fitrl run --config {config}`) {where}", name, d,
                      f". {d['trials_per_cell']} trials per cell, evaluation seed {d['eval_seed']}. One run is one seed.")
    rows = [_success_row(d, key, label, ["G6", "G7", "G8"]) for key, label in METHODS if key in d["subtasks"]]
    out += table(["method", *SUBTASKS, "G1–G8 mean", "G6", "G7", "G8"], rows)
    out += table(["stage", "seconds", "peak RSS (MiB)"],
                 [[k, f"{s['seconds']:.1f}", f"{s['peak_rss_mib']:.0f}"] for k, s in d["stages"].items()])
    return out


def table3_seeds(results: Path) -> list[str]:
    """Table 3 over seeds in each cell (:data:`TABLE3_SEEDS_FILES`): every method's success per subtask (the mean
    over seeds and the range; the constant baselines are one evaluation), beside the paper's mean, and
    whether the paper's order holds on the means. Nothing for a file that is absent."""
    out: list[str] = []
    for name, where in TABLE3_SEEDS_FILES:
        if (results / name).is_file():
            out += _table3_seeds(results, name, where)
    return out


def _table3_seeds(results: Path, name: str, where: str) -> list[str]:
    d = _load(results, name)
    seeds, p = d["seeds"], d["provenance"]
    per = {"fvfc-mtrl": {s: r["teacher"] for s, r in seeds.items()},
           "fvfc-mtrl-pd": {s: r["student"] for s, r in seeds.items()},
           "mdrl": {s: r["mdrl"] for s, r in seeds.items()}}
    per |= {m: {"–": d["baselines"][m]} for m in ("fbcc", "fvfc-cp")}
    out = [f"## Table 3 over seeds in {where}", "",
           f"{source(name, d)}: `{p['command']}`. {d['trials_per_task']} episodes per cell, evaluation "
           f"seed {d['eval_seed']}; learned methods on {len(seeds)} seeds (the constant gains are one evaluation). "
           "Per subtask the mean over seeds, then the lowest and highest seed's T1–T4 mean.", ""]
    rows, means = [], {}
    for key, label in TABLE3_ORDER:
        runs = per[key]
        cell = {t: sum(r[t] for r in runs.values()) / len(runs) for t in SUBTASKS}
        seed_means = [sum(r[t] for t in SUBTASKS) / len(SUBTASKS) for r in runs.values()]
        means[key] = sum(cell.values()) / len(SUBTASKS)
        rows.append([label, *(pct(cell[t]) for t in SUBTASKS), pct(means[key]),
                     _span(seed_means) if len(runs) > 1 else "one evaluation", f"{TABLE3[key][4][1]:g} %"])
    out += table(["method", *SUBTASKS, "T1–T4 mean", "seed means", "paper T1–T4 mean"], rows)
    order = [k for k, _ in TABLE3_ORDER]
    holds = all(means[a] < means[b] for a, b in zip(order[:3], order[1:4])) and means[order[3]] <= means[order[4]]
    out += [f"The paper's order FBCC < MDRL < FVFC-CP < FVFC-MTRL ≤ FVFC-MTRL-PD on these means: "
            f"**{'holds' if holds else 'does not hold'}**.", ""]
    if "mdrl_groups" in d:
        rows = [[label, *(pct(d["baselines_groups"][key][g]) for g in GROUPS)]
                for key, label in (("fbcc", "FBCC"), ("fvfc-cp", "FVFC-CP")) if key in d.get("baselines_groups", {})]
        for part, label, col in (("mdrl_groups", "MDRL", 3), ("student_groups", "FVFC-MTRL-PD", 2)):
            rows += [[label, *(pct(d[part]["mean"][g]) for g in GROUPS)],
                     [f"{label} (paper)", *(f"{TABLE6[g][col][1]:g} %" for g in GROUPS)]]
        out += table(["G1–G8 (mean over seeds; constant gains: one evaluation)", *GROUPS], rows)
    f = d["forces"]["per_seed"]
    out += [f"Force maxima ({d['forces']['metric']}), mean over seeds:", ""]
    rows = []
    for key, label in TABLE3_ORDER:
        vals = {k: [f[s][key][k] for s in f if key in f[s] and f[s][key][k] is not None]
                for k, _ in FORCE_KEYS}
        rows.append([label, *((f"{sum(v) / len(v):.4f}" if k == "moment_nm" else f"{sum(v) / len(v):.3f}")
                              if v else "–" for k, v in vals.items())])
    out += table(["method", *(lab for _, lab in FORCE_KEYS)], rows)
    return out


#: seed tables with the paper's Tables 4–5 per cell (``forces.tables_4_5``): result file, what it measured
TABLES45_FILES = (("seeds_impratio_fig7.json", "the default recipe (three MTSAC seeds of the Fig. 7 comparison)"),
                  ("seeds_impratio_default5.json", "the default recipe on five seeds (seeds 0–2 those of the Fig. 7 comparison)"),
                  ("seeds_impratio_residual1.json", "the residual range widened to 1.0 (`controller.residual_fraction=1.0`)"),
                  ("seeds_impratio_dagger2.json", "the student distilled with two DAgger rounds (`seeds.py --dagger-rounds 2`)"))
TABLES45_PAPER = {"T2": ("Table 4", TABLE4_T2), "T4": ("Table 5", TABLE5_T4)}
TABLES45_COLUMNS = tuple(TABLE_AXES)  # F_x … M_z, steps: the columns seeds.py writes


def tables_4_5(results: Path) -> list[str]:
    """The paper's Tables 4–5 over seeds in the calibrated cell (:data:`TABLES45_FILES`): per cell (T2, T4) each
    method's maxima and steps (the mean over seeds; the constant gains are one evaluation) beside the paper's
    rows, and the seeds on which the student is lowest in each column the compliance targets name. Nothing for
    a file that is absent."""
    out: list[str] = []
    for name, what in TABLES45_FILES:
        if not (results / name).is_file():
            continue
        d = _load(results, name)
        t = d["forces"]["tables_4_5"]
        out += [f"## Tables 4–5 over seeds in the calibrated cell: {what}", "",
                f"{source(name, d)}: `{d['provenance']['command']}`. {d['trials_per_task']} episodes per cell, "
                f"evaluation seed {d['eval_seed']}, {len(t['per_seed'])} seeds. Per method the mean over its "
                "successful episodes of each axis's per-episode maximum (N, N·m) and the mean steps, then the mean "
                "over seeds; the paper's row below each.", ""]
        for cell in t["cells"]:
            label, paper = TABLES45_PAPER[cell]
            rows = []
            for key, mlabel in TABLE3_ORDER:
                if key in t["mean"]:
                    v = t["mean"][key][cell]
                    rows.append([mlabel, *("–" if v[c] is None else f"{v[c]:.1f}" if c == "steps" else
                                           f"{v[c]:.4f}" if c.startswith("M") else f"{v[c]:.3f}"
                                           for c in TABLES45_COLUMNS)])
                if key in paper:
                    rows.append([f"{mlabel} (paper)", *(f"{x:g}" for x in paper[key])])
            out += [f"{cell} (paper {label}):", ""] + table(["method", *TABLES45_COLUMNS], rows)
            low = (t.get("pd_lowest") or {}).get(cell)
            if low:
                out += ["Seeds on which FVFC-MTRL-PD is the lowest of these methods: " + "; ".join(
                    f"{c} {', '.join(map(str, ks)) or 'none'}" for c, ks in low.items()) + ".", ""]
    return out


def render(results: Path = RESULTS) -> str:
    """The whole page, from the JSONs in ``results``."""
    lines = ["# Results", "",
             "<!-- generated by `python -m benchmarks.tools.results_doc` from benchmarks/results/*.json; "
             "do not edit by hand -->", "",
             "Every number below is read from a result JSON under `benchmarks/results/`, written by a committed "
             "script with its command, commit, date and cores (`\"provenance\"`). Success is the fraction of "
             "episodes that reach the success depth; the groups G1–G8 are the paper's Table 6 batches; the fit "
             "sweep plays fits over [−0.04, +0.04] mm. Commands are quoted as each file recorded them (the scripts now run "
             "as `python -m benchmarks.<kind>.<name>`). What was tried and why: `docs/learning.md`.", ""]
    for part in (default_run, calibration, friction_hardness, hard_friction_training, default_runs, table3_seeds, tables_4_5, seed_table, seed_tables, recipes, robust_run,
                 robustness_grid, oracle):
        lines += part(results)
    return "\n".join(lines).rstrip("\n") + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="write docs/results.md from benchmarks/results/*.json")
    p.add_argument("--results", type=Path, default=RESULTS, help="folder of result JSONs")
    p.add_argument("--out", type=Path, default=DOC)
    p.add_argument("--check", action="store_true", help="exit 1 if --out differs from what would be written")
    args = p.parse_args(argv)
    text = render(args.results)
    if args.check:
        if not args.out.is_file() or args.out.read_text() != text:
            print(f"{args.out} is stale: run python -m benchmarks.tools.results_doc", file=sys.stderr)
            return 1
        return 0
    args.out.write_text(text)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
