"""benchmarks/reproduce/seeds.py: the per-seed summary and bad input refused before any work starts."""

import argparse
import json

import pytest

from benchmarks.reproduce import seeds


def planned_jobs(monkeypatch, argv: list[str]) -> list:
    """The jobs ``seeds.main(argv)`` plans, stopped before any runs (and before the results are read)."""
    planned = []

    def plan_only(jobs, **kw):
        planned.extend(jobs)
        raise SystemExit(0)

    monkeypatch.setattr(seeds, "run_jobs", plan_only)
    with pytest.raises(SystemExit):
        seeds.main(argv)
    return planned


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


@pytest.mark.parametrize("argv, message", [
    (["--distill", "--sweep-points", "1"], "--sweep-points=1: expected an integer >= 2"),
    (["--sweep-points", "9"], "--sweep-points evaluates the student on the fit sweep: give --distill too"),
    (["--dr"], "--dr compares domain randomisation with the student: give --distill too"),
    (["--mdrl"], "--mdrl compares MDRL with the student: give --distill too"),
    (["--distill", "--mdrl", "--which", "final"], "--mdrl with --which='final'"),
    (["--distill", "--mdrl", "--which", "kept:mean"], "--mdrl with --which='kept:mean'"),
    (["--baselines"], "--baselines compares the constant baselines with the student: give --distill too"),
    (["--dagger-rounds", "2"], "--dagger-rounds 2 refines the distilled student: give --distill too"),
    (["--distill", "--dagger-rounds", "-1"], "--dagger-rounds -1 / --dagger-episodes 25: give rounds >= 0"),
    (["--distill", "--dagger-rounds", "1", "--dagger-episodes", "0"], "--dagger-episodes 0: give rounds >= 0"),
])
def test_sweep_and_dr_options_are_checked_before_any_work(tmp_path, capsys, argv, message):
    assert seeds.main([*argv, "--runs-dir", str(tmp_path / "runs"), "--result", str(tmp_path / "r.json")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "runs").exists() and not (tmp_path / "r.json").exists()


def test_margins_give_pd_minus_dr_per_seed_and_their_spread():
    pd = {0: {"G1": 1.0, "G2": 0.8}, 1: {"G1": 0.9, "G2": 0.9}}
    dr = {0: {"G1": 0.9, "G2": 0.9}, 1: {"G1": 1.0, "G2": 1.0}}
    m = seeds.margins(pd, dr)
    assert m["per_seed"]["0"] == {"mean": pytest.approx(0.0), "min": pytest.approx(-0.1)}
    assert m["per_seed"]["1"]["mean"] == pytest.approx(-0.1)
    assert m["min"] == pytest.approx(-0.1) and m["max"] == pytest.approx(0.0)
    assert m["seeds_pd_better"] == []


def _row(task, fx, fy, fz, m):
    return {"task": task, "max_force_n": [fx, fy, fz], "max_moment_nm": [m, m, None if m is None else 2 * m]}


def test_force_means_average_the_axes_over_the_cells():
    rows = [_row("T1", 0.2, 0.4, 3.0, 0.01), _row("T2", 0.4, 0.6, 1.0, 0.02), _row("G7", 9.0, 9.0, 9.0, 9.0)]
    f = seeds.force_means(rows, ["T1", "T2"])
    assert f["lateral_n"] == pytest.approx(0.4) and f["axial_n"] == pytest.approx(2.0)
    assert f["moment_nm"] == pytest.approx((0.01 + 0.01 + 0.02 + 0.02 + 0.02 + 0.04) / 6)
    assert seeds.force_means([_row("T1", None, None, None, None)], ["T1"])["lateral_n"] is None
    with pytest.raises(ValueError, match=r"no rows for cells \['T3'\]"):
        seeds.force_means(rows, ["T3"])


def test_force_comparison_names_the_seeds_where_pd_is_lowest_and_pd_minus_dr():
    f = lambda lat, mom: {"lateral_n": lat, "axial_n": 1.0, "moment_nm": mom}  # noqa: E731
    per = {0: {"fvfc-mtrl-pd": f(0.2, 0.005), "dr": f(0.3, 0.004), "fvfc-cp": f(0.4, 0.006)},
           1: {"fvfc-mtrl-pd": f(0.5, 0.003), "dr": f(0.3, 0.004), "fvfc-cp": f(None, None)}}
    c = seeds.force_comparison(per)
    assert c["seeds_pd_lowest"]["lateral_n"] == [0] and c["seeds_pd_lowest"]["moment_nm"] == [1]
    assert c["seeds_pd_lowest"]["axial_n"] == [0, 1]  # ties count as lowest
    d = c["pd_minus_dr"]["lateral_n"]
    assert d["per_seed"] == {"0": pytest.approx(-0.1), "1": pytest.approx(0.2)}
    assert d["min"] == pytest.approx(-0.1) and d["max"] == pytest.approx(0.2) and d["mean"] == pytest.approx(0.05)
    assert seeds.force_comparison({0: {"fvfc-mtrl-pd": f(0.2, 0.005)}})["pd_minus_dr"] is None


def test_table_comparison_gives_each_column_over_seeds_and_where_pd_is_lowest():
    def t(fx, fz, mx=0.01, steps=90.0):
        return {"F_x": fx, "F_y": 0.2, "F_z": fz, "M_x": mx, "M_y": 0.01, "M_z": 0.001, "steps": steps}

    tables = {0: {"fvfc-mtrl-pd": {"T2": t(0.8, 3.0), "T4": t(0.3, 0.4)},
                  "fvfc-cp": {"T2": t(0.4, 3.5), "T4": t(0.4, 0.8)}},
              1: {"fvfc-mtrl-pd": {"T2": t(0.3, 3.0, mx=None), "T4": t(0.5, 0.6)},
                  "fvfc-cp": {"T2": t(0.4, 3.5), "T4": t(0.4, 0.6)}}}
    c = seeds.table_comparison(tables)
    assert c["mean"]["fvfc-mtrl-pd"]["T4"]["F_z"] == pytest.approx(0.5)
    assert c["mean"]["fvfc-mtrl-pd"]["T2"]["M_x"] is None  # a seed without a value: no mean
    assert c["pd_lowest"]["T4"] == {"F_x": [0], "F_y": [0, 1], "F_z": [0, 1]}  # ties count as lowest
    assert c["pd_lowest"]["T2"]["F_x"] == [1] and c["pd_lowest"]["T2"]["M_x"] == [0]
    assert set(c["pd_lowest"]) == {"T2", "T4"} and set(c["pd_lowest"]["T2"]) == set(seeds.COMPLIANCE_COLUMNS["T2"])
    assert seeds.table_comparison({0: {"fvfc-cp": {"T4": t(0.4, 0.8)}}})["pd_lowest"] is None


def test_dr_runs_get_exactly_the_training_fitrl_run_gives_dr():
    from fitrl.pipeline.config import load_run_config, training_runs

    assert seeds.dr_training("default", [], 3) == training_runs(load_run_config("default", ["seed=3"]))["dr"]
    assert seeds.dr_training("default", ["utd=0.5"], 1)[0] == "utd=0.5"
    # the teachers' subtask fits are not DR's (it draws over the whole range): a valid DR run
    from fitrl.training.config import load_config, validate_config

    dr = validate_config(load_config("default", seeds.dr_training("default", ["fit.subtask_fits=interval"], 1)))
    assert dr.algo == "dr" and dr.fit.subtask_fits == "fixed"


def test_an_evaluation_is_reused_only_with_the_same_settings_and_actor(tmp_path):
    import json
    import os

    run = tmp_path / "run"
    run.mkdir()
    (run / "actor_meta.json").write_text("{}")
    out = tmp_path / "eval.json"
    params = seeds.eval_params(100, 777, "best", True, 9)
    assert not seeds.reusable(out, params, run)  # not there
    out.write_text(json.dumps({**params, "success": {}}))
    assert seeds.reusable(out, params, run)
    assert not seeds.reusable(out, seeds.eval_params(50, 777, "best", True, 9), run)  # other trials
    assert not seeds.reusable(out, seeds.eval_params(100, 777, "best", True, 0), run)  # other cells
    old = out.stat().st_mtime - 10
    os.utime(out, (old, old))
    assert not seeds.reusable(out, params, run)  # the actor is newer than the evaluation
    out.write_text("{not json")
    assert not seeds.reusable(out, params, run)  # damaged


def test_training_record_reads_the_best_step_and_every_training_evaluation(tmp_path):
    import json

    from fitrl.training.run import run_train

    run = tmp_path / "tiny"
    run_train(["eval.select=validation", "eval.validation=[{fit_mm: -0.045, chamfer_mm: 0.05}]"], config="tiny",
              run_dir=str(run), echo=lambda *a, **k: None)
    rec = seeds.training_record(run)
    evals = [json.loads(x) for x in (run / "logs" / "eval.jsonl").read_text().splitlines()]
    assert [e["step"] for e in rec["train_evals"]] == [e["step"] for e in evals] and evals
    assert rec["train_evals"][0]["success"] == {t: v["success"] for t, v in evals[0]["tasks"].items()}
    assert rec["train_evals"][0]["validation"] == {"V1": evals[0]["validation"]["V1"]["success"]}
    meta = json.loads((run / "actor_meta.json").read_text())
    assert rec["best_step"] == meta["weights"]["best"]["step"] in [e["step"] for e in evals]
    kept = next(e for e in evals if e["step"] == rec["best_step"])
    assert rec["best_key"][1] == kept["validation"]["V1"]["success"]  # the key's weakest validation cell
    assert rec["steps"] == json.loads((run / "summary.json").read_text())["steps"]
    assert set(rec["kept_by"]) == {"mean", "worst_task", "validation", "validation_worst"}
    assert rec["kept_by"]["validation"] == rec["best_step"]  # the replay keeps the step the run kept
    res = seeds.evaluate_one(run, "fvfc-mtrl", 1, 5, "kept:validation", tmp_path / "kept.json")
    assert res["which"] == "kept:validation" and res["weights"] == "best"  # the run's own key: its best actor
    assert json.loads((tmp_path / "kept.json").read_text())["weights"] == "best"


@pytest.mark.parametrize("which, tag", [("best", ""), ("final", "-final"),
                                        ("kept:validation_worst", "-kept-validation_worst")])
def test_the_final_actor_gets_files_of_its_own(tmp_path, monkeypatch, which, tag):
    """--which final (or kept:MODE, another key's step) evaluates and distils that actor into its own files,
    beside best's; the distillation resolves the key when the training has finished."""
    planned = planned_jobs(monkeypatch, ["--config", "tiny", "--seed-list", "3", "--distill", "--which", which,
                                         "--runs-dir", str(tmp_path / "runs"), "--result", "-"])
    by_name = {j.name: j for j in planned}
    assert sorted(by_name) == sorted(["train-3", f"eval{tag}-3", f"distill{tag}-3", f"eval-student{tag}-3"])
    distill = [str(c) for c in by_name[f"distill{tag}-3"].argv]
    assert distill[distill.index("--teacher") + 1] == which
    assert distill[distill.index("--out") + 1].endswith(f"seed3/student-buffer{tag}")
    assert str(by_name[f"eval{tag}-3"].argv[-1]).endswith(f"eval{tag}-3.json")
    assert by_name[f"eval-student{tag}-3"].deps == (f"distill{tag}-3",)


def test_a_dagger_student_gets_a_folder_and_files_of_its_own(tmp_path, monkeypatch):
    """--dagger-rounds N distils into seedK/student-daggerN with N rounds, so it sits beside the buffer-only one."""
    planned = planned_jobs(monkeypatch, ["--config", "tiny", "--seed-list", "3", "--distill", "--dagger-rounds", "2",
                                         "--dagger-episodes", "5", "--runs-dir", str(tmp_path / "runs"),
                                         "--result", "-"])
    by_name = {j.name: j for j in planned}
    assert sorted(by_name) == sorted(["train-3", "eval-3", "distill-dagger2-3", "eval-student-dagger2-3"])
    distill = [str(c) for c in by_name["distill-dagger2-3"].argv]
    assert distill[distill.index("--out") + 1].endswith("seed3/student-dagger2")
    assert distill[distill.index("--dagger-rounds") + 1] == "2"
    assert distill[distill.index("--dagger-episodes") + 1] == "5"
    assert str(by_name["eval-student-dagger2-3"].argv[-1]).endswith("eval-student-dagger2-3.json")
    assert by_name["eval-student-dagger2-3"].deps == ("distill-dagger2-3",)


def test_every_training_is_planned_before_any_evaluation(tmp_path, monkeypatch):
    """The runner starts the first ready job in list order, so the trainings (the longest jobs, each the head of
    its seed's chain) come first: a third seed's training does not wait behind the first two seeds' evaluations."""
    planned = planned_jobs(monkeypatch, ["--config", "tiny", "--seeds", "3", "--distill", "--dr",
                                         "--runs-dir", str(tmp_path / "runs"), "--result", "-"])
    names = [j.name for j in planned]
    trains = [n for n in names if n.startswith("train-")]
    assert sorted(trains) == ["train-0", "train-1", "train-2", "train-dr-0", "train-dr-1", "train-dr-2"]
    assert names[:len(trains)] == trains and len(names) > len(trains)


def test_mdrl_runs_get_exactly_the_training_fitrl_run_gives_mdrl():
    from fitrl.pipeline.config import load_run_config, training_runs

    runs = training_runs(load_run_config("default", ["seed=2"]))
    assert seeds.mdrl_training("default", [], 2) == {n: runs[n] for n in ("mdrl-T1", "mdrl-T4")}
    assert all(o[0] == "utd=0.5" for o in seeds.mdrl_training("default", ["utd=0.5"], 1).values())


def test_mdrl_is_planned_as_two_trainings_then_one_paired_evaluation(tmp_path, monkeypatch):
    planned = planned_jobs(monkeypatch, ["--config", "tiny", "--seed-list", "4", "--distill", "--groups", "--mdrl",
                                         "--runs-dir", str(tmp_path / "runs"), "--result", "-"])
    by_name = {j.name: j for j in planned}
    assert {"train-mdrl-T1-4", "train-mdrl-T4-4", "eval-mdrl-4"} <= set(by_name)
    train = [str(c) for c in by_name["train-mdrl-T4-4"].argv]
    assert train[train.index("--run-dir") + 1].endswith("mdrl-seed4/mdrl-T4") and "algo=mdrl" in train
    assert "task=T4" in train and "seed=4" in train
    ev = [str(c) for c in by_name["eval-mdrl-4"].argv]
    assert "--eval-groups" in ev and ev[ev.index("--eval-mdrl") + 1].endswith("mdrl-seed4")
    assert by_name["eval-mdrl-4"].deps == ("train-mdrl-T1-4", "train-mdrl-T4-4")


def test_constant_baselines_run_in_the_cell_of_the_folder_they_are_compared_on(tmp_path, monkeypatch):
    """``--baselines`` evaluates FVFC-CP / FBCC on the student's folder: in that folder's cell (here the hard-friction
    probe cell), not the default one."""
    import torch

    from fitrl.evaluation import evaluate as ev
    from fitrl.models.saved_actor import save_actor
    from fitrl.training.config import load_config
    from fitrl.training.factory import actor_meta, make_env, make_networks, make_task_setup

    cfg = load_config("tiny", ["env.cell=realistic-hard-friction"])
    setup = make_task_setup(cfg)
    env = make_env(cfg, setup, num_envs=1, seed=0, slot_tasks=[0])
    obs, adim = tuple(env.observation_spec["observation"].shape[-2:]), int(env.action_spec.shape[-1])
    actor, _ = make_networks(cfg, obs, adim)
    run = tmp_path / "student"
    run.mkdir()
    save_actor(run, actor, actor_meta(cfg, setup, obs, adim), "best", step=0)
    seen = []

    def fake(method, tasks, trials, seed, variation, config=None, **kw):
        seen.append((method, config.contact.impratio))
        return [], []

    monkeypatch.setattr(ev, "evaluate_method", fake)
    seeds.evaluate_one(run, "fvfc-cp", 1, 0, "best", tmp_path / "out.json")
    assert seen == [("fvfc-cp", 100.0)]
    assert json.loads((tmp_path / "out.json").read_text())["weights"] == "best"


def test_seeds_which_takes_keys_not_steps():
    assert seeds.seeds_which("kept:validation_worst") == "kept:validation_worst"
    assert seeds.seeds_which("final") == "final"
    with pytest.raises(argparse.ArgumentTypeError, match=r"which='step:5': each seed keeps its own steps"):
        seeds.seeds_which("step:5")
