"""Table 3's budget column: what each method of a ``fitrl run`` cost, read from its run folders."""

from __future__ import annotations

import json

import pytest

from fitrl.report.tables import budgets, table3


def _summary(d, steps):
    d.mkdir(parents=True)
    (d / "summary.json").write_text(json.dumps({"steps": steps}))


def test_budgets_come_from_the_run_folders(tmp_path):
    _summary(tmp_path / "mtrl", 60000)
    _summary(tmp_path / "dr", 60000)
    _summary(tmp_path / "mdrl-T1", 60000)
    _summary(tmp_path / "mdrl-T4", 30000)
    (tmp_path / "mtrl" / "student").mkdir()
    (tmp_path / "mtrl" / "student" / "distill.json").write_text(json.dumps({"samples": 60000, "dagger_rounds": 0}))
    b = budgets(tmp_path)
    assert b["fvfc-mtrl"] == "60k env steps" and b["dr"] == "60k env steps"
    assert b["mdrl"] == "60k + 30k env steps"
    assert b["fvfc-mtrl-pd"] == "60k buffer transitions, no new env steps"
    assert b["fbcc"].startswith("gain search, ") and b["fbcc"].endswith(" episodes")  # configs/gains/fbcc.yaml
    assert "fvfc-strl" not in b  # no strl run folders
    (tmp_path / "dr" / "summary.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"dr/summary\.json is not a JSON object"):
        budgets(tmp_path)  # a damaged summary is refused by name, not guessed


def test_fbccs_budget_is_that_of_the_gains_of_the_teachers_cell(tmp_path, monkeypatch):
    import fitrl.transforms.methods as methods
    from fitrl.envs.cells import cell_values

    asked = []
    real = methods.load_gains_file
    monkeypatch.setattr(methods, "load_gains_file", lambda b, cell="realistic": asked.append(cell) or real(b, cell))
    assert budgets(tmp_path)["fbcc"].startswith("gain search, ")  # no teachers: the default cell's
    (tmp_path / "mtrl").mkdir()
    (tmp_path / "mtrl" / "actor_meta.json").write_text(json.dumps(
        {"env": {"cell": "realistic-v1", "cell_values": cell_values("realistic-v1")}}))
    assert budgets(tmp_path)["fbcc"].startswith("gain search, ")
    assert asked == ["realistic", "realistic-v1"]


def test_table3_gets_the_column_only_when_asked():
    row = {"method": "fbcc", "task": "T1", "mean_reward": 1.0, "success_rate": 0.5}
    res = {"subtasks": [row]}
    assert "budget" not in table3(res)
    lines = table3(res, {"fbcc": "gain search, 10 episodes"}).splitlines()
    assert lines[0].endswith("| budget |") and lines[1].count("---") == 8
    assert lines[2].endswith("| gain search, 10 episodes |")
