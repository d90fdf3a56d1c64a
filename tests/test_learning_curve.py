"""benchmarks/reproduce/learning_curve.py: the MTSAC-vs-STRL efficiency measure (paper §4.2, Fig. 7) on synthetic runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.reproduce import learning_curve as lc

ROOT = Path(__file__).resolve().parents[1]


def fake_run(path: Path, tasks: list[str], algo: str, seed: int, steps: list[int], rewards: dict[str, list[float]]):
    (path / "logs").mkdir(parents=True)
    (path / "actor_meta.json").write_text(json.dumps({"train_tasks": tasks, "algo": algo, "seed": seed}))
    lines = []
    for i, s in enumerate(steps):
        lines.append(json.dumps({"step": s, "tasks": {t: {"reward": rewards[t][i], "success": rewards[t][i] / 10,
                                                          "steps": 100.0} for t in tasks}}))
    (path / "logs" / "eval.jsonl").write_text("\n".join(lines) + "\n")


def test_steps_to_fraction():
    assert lc.steps_to_fraction([0, 10, 20, 30], [-10.0, -1.0, 0.0, 0.0], 0.9, final_window=2) == 10
    assert lc.steps_to_fraction([0, 10, 20, 30], [-10.0, -2.0, -0.5, 0.0], 0.9, final_window=1) == 20
    assert lc.steps_to_fraction([0, 10], [1.0, 0.5]) is None  # no improvement: undefined
    assert lc.steps_to_fraction([0], [1.0]) is None


def test_compare_counts_strl_steps_over_all_tasks(tmp_path):
    tasks = ["T1", "T2"]
    # MTSAC: mean reward 0 -> 9 -> 10 -> 10 at total steps 0, 1000, 2000, 3000: 90 % at 1000.
    fake_run(tmp_path / "m", tasks, "mtsac", 0, [0, 1000, 2000, 3000],
             {"T1": [0, 8, 10, 10], "T2": [0, 10, 10, 10]})
    # STRL: each task reaches 90 % at its own step 1000 -> 2000 total steps (2 tasks side by side).
    fake_run(tmp_path / "s1", ["T1"], "sac", 0, [0, 500, 1000, 1500], {"T1": [0, 5, 9.5, 10]})
    fake_run(tmp_path / "s2", ["T2"], "sac", 0, [0, 500, 1000, 1500], {"T2": [0, 2, 9.5, 10]})
    out = lc.compare([str(tmp_path / "m")], [str(tmp_path / "s1"), str(tmp_path / "s2")], 0.9, 1,
                     tmp_path / "fig7.png")
    assert out["mtsac"]["steps_to_fraction"] == [1000]
    assert out["strl"]["steps_to_fraction"] == [2000]
    assert out["strl"]["steps_to_fraction_per_task"] == {"T1": [1000], "T2": [1000]}
    assert out["ratio_mtsac_over_strl"] == pytest.approx(0.5)
    assert out["mtsac"]["final_success"] == {"T1": [1.0], "T2": [1.0]}
    # mean rewards: MTSAC 0, 9, 10, 10; STRL 0, 3.5, 9.5, 10 (both final 10)
    assert out["mtsac_steps_to_strl_final"] == [2000] and out["strl_steps_to_mtsac_final"] == [3000]
    assert (tmp_path / "fig7.png").stat().st_size > 1000


def test_ratio_is_null_when_a_seed_never_improves(tmp_path):
    fake_run(tmp_path / "m", ["T1"], "mtsac", 0, [0, 10, 20], {"T1": [0, 9, 10]})
    fake_run(tmp_path / "a", ["T1"], "sac", 0, [0, 10, 20], {"T1": [0, 9, 10]})
    fake_run(tmp_path / "b", ["T1"], "sac", 1, [0, 10, 20], {"T1": [5, 1, 0]})  # ends below its start
    out = lc.compare([str(tmp_path / "m")], [str(tmp_path / "a"), str(tmp_path / "b")], 0.9, 1, tmp_path / "f.png")
    assert out["strl"]["steps_to_fraction"] == [10, None]
    assert out["ratio_mtsac_over_strl"] is None
    # STRL's final mean reward over its seeds is 5: MTSAC reaches it at step 10, STRL seed 0 too
    assert out["mtsac_steps_to_strl_final"] == [10] and out["strl_steps_to_mtsac_final"] == [20, None]


@pytest.mark.slow
def test_a_strl_learning_curve_trains_one_run_per_task(tmp_path, capsys):
    """The script's own training runs (``fitrl train`` subprocesses) work end to end on the tiny config."""
    lc.main(["--config", "tiny", "--seeds", "0", "--strl", "--out", str(tmp_path), "--result", "-",
             "tasks=[T1,T4]"])
    res = json.loads(capsys.readouterr().out)
    assert [r["task"] for r in res["runs"]] == ["T1", "T4"]
    assert sorted(res["tasks"]) == ["T1", "T4"]
    assert res["total_env_steps"] == [2 * 240]  # tiny: 240 steps per task run
    for r in res["runs"]:
        steps = [json.loads(x)["step"] for x in (Path(r["run_dir"]) / "logs" / "eval.jsonl").read_text().splitlines()]
        assert steps[0] == 0 and steps[-1] == 240  # eval.at_start: the untrained actor first
