"""configs/robust.yaml and configs/run/robust.yaml (the robust recipe, beyond the paper): they load and
validate, every training run of the robust pipeline gets the levers, and the validation cells are none of
the cells the evaluation and the robustness report score."""

from __future__ import annotations

from fitrl.evaluation.robustness import RobustnessGrid, grid_tasks
from fitrl.pipeline.config import load_run_config, training_runs, validate_run_config
from fitrl.pipeline.jobs import pipeline_jobs
from fitrl.training.config import load_config, to_container, validate_config
from fitrl.training.validation import validation_tasks


def test_train_config_turns_the_levers_on():
    cfg = validate_config(load_config("robust"))
    assert cfg.fit.subtask_fits == "interval" and cfg.reward.margin_weight > 0 and cfg.eval.select == "validation"
    assert len(validation_tasks(to_container(cfg.eval.validation))) >= 4
    default = load_config("default")
    assert default.reward.margin_weight == 0 and default.eval.select == "mean" and not default.eval.validation


def test_validation_cells_are_not_robustness_grid_cells():
    cfg = load_config("robust")
    cells, offsets = grid_tasks(RobustnessGrid())

    def key(t):
        g = dict(t.geometry)
        if g.get("chamfer") == 1e-4:
            g.pop("chamfer")  # the training chamfer, written out in the grid
        return round(t.fit * 1e6), tuple(sorted(g.items()))

    assert not {key(t) for t in validation_tasks(to_container(cfg.eval.validation))} & {key(t) for t in cells + offsets}


def test_run_config_trains_every_run_on_the_recipe_and_reports_robustness():
    run = load_run_config("robust")
    validate_run_config(run)
    assert run.train.config == "robust" and run.evaluate.robustness.enabled
    runs = training_runs(run)
    assert set(runs) == {"mtrl", "dr"}
    for name, overrides in runs.items():
        cfg = load_config(run.train.config, overrides)
        assert cfg.reward.margin_weight == 5.0 and cfg.eval.select == "validation", name
    assert load_config(run.train.config, runs["dr"]).fit.subtask_fits == "fixed"  # DR draws over the range
    assert "eval-robustness" in [j.name for j in pipeline_jobs(run)]


def test_the_fbcc_law_run_config_puts_every_training_run_on_fbccs_law():
    run = load_run_config("robust-fbcc")
    validate_run_config(run)
    runs = training_runs(run)
    assert set(runs) == {"mtrl", "dr"}
    for name, overrides in runs.items():
        cfg = load_config(run.train.config, overrides)
        assert cfg.controller.law == "fbcc" and cfg.reward.margin_weight == 5.0, name
    assert load_config("robust").controller.law == "fvfc"  # the recipe itself stays on the FVFC
