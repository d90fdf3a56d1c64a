"""benchmarks/studies/learning_trend.py: early/late training-evaluation means, the rise and the late slope."""

from __future__ import annotations

import json

import pytest

from benchmarks.studies import learning_trend as lt


def _seeds_file(tmp_path, curves):
    seeds = {str(k): {"best_step": 20, "train_evals": [{"step": s, "success": {"T1": v, "T2": v}} for s, v in c]}
             for k, c in enumerate(curves)}
    path = tmp_path / "seeds_x.json"
    path.write_text(json.dumps({"config": "default", "overrides": [], "seeds": seeds}))
    return path


def test_a_flat_curve_has_no_rise_and_a_climbing_one_a_positive_late_slope(tmp_path):
    flat = [(0, 0.7), (10, 0.7), (20, 0.7), (30, 0.7), (40, 0.7)]
    climbing = [(0, 0.2), (10, 0.3), (20, 0.4), (30, 0.5), (40, 0.6)]
    out = lt.file_trend(_seeds_file(tmp_path, [flat, climbing]), early=10, late=30)
    s0, s1 = out["seeds"]["0"], out["seeds"]["1"]
    assert s0["rise"] == pytest.approx(0.0) and s0["late_slope_per_10k"] == pytest.approx(0.0, abs=1e-9)
    assert s1["early"] == pytest.approx(0.25) and s1["late"] == pytest.approx(0.55)
    assert s1["late_slope_per_10k"] == pytest.approx(0.01 * 1e4)  # 0.1 per 10 steps
    assert out["mean"]["rise"] == pytest.approx(0.15) and s1["best_step"] == 20


@pytest.mark.parametrize("argv, message", [
    (["--early", "50", "--late", "40"], "--early 50 / --late 40: give 0 <= early < late"),
    (["--early", "0", "--late", "100"], "--early 0 / --late 100: no training evaluation in a window"),
])
def test_windows_without_evaluations_are_refused_by_name(tmp_path, capsys, argv, message):
    path = _seeds_file(tmp_path, [[(0, 0.5), (10, 0.6), (20, 0.7)]])
    assert lt.main([str(path), *argv, "--result", str(tmp_path / "out.json")]) == 2
    assert message in capsys.readouterr().err and not (tmp_path / "out.json").exists()


def test_a_file_without_training_evaluations_is_refused(tmp_path, capsys):
    path = tmp_path / "seeds_y.json"
    path.write_text(json.dumps({"seeds": {"0": {"teacher": {"T1": 1.0}}}}))
    assert lt.main([str(path)]) == 2
    assert "seed 0 has no train_evals" in capsys.readouterr().err


def test_no_late_slope_without_two_evaluations_in_the_second_half(tmp_path):
    out = lt.file_trend(_seeds_file(tmp_path, [[(0, 0.4), (100, 0.6)]]), early=0, late=100)
    assert out["seeds"]["0"]["late_slope_per_10k"] is None and out["mean"]["late_slope_per_10k"] is None
    assert out["mean"]["rise"] == pytest.approx(0.2)
