"""docs/results.md is exactly what benchmarks/tools/results_doc.py writes from the committed result JSONs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from benchmarks import RESULTS
from benchmarks.tools import results_doc


def test_committed_page_is_regenerated_exactly() -> None:
    assert results_doc.DOC.read_text() == results_doc.render(RESULTS), (
        "docs/results.md is stale: run python -m benchmarks.tools.results_doc")
    assert results_doc.main(["--check"]) == 0


def test_page_follows_the_json(tmp_path: Path) -> None:
    for name in (results_doc.DEFAULT_RUN, results_doc.SEED_TABLE):
        shutil.copy(RESULTS / name, tmp_path / name)
    run = json.loads((tmp_path / results_doc.DEFAULT_RUN).read_text())
    run["subtasks"]["fvfc-mtrl-pd"]["T3"]["success_rate"] = 0.4325
    run["provenance"]["commit"] = "abcdef0123456789"
    (tmp_path / results_doc.DEFAULT_RUN).write_text(json.dumps(run))
    page = results_doc.render(tmp_path)
    student = next(line for line in page.splitlines() if line.startswith("| FVFC-MTRL-PD (student) |"))
    assert student.split(" | ")[3] == "43.25 %"
    assert "`benchmarks/results/default_run.json` (commit `abcdef0`" in page
    out = tmp_path / "results.md"
    assert results_doc.main(["--results", str(tmp_path), "--out", str(out), "--check"]) == 1   # not written yet
    assert results_doc.main(["--results", str(tmp_path), "--out", str(out)]) == 0
    assert results_doc.main(["--results", str(tmp_path), "--out", str(out), "--check"]) == 0
    assert out.read_text() == page


def test_missing_result_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="default_run.json"):
        results_doc.render(tmp_path)


@pytest.mark.parametrize("x, text", [(0.9775, "97.75 %"), (1.0, "100 %"), (0.0, "0 %"), (0.07500000000000001, "7.5 %"),
                                     (None, "–")])
def test_percent_format(x: float | None, text: str) -> None:
    assert results_doc.pct(x) == text


@pytest.mark.parametrize("x, text", [(-0.08250000000000002, "−8.25"), (0.01, "+1"), (0.0, "+0"), (-1e-9, "+0")])
def test_points_format(x: float, text: str) -> None:
    assert results_doc.pts(x) == text


def test_other_default_runs_side_by_side(tmp_path: Path) -> None:
    for name in (results_doc.DEFAULT_RUN, results_doc.SEED_TABLE):
        shutil.copy(RESULTS / name, tmp_path / name)
    assert "## Every default-run result" not in results_doc.render(tmp_path)     # one run: no comparison
    shutil.copy(RESULTS / results_doc.DEFAULT_RUN, tmp_path / "default_run_smooth_l1.json")
    page = results_doc.render(tmp_path).split("## Every default-run result", 1)[1].split("\n## ", 1)[0]
    assert page.count("| `benchmarks/results/default_run") == 2 and "default_run_smooth_l1.json" in page


def test_table3_over_seeds_checks_the_papers_order(tmp_path: Path) -> None:
    """The Table 3 section reads every method's success from the seeds JSON and says whether the paper's order
    FBCC < MDRL < FVFC-CP < FVFC-MTRL <= PD holds on the means (measured: it does not)."""
    for name in (results_doc.DEFAULT_RUN, results_doc.SEED_TABLE, results_doc.TABLE3_SEEDS):
        shutil.copy(RESULTS / name, tmp_path / name)
    assert "**does not hold**" in results_doc.render(tmp_path)
    d = json.loads((tmp_path / results_doc.TABLE3_SEEDS).read_text())
    order = {"fbcc": 0.1, "fvfc-cp": 0.5}
    d["baselines"] = {m: {t: v for t in ("T1", "T2", "T3", "T4")} for m, v in order.items()}
    for k, r in d["seeds"].items():
        r["mdrl"] = {t: 0.3 for t in ("T1", "T2", "T3", "T4")}
        r["teacher"] = {t: 0.7 for t in ("T1", "T2", "T3", "T4")}
        r["student"] = {t: 0.9 for t in ("T1", "T2", "T3", "T4")}
    (tmp_path / results_doc.TABLE3_SEEDS).write_text(json.dumps(d))
    page = results_doc.render(tmp_path).split("## Table 3 over seeds", 1)[1].split("\n## ", 1)[0]
    assert "**holds**" in page and "| MDRL | 30 % | 30 % | 30 % | 30 % | 30 % |" in page


def test_tables_4_5_over_seeds_follow_the_json_beside_the_papers_rows(tmp_path: Path) -> None:
    cols = {"F_x": 0.4, "F_y": 0.3, "F_z": 0.9, "M_x": 0.003, "M_y": 0.002, "M_z": 0.002, "steps": 84.5}
    mean = {m: {"T2": dict(cols), "T4": dict(cols, F_z=0.5 if m == "fvfc-mtrl-pd" else 0.9)}
            for m in ("fvfc-cp", "fvfc-mtrl", "fvfc-mtrl-pd")}
    d = {"trials_per_task": 100, "eval_seed": 777,
         "provenance": {"command": "python -m benchmarks.reproduce.seeds", "commit": "abcdef0", "date": "2026-12-24"},
         "forces": {"tables_4_5": {"cells": ["T2", "T4"], "per_seed": {"0": {}, "1": {}}, "mean": mean,
                                   "pd_lowest": {"T4": {"F_x": [0], "F_y": [], "F_z": [0, 1]}}}}}
    name = results_doc.TABLES45_FILES[0][0]
    (tmp_path / name).write_text(json.dumps(d))
    page = "\n".join(results_doc.tables_4_5(tmp_path))
    assert "T4 (paper Table 5):" in page and "T2 (paper Table 4):" in page and "2 seeds" in page
    pd_t4 = [line for line in page.splitlines() if line.startswith("| FVFC-MTRL-PD |")][1]
    assert pd_t4 == "| FVFC-MTRL-PD | 0.400 | 0.300 | 0.500 | 0.0030 | 0.0020 | 0.0020 | 84.5 |"
    assert "| FVFC-MTRL-PD (paper) | 0.182 | 0.201 | 0.202 | 0.012 | 0.01 | 0.002 | 80.1 |" in page
    assert "lowest of these methods: F_x 0; F_y none; F_z 0, 1." in page
    assert results_doc.tables_4_5(tmp_path / "nothing") == []


def test_each_cell_gets_its_own_recipe_comparison(tmp_path: Path) -> None:
    """The calibrated cell's default and robust seed tables render under their own heading, before the refit
    cell's; a cell whose robust file is absent gives nothing."""
    for _, name in results_doc.RECIPES_IMPRATIO:  # the third (FBCC's law) is optional
        if (RESULTS / name).is_file():
            shutil.copy(RESULTS / name, tmp_path / name)
    page = results_doc.recipes(tmp_path)
    assert "## The calibrated cell: the default recipe beside the robust ones" in page
    assert not any(line.startswith("## The refit cell") for line in page)  # its files are not in tmp_path
    robust = json.loads((tmp_path / results_doc.RECIPES_IMPRATIO[1][1]).read_text())
    s0 = robust["seeds"]["0"]["student"]
    row = next(line for line in page if line.startswith("| robust | 0 |"))
    assert row.split(" | ")[2] == " / ".join(f"{round(100 * s0[t])}" for t in results_doc.SUBTASKS)
    (tmp_path / results_doc.RECIPES_IMPRATIO[1][1]).unlink()
    assert results_doc.recipes(tmp_path) == []


def test_table3_groups_and_schedules_name_the_paper_row_and_the_cell(tmp_path: Path) -> None:
    """Table 3 over seeds prints the paper's Table 6 row under the measured one; each schedule file names its cell."""
    for name in ("seeds_impratio_mdrl.json", "oracle_schedule_observed_impratio.json"):
        shutil.copy(RESULTS / name, tmp_path / name)
    d = json.loads((tmp_path / "seeds_impratio_mdrl.json").read_text())
    d["student_groups"]["mean"]["G7"] = 0.555
    (tmp_path / "seeds_impratio_mdrl.json").write_text(json.dumps(d))
    page = "\n".join(results_doc.table3_seeds(tmp_path))
    rows = page.splitlines()
    pd = rows.index(next(r for r in rows if r.startswith("| FVFC-MTRL-PD | ") and "55.5 %" in r))
    assert rows[pd + 1] == "| FVFC-MTRL-PD (paper) | 100 % | 100 % | 98 % | 100 % | 96 % | 100 % | 92 % | 88 % |"
    assert "| MDRL (paper) | 76 % | 82 % | 22 % | 36 % | 52 % | 68 % | 0 % | 0 % |" in rows
    schedules = [r for r in results_doc.oracle(tmp_path) if r.startswith("| `benchmarks/results/oracle")]
    assert len(schedules) == 2 and all(r.split(" | ")[1] == "`realistic`" for r in schedules)
