"""benchmarks/seeds.py: the per-seed summary and bad input refused before any work starts."""

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "seeds.py"
spec = importlib.util.spec_from_file_location("seeds_bench", SCRIPT)
seeds = importlib.util.module_from_spec(spec)
spec.loader.exec_module(seeds)


def test_summary_counts_seeds_meeting_the_target_on_every_task():
    per = {0: {"T1": 0.96, "T2": 1.0}, 1: {"T1": 0.90, "T2": 0.99}, 2: {"T1": 0.95, "T2": 0.95}}
    s = seeds.summarise(per, 0.95)
    assert s["seeds_meeting_target"] == [0, 2] and s["n_meeting_target"] == 2 and s["n_seeds"] == 3
    assert s["min"] == {"T1": 0.90, "T2": 0.95}
    assert s["mean"]["T1"] == pytest.approx((0.96 + 0.90 + 0.95) / 3)


@pytest.mark.parametrize("argv, message", [
    (["--seeds", "0"], "--seeds=0: expected an integer >= 1"),
    (["--seeds", "-3"], "--seeds=-3: expected an integer >= 1"),
    (["--seed-list", ","], "--seed-list=',': expected comma-separated seeds"),
    (["--trials", "0"], "--trials=0: expected an integer >= 1"),
    (["--target", "1.5"], "--target=1.5: expected a number in [0.0, 1.0]"),
    (["--config", "tiny", "nope=1"], "unknown config key 'nope'"),
    (["--groups"], "--groups evaluates the student on G1-G8: give --distill too"),
])
def test_bad_input_is_refused_before_any_run_folder_is_made(tmp_path, capsys, argv, message):
    assert seeds.main([*argv, "--runs-dir", str(tmp_path / "runs"), "--result", str(tmp_path / "r.json")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "runs").exists() and not (tmp_path / "r.json").exists()
