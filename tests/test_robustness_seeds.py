"""benchmarks/reproduce/robustness_seeds.py: the per-seed grid checks, and bad input refused before any episode."""

from __future__ import annotations

import pytest

from benchmarks.reproduce import robustness_seeds as rs


def rows(*success):
    return {"rows": [{"success_rate": s} for s in success]}


def test_a_relative_and_an_absolute_runs_dir_name_the_same_cached_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    relative = rs.config_root("runs/seeds", "configs/robust.yaml")
    assert relative == rs.config_root(tmp_path / "runs" / "seeds", "robust")
    assert relative.is_absolute() and relative.name == "robust"


def test_below_base_misses_and_margin_are_counted_per_cell():
    c = rs.compare(rows(0.95, 0.88, 0.5, 0.3), rows(0.9, 0.95, 0.4, 0.2), rows(0.95, 0.9, 0.6, 0.1),
                   ["a", "b", "c", "d"])
    # equal to k̂ is not below it; 0.88 < 0.9 is, and k̂ reached 90 % there
    assert [m["cell"] for m in c["below_base"]] == ["b", "c"]
    assert [m["cell"] for m in c["misses_90"]] == ["b"]  # c and d: neither k̂ nor DR reached 90 %
    assert c["pd_minus_dr"]["mean"] == pytest.approx((0.05 - 0.07 + 0.1 + 0.1) / 4)
    assert c["pd_minus_dr"]["min"] == pytest.approx(-0.07)


def test_a_cell_dr_alone_reaches_is_a_miss():
    c = rs.compare(rows(0.8), rows(0.9), rows(0.5), ["a"])
    assert c["misses_90"] == [{"cell": "a", "success": 0.8, "base": 0.5, "dr": 0.9}]


def test_without_dr_the_90_check_is_on_k_hat_alone():
    c = rs.compare(rows(0.8, 0.85), None, rows(0.9, 0.5), ["a", "b"])
    assert c["misses_90"] == [{"cell": "a", "success": 0.8, "base": 0.9, "dr": None}]
    assert [m["cell"] for m in c["below_base"]] == ["a"] and c["pd_minus_dr"] is None


@pytest.mark.parametrize("argv, message", [
    (["--runs-dir", "x", "--trials", "0"], "--trials"),
    (["--runs-dir", "x", "--seed-list", "a"], "--seed-list='a'"),
    (["--runs-dir", "x", "--seed-list", ","], "no seed"),
    (["--runs-dir", "/nonexistent/runs"], "has no actor_meta.json"),
    (["--runs-dir", "/nonexistent/runs", "--no-dr"], "student-buffer has no actor_meta.json"),
])
def test_bad_input_is_one_line_naming_the_value(argv, message, capsys):
    with pytest.raises((SystemExit, ValueError)) as e:
        rs.main(argv)
    assert message in str(e.value)
