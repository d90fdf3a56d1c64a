"""Named cells (fitrl.envs.cells): bounds, bad input, the calibrated file, and that a cell reaches the env."""

from __future__ import annotations

import json

import pytest
import yaml

from fitrl.envs.cells import (CELL_PARAMETERS, PARAMETER_NAMES, CellParameter, cell_file, cell_sim_config, cell_values,
                              cell_variation, check_cell_values)
from fitrl.envs.config import SimConfig
from fitrl.envs.variation import VariationConfig
from benchmarks import RESULTS


def test_every_parameter_has_a_source_and_bounds_that_hold_its_v0():
    for p in CELL_PARAMETERS:
        assert p.source and p.lo <= p.v0 <= p.hi, p.name


def test_a_bound_that_excludes_the_current_value_is_refused():
    with pytest.raises(ValueError, match=r"friction_mean: bounds \[0.3, 0.6\]  exclude its current value 0.225"):
        CellParameter("friction_mean", 0.3, 0.6, 0.225, "", "test")


@pytest.mark.parametrize("values, match", [
    ({"start_gap_mm": 2.5}, r"start_gap_mm=2.5 mm outside its bounds \[0.2, 2\] mm"),
    ({"hand_eye_mm": -0.1}, r"hand_eye_mm=-0.1 mm outside its bounds \[0, 0.28\] mm"),
    ({"friction_mean": float("nan")}, r"friction_mean=nan: expected a finite number"),
    ({"stiffness": 1.0}, r"unknown cell parameter\(s\) \['stiffness'\]"),
])
def test_bad_cell_values_name_the_parameter_and_value(values, match):
    with pytest.raises(ValueError, match=match):
        check_cell_values(values)


def test_an_unknown_cell_is_refused():
    with pytest.raises(ValueError, match=r"unknown cell 'ideal'; allowed: realistic, realistic-v1, realistic-v0, realistic-hard-friction"):
        cell_values("ideal")


def test_v0_is_the_cell_before_the_calibration():
    """realistic-v0 reproduces the pre-calibration defaults exactly (the previous cell stays selectable)."""
    v0 = cell_values("realistic-v0")
    assert v0 == {p.name: p.v0 for p in CELL_PARAMETERS}
    var = cell_variation("realistic-v0")
    assert (var.friction, var.cup_stiffness_scale, var.camera_bias_mm, var.camera_bias_deg) == \
        ((0.15, 0.3), (0.7, 1.3), 0.03, 0.2)
    sim = cell_sim_config("realistic-v0")
    assert (sim.episode.start_gap, sim.episode.success_depth, sim.cup.sensor_lever) == (0.2e-3, 3.6e-3, 40e-3)


def test_the_calibrated_cell_file_holds_every_parameter_inside_its_bounds():
    values = cell_values("realistic")
    assert sorted(values) == sorted(PARAMETER_NAMES)
    check_cell_values(values)


def test_the_code_defaults_are_the_calibrated_cell():
    """SimConfig() and VariationConfig() (what every tool without a cell uses) equal the ``realistic`` cell."""
    assert cell_sim_config("realistic") == SimConfig()
    assert cell_variation("realistic") == VariationConfig()


@pytest.mark.parametrize("cell, result", [("realistic", "calibrate_cell.json"),
                                          ("realistic-v1", "calibrate_cell_v1.json")])
def test_each_calibrated_cell_file_is_its_calibration_result(cell, result):
    """The fitted values are the calibration's; a parameter the fit did not hold (added after it) is at v0:
    the refit holds every parameter, the first fit (``realistic-v1``) all but ``impratio``."""
    best = json.loads((RESULTS / result).read_text())["best"]["values"]
    values = cell_values(cell)
    v0 = {p.name: p.v0 for p in CELL_PARAMETERS}
    assert {k: round(best[k], 6) if k in best else v0[k] for k in PARAMETER_NAMES} == values
    assert ("impratio" in best) == (cell == "realistic")
    assert yaml.safe_load(cell_file(cell).read_text())["fit"]["result"] == f"benchmarks/results/{result}"


def test_the_refit_is_the_first_fit_with_the_friction_constraint_free():
    """The refit started from the first fit's values (its ``--start`` points) and moved ``impratio`` off 1."""
    refit = json.loads((RESULTS / "calibrate_cell.json").read_text())
    first = cell_values("realistic-v1")
    starts = refit["budget"]["start"]
    assert any({k: v for k, v in st.items() if k != "impratio"} == {k: v for k, v in first.items() if k != "impratio"}
               and st["impratio"] == 1.0 for st in starts)
    assert cell_values("realistic")["impratio"] > 1.0
    assert refit["best"]["objective_final"] < json.loads((RESULTS / "calibrate_cell_v1.json").read_text())[
        "best"]["objective_final"]


def test_the_hard_friction_cell_is_the_first_fit_with_the_hardest_friction_constraint():
    """``realistic-hard-friction`` = ``realistic-v1`` (the first fit) with impratio 100: the env's MuJoCo model gets it, nothing else
    changes (episode geometry, sensor, variation)."""
    from dataclasses import replace

    from fitrl.envs import PegInHoleEnv, Task

    hard, base = cell_values("realistic-hard-friction"), cell_values("realistic-v1")
    assert hard == {**base, "impratio": 100.0}
    sim, v1 = cell_sim_config("realistic-hard-friction"), cell_sim_config("realistic-v1")
    assert sim == replace(v1, contact=replace(v1.contact, impratio=100.0))
    assert cell_variation("realistic-hard-friction") == cell_variation("realistic-v1")
    env = PegInHoleEnv([Task("T", 2e-5)], num_envs=1, config=sim, seed=0)
    assert all(m.opt.impratio == 100.0 for m in env.sim.models)


def test_episode_overrides_go_over_the_cell():
    sim = cell_sim_config("realistic-v0", {"start_gap_mm": 0.5, "success_depth_mm": None})
    assert sim.episode.start_gap == 0.5e-3 and sim.episode.success_depth == 3.6e-3
    with pytest.raises(ValueError, match="start_gap"):
        cell_sim_config("realistic-v0", {"start_gap_mm": -1.0})


def test_variation_overrides_go_over_the_cell_and_none_turns_every_factor_off():
    var = cell_variation("realistic-v0", "realistic", {"friction": [0.1, 0.2]})
    assert var.friction == (0.1, 0.2) and var.camera_bias_mm == 0.03
    assert cell_variation("realistic", "none").enabled == ()
    assert cell_variation("realistic", "friction").enabled == ("friction",)


def test_fitrl_evaluate_runs_the_named_cell(capsys, monkeypatch):
    """--cell picks the constant method's episodes and variation; an unknown cell exits 2 naming the choices."""
    import fitrl.cli.evaluate as cli_eval
    from fitrl.cli import main

    built = []
    real_sim, real_var = cli_eval.cell_sim_config, cli_eval.cell_variation
    monkeypatch.setattr(cli_eval, "cell_sim_config", lambda cell, *a: built.append(("sim", cell)) or real_sim(cell, *a))
    monkeypatch.setattr(cli_eval, "cell_variation", lambda cell, *a: built.append(("var", cell)) or real_var(cell, *a))
    steps = {}
    for cell in ("realistic", "realistic-v0"):
        assert main(["evaluate", "--method", "fvfc-cp", "--tasks", "T4", "--trials", "2", "--json", "--cell", cell]) == 0
        steps[cell] = json.loads(capsys.readouterr().out)["rows"][0]["mean_steps"]
    assert built == [("var", "realistic"), ("sim", "realistic"), ("var", "realistic-v0"), ("sim", "realistic-v0")]
    # no episode is faster than the cell's own travel at 50 µm a step (73 steps calibrated, 76 in v0), so the
    # episodes ran in the named cell
    assert all(steps[c] >= cell_sim_config(c).episode.min_steps() for c in steps), steps
    assert cell_sim_config("realistic").episode.min_steps() != cell_sim_config("realistic-v0").episode.min_steps()
    with pytest.raises(SystemExit) as e:
        main(["evaluate", "--method", "fvfc-cp", "--cell", "ideal"])
    assert e.value.code == 2 and "realistic-v0" in capsys.readouterr().err


def test_an_actors_cell_is_resolved_from_its_meta():
    """A run names its cell and, since the refit, records the cell's values: a run trained before the refit (no
    values, ``realistic`` with the first fit's H) is evaluated in ``realistic-v1``; recorded values pick the cell
    that has them; values no cell has are refused by name."""
    from fitrl.episodes.policy_env import meta_cell

    first_h = cell_values("realistic-v1")["success_depth_mm"]
    assert meta_cell({"env": {"cell": "realistic", "episode": {"success_depth_mm": first_h}}}) == "realistic-v1"
    assert meta_cell({"env": {"cell": "realistic", "episode": {"success_depth_mm": 3.049}}}) == "realistic"
    assert meta_cell({"env": {"cell": "realistic", "cell_values": cell_values("realistic")}}) == "realistic"
    assert meta_cell({"env": {"cell": "realistic", "cell_values": cell_values("realistic-v1")}}) == "realistic-v1"
    odd = {**cell_values("realistic"), "impratio": 2.0}
    with pytest.raises(ValueError, match=r"trained in cell 'realistic' with values .*'impratio': 2.0.*which no cell has"):
        meta_cell({"env": {"cell": "realistic", "cell_values": odd}})


def test_a_new_run_records_its_cells_values(tmp_path):
    from fitrl.training.config import load_config
    from fitrl.training.factory import actor_meta, make_task_setup

    cfg = load_config("tiny", overrides=["env.cell=realistic-v1"])
    meta = actor_meta(cfg, make_task_setup(cfg), (5, 30), 10)
    assert meta["env"]["cell"] == "realistic-v1" and meta["env"]["cell_values"] == cell_values("realistic-v1")
