"""The paper's Tables 3-6 as Markdown, ours beside the paper's real-robot numbers, from ``eval/results.json``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fitrl.common.io import read_json_object
from fitrl.report import paper_numbers as P
from fitrl.report.causes import NOT_RECORDED, success_with_causes, sum_causes

__all__ = ["COLOR", "LABEL", "METHOD_ORDER", "TASKS", "budgets", "causes_note", "force_table", "load_results",
           "summary_table", "sweep_table", "table3", "table6"]

METHOD_ORDER = ("fbcc", "mdrl", "fvfc-cp", "fvfc-strl", "dr", "fvfc-mtrl", "fvfc-mtrl-pd")


LABEL = {"fbcc": "FBCC", "mdrl": "MDRL", "fvfc-cp": "FVFC-CP", "fvfc-strl": "FVFC-STRL", "dr": "DR",
         "fvfc-mtrl": "FVFC-MTRL", "fvfc-mtrl-pd": "FVFC-MTRL-PD"}


COLOR = {"fbcc": "tab:gray", "mdrl": "tab:brown", "fvfc-cp": "tab:blue", "fvfc-strl": "tab:olive", "dr": "tab:purple",
         "fvfc-mtrl": "tab:orange", "fvfc-mtrl-pd": "tab:red"}


TASKS = ("T1", "T2", "T3", "T4")



def load_results(root: Path) -> dict:
    """``root/eval/results.json`` (JSON only); missing, damaged or foreign: an error naming the file."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root} does not exist: give the `fitrl run` folder (runs_dir/name)")
    f = root / "eval" / "results.json"
    if not f.exists():
        raise FileNotFoundError(f"{f} not found: run the evaluate stage first (`fitrl run` on this folder's "
                                "run config), or give the `fitrl run` folder (runs_dir/name)")
    fix = "run the evaluate stage again (move eval/ aside and rerun `fitrl run`)"
    try:
        res = json.loads(f.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{f} is not a JSON file ({e}): {fix}") from None
    missing = [k for k in ("subtasks", "groups", "trials", "seed", "variation", "vision")
               if not isinstance(res, dict) or k not in res]
    if missing:
        raise ValueError(f"{f} is not an evaluate-stage result (no {', '.join(missing)}): {fix}")
    return res



#: run folders of a ``fitrl run`` whose ``summary.json`` counts each learned method's env steps
_RUNS = {"fvfc-mtrl": ("mtrl",), "dr": ("dr",), "mdrl": ("mdrl-T1", "mdrl-T2", "mdrl-T3", "mdrl-T4"),
         "fvfc-strl": ("strl-T1", "strl-T2", "strl-T3", "strl-T4")}


def _read_json(f: Path) -> dict | None:
    """``f`` as a JSON object; None if it does not exist; a ValueError naming it if it is anything else."""
    if not f.exists():
        return None
    return read_json_object(f, "it is written by `fitrl train` / `fitrl distill`: restore it from that run")


def budgets(root: Path) -> dict[str, str]:
    """What each method of a ``fitrl run`` folder cost to make (issue: every baseline's budget in the table).

    Learned methods: env steps per training run (``summary.json``); the student: the transitions it is
    distilled from and the DAgger episodes; FBCC: its gain search's episodes (the gains file of the teachers' cell,
    ``configs/gains/fbcc.yaml`` in the default one);
    FVFC-CP: k̂, a constant of the method. A damaged ``summary.json`` / ``distill.json`` is a ValueError
    naming it (JSON only: nothing is unpickled).
    """
    root = Path(root)
    out: dict[str, str] = {"fvfc-cp": "k̂ (constant, no tuning)"}
    for m, names in _RUNS.items():
        steps = {n: s.get("steps") for n in names if (s := _read_json(root / n / "summary.json"))}
        if steps:
            parts = [f"{int(v) // 1000}k" if isinstance(v, (int, float)) else "?" for v in steps.values()]
            out[m] = (f"{' + '.join(parts)} env steps" if len(parts) > 1 else f"{parts[0]} env steps")
    dist = _read_json(root / "mtrl" / "student" / "distill.json")
    if dist:
        rounds = int(dist.get("dagger_rounds") or 0)
        out["fvfc-mtrl-pd"] = (f"{int(dist.get('samples', 0)) // 1000}k buffer transitions"
                               + (f", {rounds} DAgger round(s)" if rounds else ", no new env steps"))
    from fitrl.episodes.policy_env import meta_cell
    from fitrl.transforms.methods import gains_cell, load_gains_file

    # the gains FBCC ran with: those of the teachers' cell (the evaluation suite's), else the default cell's; a
    # damaged actor_meta.json is refused by name (_read_json), not skipped
    meta = _read_json(root / "mtrl" / "actor_meta.json")
    cell = meta_cell(meta) if meta else "realistic"
    try:
        search = load_gains_file("fbcc", gains_cell("fbcc", cell)).get("search") or {}
        if "episodes" in search:
            out["fbcc"] = f"gain search, {int(search['episodes'])} episodes"
    except (OSError, ValueError):
        pass
    return out


def _fmt(v, p=2, pct=False):
    if v is None:
        return "–"
    return f"{100 * v:.{p}f}%" if pct else f"{v:.{p}f}"


def _cell(c: dict) -> str:
    """``reward / success% (causes)`` of one row (:func:`fitrl.report.causes.success_with_causes`)."""
    return f"{_fmt(c['mean_reward'], 1)} / {success_with_causes(c)}"


def causes_note(rows) -> str:
    """The line under a table that explains the causes beside its success rates."""
    old = any("failure_causes" not in r for r in rows)
    return ("In parentheses: the failed trials by cause (timeout; the F'_S axis F_x … M_z or the V_P axis "
            "V_x … V_beta over its Table 2 bound; fault: physics fault); a trial over two bounds at once "
            "counts under each." + (f" \"{NOT_RECORDED}\": a results.json written before the causes were "
                                    "recorded." if old else ""))


def table3(res: dict, budget: dict[str, str] | None = None) -> str:
    """Table 3 (reward / success per subtask, the failure causes beside each success rate); with
    ``budget`` (:func:`budgets`) a column of what each method cost to make."""
    rows = {(r["method"], r["task"]): r for r in res["subtasks"]}
    extra = " budget |" if budget is not None else ""
    head = ("| Algorithm | E-(1) | E-(2) | E-(3) | E-(4) | Average | paper (real robot) average |" + extra
            + "\n|---|---|---|---|---|---|---|" + ("---|" if budget is not None else ""))
    lines = [head]
    for m in METHOD_ORDER:
        cells = [rows.get((m, t)) for t in TASKS]
        if not any(cells):
            continue
        txt = [_cell(c) if c else "–" for c in cells]
        ok = [c for c in cells if c]
        mean = {"mean_reward": float(np.mean([c["mean_reward"] for c in ok])),
                "success_rate": float(np.mean([c["success_rate"] for c in ok]))}
        if (total := sum_causes(ok)) is not None:
            mean["failure_causes"] = total
        avg = f"{mean['mean_reward']:.1f} / {success_with_causes(mean, 1)}"
        paper = P.TABLE3.get(m)
        ptxt = f"{paper[4][0]} / {paper[4][1]}%" if paper else "not in paper"
        btxt = f" {budget.get(m, '–')} |" if budget is not None else ""
        lines.append(f"| {LABEL[m]} | " + " | ".join(txt) + f" | {avg} | {ptxt} |" + btxt)
    return "\n".join(lines)


def force_table(res: dict, task: str, paper: dict) -> str:
    """Tables 4–5: mean over successful trials of the max |F|, |M| per axis.

    The first six columns are the signal the controller uses and the paper reports: the mean-filtered,
    gravity-compensated wrench at O_P (``max_force_n``/``max_moment_nm``); the ``raw`` columns are the
    unfiltered readings at O_P (``raw_max_*``; "–" in results written before they existed).
    """
    rows = {(r["method"], r["task"]): r for r in res["subtasks"]}
    lines = ["| Algorithm | F_x N | F_y N | F_z N | M_x Nm | M_y Nm | M_z Nm | raw F_x / F_y / F_z N | "
             "raw M_x / M_y / M_z Nm | steps | paper F_x / F_y / F_z N, M_x / M_y / M_z Nm, steps |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for m in METHOD_ORDER:
        r = rows.get((m, task))
        if not r:
            continue
        f, mo = r["max_force_n"], r["max_moment_nm"]
        rf, rm = r.get("raw_max_force_n") or [None] * 3, r.get("raw_max_moment_nm") or [None] * 3
        p = paper.get(m)
        ptxt = f"{p[0]} / {p[1]} / {p[2]}, {p[3]} / {p[4]} / {p[5]}, {p[6]}" if p else "–"
        lines.append(f"| {LABEL[m]} | {_fmt(f[0], 3)} | {_fmt(f[1], 3)} | {_fmt(f[2], 3)} | {_fmt(mo[0], 4)} | "
                     f"{_fmt(mo[1], 4)} | {_fmt(mo[2], 4)} | {' / '.join(_fmt(v, 3) for v in rf)} | "
                     f"{' / '.join(_fmt(v, 4) for v in rm)} | {_fmt(r['mean_steps'], 1)} | {ptxt} |")
    lines.append("")
    lines.append("F, M: max of the mean-filtered wrench at O_P (the controller's signal, as the paper reports); "
                 "raw: the unfiltered readings at O_P. Sensor noise floor: `benchmarks/results/force_floor.json`.")
    return "\n".join(lines)


def table6(res: dict) -> str:
    rows = {(r["method"], r.get("group") or r["task"]): r for r in res["groups"]}
    methods = [m for m in ("fvfc-mtrl-pd", "mdrl", "dr", "fvfc-cp", "fbcc") if any(k[0] == m for k in rows)]
    lines = ["| Group | fit mm | interference force N (ours) | " + " | ".join(LABEL[m] for m in methods)
             + " | paper: force N, PD, MDRL |", "|---" * (4 + len(methods)) + "|"]
    for g, (kind, pf, ppd, pmd) in P.TABLE6.items():
        fit = res.get("group_fits_mm", {}).get(g)
        cells = [rows.get((m, g)) for m in methods]
        inter = next((c["interference_force_n"] for c in cells if c and c.get("interference_force_n")), None)
        txt = [_cell(c) if c else "–" for c in cells]
        lines.append(f"| {g} ({kind}) | {_fmt(fit, 4)} | {_fmt(inter, 2)} | " + " | ".join(txt)
                     + f" | {pf if pf else '/'}, {ppd[0]}/{ppd[1]}%, {pmd[0]}/{pmd[1]}% |")
    return "\n".join(lines)


def sweep_table(res: dict) -> str | None:
    """Success vs fit amount (the sweep figure's numbers), the failure causes beside each success rate;
    None when the results hold no sweep."""
    rows = res.get("sweep") or []
    if not rows:
        return None
    methods = [m for m in METHOD_ORDER if any(r["method"] == m for r in rows)]
    by = {(r["method"], round(r["fit_mm"], 6)): r for r in rows}
    fits = sorted({round(r["fit_mm"], 6) for r in rows})
    lines = ["| fit mm | " + " | ".join(LABEL[m] for m in methods) + " |", "|---" * (1 + len(methods)) + "|"]
    for f in fits:
        lines.append(f"| {f:.4f} | " + " | ".join(success_with_causes(by[(m, f)]) if (m, f) in by else "–"
                                                  for m in methods) + " |")
    return "\n".join(lines)


def summary_table(root: Path) -> str:
    res = load_results(Path(root))
    rows = {(r["method"], r["task"]): r for r in res["subtasks"]}
    grows = {(r["method"], r.get("group") or r["task"]): r for r in res["groups"]}
    lines = [f"{'method':<14}" + "".join(f"{t:>7}" for t in TASKS) + f"{'G1-G8':>8}  (success, {res['trials']} trials)"]
    for m in METHOD_ORDER:
        if not any((m, t) in rows for t in TASKS):
            continue
        s = "".join(f"{100 * rows[(m, t)]['success_rate']:>6.0f}%" if (m, t) in rows else f"{'–':>7}" for t in TASKS)
        g = [grows[(m, k)]["success_rate"] for k in P.TABLE6 if (m, k) in grows]
        lines.append(f"{LABEL[m]:<14}{s}{(f'{100 * np.mean(g):>7.0f}%' if g else f'{chr(8211):>8}')}")
    return "\n".join(lines)

