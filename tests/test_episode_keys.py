"""Episodes are keyed by the task, not by its position in the evaluated list (``Task.episode_key``): a
subtask or group evaluated alone (STRL, MDRL, ``fitrl evaluate --tasks T4``, training evaluations of a
one-subtask run) replays the episodes it has among all of them, so every method's cell of one subtask is
measured on the same starts."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from fitrl.envs.tasks import FitRange, Task, batch_groups, decompose_fit_range, fit_sweep
from fitrl.envs.variation import VariationConfig
from fitrl.episodes import episode_keys
from fitrl.evaluation.evaluate import evaluate_method


def test_canonical_tasks_keep_their_position_as_key():
    """Whole lists keep the seeds they had when the key was the position (so measured tables still hold)."""
    for tasks in (decompose_fit_range(FitRange()), batch_groups(), fit_sweep(points=9)):
        assert episode_keys(tasks) == list(range(len(tasks)))
    t1, t2, t3, t4 = decompose_fit_range(FitRange())
    g = batch_groups()
    assert episode_keys([t4]) == [3] and episode_keys([t2, t4]) == [1, 3] and episode_keys([g[4]]) == [4]
    assert episode_keys([Task("a", 0.0), Task("b", 1e-5)]) == [0, 1]  # ad-hoc tasks: their position


@pytest.mark.parametrize("bad", [-1, 1.5, True, "3"])
def test_bad_episode_key_is_a_one_line_error(bad):
    with pytest.raises(ValueError) as e:
        Task("T9", 0.0, episode_key=bad)
    assert "episode_key" in str(e.value) and repr(bad) in str(e.value) and "\n" not in str(e.value)


def test_a_subtask_alone_replays_its_episodes_among_all_four():
    """Measured: the same episode seeds, starts and outcomes for T4 alone and T4 of the four (FVFC-CP)."""
    tasks, var = decompose_fit_range(FitRange()), VariationConfig.realistic()
    _, alone = evaluate_method("fvfc-cp", [tasks[3]], 2, 5, var)
    _, among = evaluate_method("fvfc-cp", tasks, 2, 5, var)
    among = [r for r in among if r.task == "T4"]
    assert [r.episode_seed for r in alone] == [r.episode_seed for r in among]
    assert [(r.success, r.steps, round(r.reward, 9)) for r in alone] == \
           [(r.success, r.steps, round(r.reward, 9)) for r in among]
    # and not T1's episodes, as when the key was the position in the list
    assert {r.episode_seed for r in alone}.isdisjoint(r.episode_seed for r in evaluate_method(
        "fvfc-cp", [tasks[0]], 2, 5, var)[1])


def test_validation_cells_have_the_same_episodes_in_one_subtask_and_four_subtask_runs(monkeypatch):
    """``EvalRunner`` seeds validation cell i with ``fit.n_subtasks + i``, whatever the run's task count."""
    from fitrl.training import evaluator
    from fitrl.training.config import load_config, validate_config
    from fitrl.training.factory import make_task_setup

    seen: list[list[int]] = []

    def fake_run(env, pol, seeds, slots, tasks, trials):
        seen[-1].extend(seeds)
        return []

    monkeypatch.setattr(evaluator, "run_episodes", fake_run)
    monkeypatch.setattr(evaluator, "summarise", lambda *a, **k: SimpleNamespace(
        success_rate=0.0, mean_reward=0.0, mean_steps=None))
    cell = "eval.validation=[{fit_mm: -0.045, chamfer_mm: 0.05}, {fit_mm: 0.047}]"
    for overrides in (["algo=mtsac"], ["algo=sac", "task=T4"], ["algo=sac", "task=T1"]):
        cfg = validate_config(load_config("tiny", [cell, "eval.trials=3", *overrides]))
        runner = evaluator.EvalRunner(cfg, {}, make_task_setup(cfg), actor=None)
        monkeypatch.setattr(runner, "_validation_env", lambda *a: None)
        seen.append([])
        runner._validate(pol=None)
    assert len(seen[0]) == 6 and seen[0] == seen[1] == seen[2]
