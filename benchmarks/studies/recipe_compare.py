"""Training recipes side by side over seeds, against DR taken from the files that trained it on equal terms.

Reads ``benchmarks/reproduce/seeds.py`` result JSONs: each ``--recipe LABEL=FILE`` gives a recipe's students
(``--distill --groups --sweep-points``), each ``--dr FILE`` a file whose seeds hold DR (``--dr``). A seed's DR is
taken from the last ``--dr`` file that has it, so a later DR run (e.g. selected on more validation episodes)
replaces an earlier one seed by seed. Per recipe and seed: the step of the distilled teacher (the file's
``--which``), the student's T1–T4 mean, G1–G8 and their mean, the fit sweep's lowest point, the training seconds,
and PD − DR over G1–G8 and over the sweep (:func:`benchmarks.reproduce.seeds.margins`: the mean over cells of the
differences) with the file DR came from; per recipe the mean, min and max over seeds and the seeds where
PD − DR > 0; and each recipe minus the first one per seed (G1–G8 mean, T1–T4 mean, sweep lowest). No training or
evaluation is run.

Prints one JSON object and writes it with its ``provenance`` to ``--result`` (``-``: print only)::

    python -m benchmarks.studies.recipe_compare \\
        --recipe fbcc-v100=benchmarks/results/seeds_robust_fbcc_v100_impratio.json \\
        --recipe fbcc-v100-ln=benchmarks/results/seeds_robust_fbcc_v100_ln_impratio.json \\
        --recipe fbcc-v100-ln-vworst=benchmarks/results/seeds_robust_fbcc_v100_ln_vworst_impratio.json \\
        --dr benchmarks/results/seeds_robust_fbcc_impratio.json --dr benchmarks/results/seeds_robust_fbcc_v100_dr_impratio.json \\
        --dr benchmarks/results/seeds_robust_fbcc_v100_dr01_impratio.json --dr benchmarks/results/seeds_robust_fbcc_v100_dr2_impratio.json \\
        --result benchmarks/results/recipe_compare_fbcc_v100_impratio.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from benchmarks.reproduce.seeds import margins
from fitrl.common.provenance import write_and_print

SUBTASKS = ("T1", "T2", "T3", "T4")
GROUPS = tuple(f"G{i}" for i in range(1, 9))


def _mean(xs) -> float:
    xs = list(xs)
    return float(sum(xs) / len(xs))


def teacher_step(seed: dict, which: str = "best") -> int | None:
    """The step of the teacher a seeds.py call distilled: ``best_step``, the run's last step (``final``) or the
    step ``kept:MODE`` names (``kept_by``).

    >>> teacher_step({"best_step": 5, "steps": 9, "kept_by": {"mean": 7}}, "kept:mean")
    7
    """
    if which == "final":
        return seed.get("steps")
    if str(which).startswith("kept:"):
        return seed["kept_by"][which.partition(":")[2]]
    return seed.get("best_step")


def student_row(seed: dict, which: str = "best") -> dict:
    """One seed's student in a seeds.py result: T1–T4, G1–G8, the sweep's lowest point, its teacher's step
    (:func:`teacher_step`), the training seconds.

    >>> r = student_row({"best_step": 5, "train_seconds": 9.0, "student": {t: 1.0 for t in SUBTASKS},
    ...                  "student_groups": {g: 0.5 for g in GROUPS}, "student_sweep": {"f-0.040": 0.8, "f+0.000": 0.9}})
    >>> r["t_mean"], r["g_mean"], r["sweep_lowest"], r["sweep_lowest_at"], r["kept_step"]
    (1.0, 0.5, 0.8, 'f-0.040', 5)
    """
    missing = [k for k in ("student", "student_groups", "student_sweep") if k not in seed]
    if missing:
        raise ValueError(f"a seed without {', '.join(missing)}: run seeds.py with --distill --groups --sweep-points")
    sweep = seed["student_sweep"]
    low = min(sweep, key=sweep.get)
    return {"kept_step": teacher_step(seed, which), "train_seconds": seed.get("train_seconds"),
            "t_mean": _mean(seed["student"][t] for t in SUBTASKS),
            "groups": {g: seed["student_groups"][g] for g in GROUPS},
            "g_mean": _mean(seed["student_groups"][g] for g in GROUPS),
            "sweep_lowest": sweep[low], "sweep_lowest_at": low}


def dr_by_seed(files: list[Path]) -> dict[str, dict]:
    """Each seed's DR groups and sweep from the last file in ``files`` that trained DR for it, with that file."""
    out: dict[str, dict] = {}
    for f in files:
        d = json.loads(f.read_text())
        for s, r in d["seeds"].items():
            if "dr_groups" in r and "dr_sweep" in r:
                out[s] = {"groups": r["dr_groups"], "sweep": r["dr_sweep"], "file": f.name}
    return out


def spread(values: dict[str, float]) -> dict:
    vs = list(values.values())
    return {"per_seed": values, "mean": _mean(vs), "min": min(vs), "max": max(vs)}


def compare(recipes: list[tuple[str, Path]], dr_files: list[Path]) -> dict:
    """The comparison the module docstring describes."""
    dr = dr_by_seed(dr_files)
    out: dict = {"recipes": {}, "dr_from": {s: v["file"] for s, v in sorted(dr.items())}}
    for label, f in recipes:
        d = json.loads(f.read_text())
        rows = {s: student_row(r, d.get("which", "best")) for s, r in sorted(d["seeds"].items())}
        pd_g = {s: d["seeds"][s]["student_groups"] for s in rows if s in dr}
        pd_s = {s: d["seeds"][s]["student_sweep"] for s in rows if s in dr}
        rec = {"file": f.name, "which": d.get("which", "best"), "command": d.get("provenance", {}).get("command"), "seeds": rows,
               "g_mean": spread({s: r["g_mean"] for s, r in rows.items()}),
               "t_mean": spread({s: r["t_mean"] for s, r in rows.items()}),
               "sweep_lowest": spread({s: r["sweep_lowest"] for s, r in rows.items()})}
        if pd_g:
            rec["pd_minus_dr"] = {
                "groups": margins(pd_g, {s: dr[s]["groups"] for s in pd_g}),
                "sweep": margins(pd_s, {s: dr[s]["sweep"] for s in pd_s}),
                "seeds_without_dr": sorted(set(rows) - set(pd_g))}
        out["recipes"][label] = rec
    first, *others = list(out["recipes"])
    base = out["recipes"][first]["seeds"]
    out["minus_first"] = {label: {
        key: spread({s: r[key] - base[s][key] for s, r in out["recipes"][label]["seeds"].items() if s in base})
        for key in ("g_mean", "t_mean", "sweep_lowest")} for label in others}
    return out


def _recipe(text: str) -> tuple[str, Path]:
    label, sep, f = text.partition("=")
    if not sep or not label or not Path(f).is_file():
        raise argparse.ArgumentTypeError(f"--recipe {text!r}: expected LABEL=FILE with FILE an existing seeds.py result")
    return label, Path(f)


def _file(text: str) -> Path:
    if not Path(text).is_file():
        raise argparse.ArgumentTypeError(f"--dr {text!r}: no such file")
    return Path(text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--recipe", type=_recipe, action="append", required=True, help="LABEL=FILE (seeds.py result)")
    p.add_argument("--dr", type=_file, action="append", default=[], help="a seeds.py result with --dr (later wins)")
    p.add_argument("--result", default="-", help="output JSON (-: print only)")
    args = p.parse_args(argv)
    if len({label for label, _ in args.recipe}) != len(args.recipe):
        p.error(f"--recipe labels must differ: {[label for label, _ in args.recipe]}")
    try:
        result = compare(args.recipe, args.dr)
    except (ValueError, KeyError) as e:
        print(f"recipe_compare.py: error: {e}", file=sys.stderr)
        return 2
    write_and_print(args.result, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
