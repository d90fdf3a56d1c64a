"""Checkpoint selection on synthetic validation cells (eval.validation, eval.select=validation;
fitrl.training.validation): the cells' checks, the subtask a task-encoded actor is told, the selection key,
and a tiny run that evaluates and logs them."""

from __future__ import annotations

import json

import pytest
import torch

from fitrl.cli.train import run_train
from fitrl.envs.tasks import FitRange, decompose_fit_range
from fitrl.training.config import ConfigError, load_config, validate_config
from fitrl.training.trainer import selection_key
from fitrl.training.validation import encoded_index, encoded_tasks, validation_tasks

QUIET = {"echo": lambda *a, **k: None}


def test_cells_become_tasks():
    a, b, c = validation_tasks([{"fit_mm": -0.045, "chamfer_mm": 0.05}, {"fit_mm": 0.025, "deform_um": 20},
                                {"fit_mm": -0.02, "chamfer_mm": 0, "edge_break_um": 0}])
    assert (a.name, a.fit, a.geometry) == ("V1", -4.5e-5, {"chamfer": 5e-5})
    assert b.geometry == {"deform": "bulge", "deform_size": 2e-5}
    assert c.geometry == {"chamfer": 0.0, "hole_edge_break": 0.0}
    assert a.max_offset == 3e-4 and a.max_tilt_deg == 0.5  # the paper's start errors


@pytest.mark.parametrize("cell, match", [
    ({"fit_mm": -0.03124}, "equal to evaluation group G3"),
    ({"fit_mm": -0.06653}, "equal to evaluation group G6"),
    ({"fit_mm": -0.02991, "chamfer_mm": 0}, "equal to evaluation group G7"),
    ({"fit_mm": -0.027528, "deform_um": 39.87}, "equal to evaluation group G8"),
    ({"fit_mm": 0.03}, r"equal to fit-sweep point f\+0\.030"),
    ({"fit_mm": -0.05, "chamfer_mm": 0.1}, r"equal to fit-sweep point f-0\.050"),
    ({"fit_mm": 0.3}, r"fit_mm=0\.3: expected a number in"),
    ({"fit_mm": 0.01, "chamfer_mm": -1}, r"chamfer_mm=-1: expected a number in \[0"),
    ({"fit_mm": 0.01, "deform_um": 0}, r"deform_um=0: expected a number in \(0"),
    ({"fit_mm": 0.01, "edge_break_um": 10}, "give chamfer_mm: 0 too"),
    ({"fit": 0.01}, "fit_mm required"),
])
def test_bad_or_forbidden_cells(cell, match):
    with pytest.raises(ValueError, match=match) as e:
        validation_tasks([cell])
    assert "\n" not in str(e.value) and "eval.validation[0]" in str(e.value)


def test_near_but_not_equal_cells_pass():
    # 2 µm off G3, G7's fit with a sharp hole edge, a sweep fit on a smaller chamfer
    validation_tasks([{"fit_mm": -0.0292}, {"fit_mm": -0.02991, "chamfer_mm": 0, "edge_break_um": 0},
                      {"fit_mm": 0.03, "chamfer_mm": 0.05}])
    with pytest.raises(ValueError, match=r"the same cell as V1"):
        validation_tasks([{"fit_mm": 0.015}, {"fit_mm": 0.015}])


def test_config_rules():
    with pytest.raises(ConfigError, match=r"^eval\.validation\[0\]=.*equal to evaluation group G3"):
        validate_config(load_config("tiny", ["eval.validation=[{fit_mm: -0.03124}]"]))
    with pytest.raises(ConfigError, match=r"eval\.select='validation' ranks actors"):
        validate_config(load_config("tiny", ["eval.select=validation"]))
    cfg = validate_config(load_config("tiny", ["eval.validation=[{fit_mm: -0.045, chamfer_mm: 0.05}]",
                                               "eval.select=validation"]))
    assert list(cfg.eval.validation) == [{"fit_mm": -0.045, "chamfer_mm": 0.05}]


def test_encoded_subtask():
    train = decompose_fit_range(FitRange())  # T1 [-0.04, -0.02] … T4 [0.02, 0.04] mm
    v = validation_tasks([{"fit_mm": -0.045}, {"fit_mm": -0.015, "chamfer_mm": 0.05}, {"fit_mm": 0.047}])
    assert [encoded_index(t, train) for t in v] == [0, 1, 3]
    tasks, k = encoded_tasks(v[1], train)
    assert k == 1 and [t.name for t in tasks] == ["T1", "T2", "T3", "T4"]
    assert tasks[1].fit == v[1].fit and tasks[1].geometry == {"chamfer": 5e-5} and tasks[0] == train[0]


def test_selection_key_validation():
    r = {"tasks": {"T1": {"success": 1.0, "reward": 9.0}, "T2": {"success": 1.0, "reward": 9.0}},
         "mean_success": 1.0, "mean_reward": 9.0,
         "validation": {"V1": {"success": 0.0, "reward": 0.0}, "V2": {"success": 1.0, "reward": 6.0}}}
    weaker = {**r, "tasks": {"T1": {"success": 0.5, "reward": 5.0}, "T2": {"success": 1.0, "reward": 9.0}},
              "mean_success": 0.75, "mean_reward": 7.0,
              "validation": {"V1": {"success": 1.0, "reward": 6.0}, "V2": {"success": 1.0, "reward": 6.0}}}
    assert selection_key(r, "validation") == (0.75, 0.0, 6.0)
    assert selection_key(weaker, "validation") > selection_key(r, "validation")  # mean selection says otherwise
    assert selection_key(weaker, "mean") < selection_key(r, "mean")
    with pytest.raises(ValueError, match="needs eval.validation cells"):
        selection_key({"tasks": {}, "mean_success": 0, "mean_reward": 0}, "validation")


def test_selection_key_validation_worst_ranks_the_weakest_cell_first():
    """Seed 4 of the FBCC-law recipe in the calibrated cell: step 15008 (mean 0.835 over the 10 cells, weakest
    validation cell 0.25) beat step 50000 (0.805, weakest 0.55) on ``validation``; ``validation_worst`` keeps
    step 50000's actor."""
    def res(tasks, val):
        return {"tasks": {f"T{i + 1}": {"success": x, "reward": 1.0} for i, x in enumerate(tasks)},
                "validation": {f"V{i + 1}": {"success": x, "reward": 1.0} for i, x in enumerate(val)}}
    early = res([0.95, 0.95, 0.95, 0.9], [0.7, 1.0, 0.85, 0.9, 0.9, 0.25])
    late = res([0.95, 0.8, 0.95, 0.7], [0.75, 0.9, 0.65, 0.9, 0.9, 0.55])
    assert selection_key(early, "validation") > selection_key(late, "validation")
    assert selection_key(late, "validation_worst") > selection_key(early, "validation_worst")
    assert selection_key(late, "validation_worst") == pytest.approx((0.55, 0.805, 1.0))
    with pytest.raises(ValueError, match="needs eval.validation cells"):
        selection_key({"tasks": {}, "mean_success": 0, "mean_reward": 0}, "validation_worst")
    with pytest.raises(ConfigError, match=r"eval\.select='validation_worst' ranks actors"):
        validate_config(load_config("tiny", ["eval.select=validation_worst"]))


def test_tiny_run_evaluates_and_logs_the_cells(tmp_path):
    run = tmp_path / "val"
    run_train(["eval.interval=0", "checkpoint.interval=0", "total_steps=64", "eval.select=validation",
               "eval.validation=[{fit_mm: -0.045, chamfer_mm: 0.05}, {fit_mm: 0.015, chamfer_mm: 0}]"],
              config="tiny", run_dir=str(run), **QUIET)
    (rec,) = [json.loads(x) for x in (run / "logs" / "eval.jsonl").read_text().splitlines()]
    assert set(rec["validation"]) == {"V1", "V2"} and set(rec["tasks"]) == {"T1", "T2"}
    assert rec["validation"]["V1"]["fit_mm"] == pytest.approx(-0.045)
    assert rec["validation"]["V2"]["geometry"] == {"chamfer": 0.0}
    assert 0.0 <= rec["validation_mean_success"] <= 1.0
    from fitrl.training.metrics import eval_scalars

    m = eval_scalars(rec, "eval")
    assert m["eval/success_V1"] == rec["validation"]["V1"]["success"] and "eval/validation_mean_success" in m
    best = torch.load(run / "checkpoints" / "best.pt", weights_only=False)
    assert best["eval"]["validation"] == rec["validation"]  # the kept actor's evaluation holds the cells


def test_validation_trials_sets_the_episodes_per_cell(tmp_path, monkeypatch):
    """eval.validation_trials runs that many episodes per cell (the tasks keep eval.trials), on the cell's own
    episode seeds, so a larger count runs a smaller one's episodes first; 0 is refused, naming the value."""
    import fitrl.training.evaluator as evaluator
    from fitrl.episodes import episode_seed

    seen: list[list[int]] = []

    def counting(env, pol, seeds, *args, **kwargs):
        seen.append(list(seeds))
        return real(env, pol, seeds, *args, **kwargs)

    real = evaluator.run_episodes
    monkeypatch.setattr(evaluator, "run_episodes", counting)
    run_train(["eval.interval=0", "checkpoint.interval=0", "total_steps=64", "eval.trials=1",
               "eval.validation_trials=3", "eval.select=validation",
               "eval.validation=[{fit_mm: -0.045, chamfer_mm: 0.05}, {fit_mm: 0.015, chamfer_mm: 0}]"],
              config="tiny", run_dir=str(tmp_path / "v3"), **QUIET)
    cfg = load_config("tiny")
    first = int(cfg.fit.n_subtasks)
    want = [[episode_seed(int(cfg.eval.seed), first + i, k) for k in range(3)] for i in range(2)]
    assert seen == want  # the tasks' episodes go through evaluate_tasks, one each
    (rec,) = [json.loads(x) for x in (tmp_path / "v3" / "logs" / "eval.jsonl").read_text().splitlines()]
    assert all(c["success"] * 3 == pytest.approx(round(c["success"] * 3)) for c in rec["validation"].values())
    with pytest.raises(ConfigError, match=r"^eval\.validation_trials=0: expected an integer >= 1"):
        validate_config(load_config("tiny", ["eval.validation_trials=0"]))


def test_a_checkpoint_written_before_new_keys_resumes():
    """A checkpoint's config without keys added since (eval.validation, reward.*, env.hole_chamfer_draw_mm)
    matches today's config with those keys at their defaults; a changed value still does not."""
    import fitrl
    from fitrl.training.checkpoint import check_compatible
    from fitrl.training.config import config_hash, to_container

    now = to_container(load_config("tiny"))
    old = {k: (dict(v) if isinstance(v, dict) else v) for k, v in now.items()}
    del old["reward"]
    old["env"] = {k: v for k, v in old["env"].items() if k != "hole_chamfer_draw_mm"}
    state = {"fitrl_version": fitrl.__version__, "config_hash": config_hash(old), "config": old}
    assert config_hash(old) != config_hash(now)
    check_compatible(state, now)
    changed = to_container(load_config("tiny", ["reward.margin_weight=1.0"]))
    with pytest.raises(ConfigError, match="another config"):
        check_compatible(state, changed)
