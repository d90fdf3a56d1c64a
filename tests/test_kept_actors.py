"""eval.keep_actors: every evaluated actor on disk (actors/step_N.pt), loadable as which="step:N", so a run's
checkpoint can be chosen after training (fitrl.training.trainer.kept_step) and distilled or evaluated."""

from __future__ import annotations

import argparse
import json

import pytest
import torch

from fitrl.cli.train import run_train
from fitrl.models.saved_actor import load_actor, weights_file
from fitrl.training.kept import check_which_arg
from fitrl.training.trainer import kept_step

QUIET = {"echo": lambda *a, **k: None}


def test_weights_file_names_and_refusals():
    assert weights_file("best") == "actor_best.pt" and weights_file("final") == "actor.pt"
    assert weights_file("step:120") == "actors/step_000000000120.pt"
    for bad in ("step:", "step:-3", "step:1.5", "last", "Step:5"):
        with pytest.raises(ValueError, match=rf"^which={bad!r}: expected 'final', 'best' or 'step:N'"):
            weights_file(bad)
    with pytest.raises(argparse.ArgumentTypeError, match=r"which='step:x'"):
        check_which_arg("step:x")


@pytest.fixture(scope="module")
def kept_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("kept") / "run"
    run_train(["eval.keep_actors=true", "checkpoint.interval=0"], config="tiny", run_dir=str(run), **QUIET)
    return run


def test_every_evaluation_keeps_its_actor(kept_run):
    evals = [json.loads(x) for x in (kept_run / "logs" / "eval.jsonl").read_text().splitlines()]
    steps = [e["step"] for e in evals]
    assert len(steps) >= 2
    assert sorted(p.name for p in (kept_run / "actors").iterdir()) == [f"step_{s:012d}.pt" for s in steps]
    meta = json.loads((kept_run / "actor_meta.json").read_text())
    for e in evals:
        w = meta["weights"][f"step:{e['step']}"]
        assert w["file"] == weights_file(f"step:{e['step']}") and w["mean_success"] == e["mean_success"]
    best = meta["weights"]["best"]["step"]
    assert best == kept_step(evals, "mean")  # the replay keeps the run's own choice
    kept, _ = load_actor(kept_run, f"step:{best}")
    best_actor, _ = load_actor(kept_run, "best")
    for (k, a), (_, b) in zip(kept.state_dict().items(), best_actor.state_dict().items()):
        assert torch.equal(a, b), k
    last, _ = load_actor(kept_run, f"step:{steps[-1]}")
    final, _ = load_actor(kept_run, "final")  # the last evaluation is at the end of training
    assert all(torch.equal(a, b) for a, b in zip(last.state_dict().values(), final.state_dict().values()))


def test_a_step_that_was_not_kept_names_the_kept_ones(kept_run, tmp_path):
    steps = sorted(int(p.stem[5:]) for p in (kept_run / "actors").iterdir())
    with pytest.raises(FileNotFoundError, match=rf"the run kept the actors of steps \[{', '.join(map(str, steps))}\]"):
        load_actor(kept_run, "step:7")
    plain = tmp_path / "plain"
    run_train(["checkpoint.interval=0", "eval.interval=0"], config="tiny", run_dir=str(plain), **QUIET)
    assert not (plain / "actors").exists()
    with pytest.raises(FileNotFoundError, match=r"kept no evaluated actors \(train with eval.keep_actors=true\)"):
        load_actor(plain, "step:240")


def test_a_kept_step_teaches_a_student(kept_run):
    """``fitrl distill --teacher step:N`` labels with that evaluation's actor and records which one it was."""
    from fitrl.distillation.run import distill

    step = sorted(int(p.stem[5:]) for p in (kept_run / "actors").iterdir())[0]
    summary = distill(kept_run, out="student-early", epochs=1, batch_size=32, patience=1,
                      network={"extractor": "lstm", "lstm_hidden": 8, "lstm_layers": 1, "mlp_hidden": [16]}, teacher=f"step:{step}")
    assert summary["teacher"] == f"step:{step}"
    meta = json.loads((kept_run / "student-early" / "actor_meta.json").read_text())
    assert meta["teacher_weights"] == f"step:{step}" and meta["teacher_run"] == str(kept_run)


def test_kept_mode_names_the_weights_of_that_keys_step(kept_run):
    """``kept:MODE`` reads the run's evaluations: every mode's step, through weights that hold its actor."""
    from fitrl.training.kept import kept_steps, read_evals, resolve_which

    evals, meta = read_evals(kept_run), json.loads((kept_run / "actor_meta.json").read_text())
    steps = kept_steps(kept_run)
    assert set(steps) == {"mean", "worst_task"}  # no validation cells in this run: no validation ranking
    for mode, step in steps.items():
        assert step == kept_step(evals, mode)
        name = resolve_which(kept_run, f"kept:{mode}")
        assert meta["weights"][name]["step"] == step
    assert resolve_which(kept_run, "kept:mean") == "best"  # the run's own key: its best actor
    assert resolve_which(kept_run, "final") == "final" and resolve_which(kept_run, "step:5") == "step:5"


def test_kept_mode_refusals(kept_run, tmp_path):
    import shutil

    from fitrl.training.kept import check_which_arg, resolve_which

    with pytest.raises(ValueError, match=r"^which='kept:bogus': expected 'kept:MODE' \(MODE: mean, worst_task, validation"):
        resolve_which(kept_run, "kept:bogus")
    with pytest.raises(ValueError, match=r"trained without eval.validation cells, so it has no 'validation' ranking"):
        resolve_which(kept_run, "kept:validation")
    with pytest.raises(argparse.ArgumentTypeError, match=r"which='kept:x'"):
        check_which_arg("kept:x")
    with pytest.raises(argparse.ArgumentTypeError, match=r"which='later'.*or 'kept:MODE'"):
        check_which_arg("later")
    assert check_which_arg("kept:worst_task") == "kept:worst_task"
    # a key whose step's actor the run did not keep: named, not silently another actor
    copy = tmp_path / "copy"
    shutil.copytree(kept_run, copy, ignore=shutil.ignore_patterns("actors"))
    log = copy / "logs" / "eval.jsonl"
    record = {"step": 999, "updates": 9, "tasks": {"T1": {"success": 1.0}}, "mean_success": 2.0, "mean_reward": 0.0}
    log.write_text(log.read_text() + json.dumps(record) + "\n")
    with pytest.raises(FileNotFoundError, match=r"'mean' keeps step 999, whose actor .* did not keep \(train with "
                                                r"eval.keep_actors=true"):
        resolve_which(copy, "kept:mean")
    with pytest.raises(FileNotFoundError, match=r"eval.jsonl not found: .* is not a finished training run"):
        resolve_which(tmp_path, "kept:mean")


def test_a_kept_key_teaches_a_student_and_is_recorded(kept_run):
    from fitrl.distillation.run import distill
    from fitrl.training.kept import resolve_which

    summary = distill(kept_run, out="student-worst", epochs=1, batch_size=32, patience=1,
                      network={"extractor": "lstm", "lstm_hidden": 8, "lstm_layers": 1, "mlp_hidden": [16]},
                      teacher="kept:worst_task")
    name = resolve_which(kept_run, "kept:worst_task")
    assert summary["teacher"] == name and summary["teacher_asked"] == "kept:worst_task"
    meta = json.loads((kept_run / "student-worst" / "actor_meta.json").read_text())
    assert meta["teacher_weights"] == name and meta["teacher_asked"] == "kept:worst_task"

