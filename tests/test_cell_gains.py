"""Per-cell constant gains (fitrl.transforms.cell_gains): a cell's FVFC-CP k̂ and FBCC gains are the ones its own
seeded search chose, and they reach the methods, the trainer and the evaluator when that cell is named."""

from __future__ import annotations

import json

import pytest
import torch
import yaml

from benchmarks import RESULTS
from benchmarks.tools import gain_search
from fitrl.transforms.cell_gains import gains_cell, gains_file, load_gains_file, tuned_gains
from fitrl.transforms.controller import DEFAULT_K_HAT, GAIN_NAMES, K_HAT_V1
from fitrl.transforms.fbcc import FBCC_GAIN_NAMES
from fitrl.transforms.methods import method_spec

V1_RESULTS = {"fvfc-cp": "gain_search_fvfc-cp_realistic_v1.json", "fbcc": "gain_search_fbcc_realistic_v1.json"}


def _best(result_file: str, names) -> torch.Tensor:
    result = json.loads((RESULTS / result_file).read_text())
    return torch.tensor([float(result["best"]["gains"][n]) for n in names], dtype=torch.float32)


@pytest.mark.parametrize("method", sorted(V1_RESULTS))
def test_the_first_fits_gains_files_are_what_the_tool_writes_from_its_searches(method):
    src = RESULTS / V1_RESULTS[method]
    result = json.loads(src.read_text())
    committed = gains_file(method, "realistic-v1").read_text()
    assert gain_search.gains_yaml(result, src, "realistic-v1") == committed
    doc = yaml.safe_load(committed)
    assert doc["cell"] == "realistic-v1" and doc["gains"] == result["best"]["gains"]
    assert gain_search.check_result_cell(result, src, "realistic-v1") is None


def test_each_cell_uses_its_own_searched_gains():
    assert torch.equal(tuned_gains("fvfc-cp"), DEFAULT_K_HAT)
    torch.testing.assert_close(tuned_gains("fvfc-cp", "realistic-v1"), K_HAT_V1)  # K_HAT_V1: the same, to 7 digits
    assert torch.equal(tuned_gains("fvfc-cp", "realistic-v1"), _best(V1_RESULTS["fvfc-cp"], GAIN_NAMES))
    assert torch.equal(tuned_gains("fbcc", "realistic-v1"), _best(V1_RESULTS["fbcc"], FBCC_GAIN_NAMES))
    assert not torch.equal(tuned_gains("fbcc", "realistic-v1"), tuned_gains("fbcc"))
    # the harder-friction probe was measured with its base cell's gains; v0 has no search: the default cell's
    assert gains_cell("fbcc", "realistic-hard-friction") == gains_cell("fvfc-cp", "realistic-hard-friction") == "realistic-v1"
    assert torch.equal(tuned_gains("fbcc", "realistic-hard-friction"), tuned_gains("fbcc", "realistic-v1"))
    assert gains_cell("fvfc-cp", "realistic-v0") == "realistic"
    assert torch.equal(tuned_gains("fvfc-cp", "realistic-v0"), DEFAULT_K_HAT)


def test_bad_names_are_refused_naming_them():
    with pytest.raises(ValueError, match=r"unknown cell 'ideal'; allowed: realistic"):
        tuned_gains("fbcc", "ideal")
    with pytest.raises(ValueError, match=r"baseline='mdrl': no tuned gains"):
        tuned_gains("mdrl", "realistic-v1")
    with pytest.raises(FileNotFoundError, match=r"baseline='fbcc' has no tuned gains file .*realistic-v0/fbcc.yaml"):
        load_gains_file("fbcc", "realistic-v0")  # no fallback when the file itself is asked for


def test_methods_and_the_trainer_take_the_cells_gains():
    from fitrl.training.config import load_config
    from fitrl.training.factory import controller_settings, make_task_setup

    assert torch.equal(method_spec("fvfc-cp", cell="realistic-v1").k_hat, tuned_gains("fvfc-cp", "realistic-v1"))
    assert torch.equal(method_spec("fbcc", cell="realistic-v1").k_hat, tuned_gains("fbcc", "realistic-v1"))
    assert torch.equal(method_spec("mdrl", cell="realistic-v1").k_hat, tuned_gains("fbcc", "realistic-v1"))
    for cell, k in (("realistic", DEFAULT_K_HAT), ("realistic-v1", tuned_gains("fvfc-cp", "realistic-v1"))):
        cfg = load_config("tiny", overrides=[f"env.cell={cell}"])
        torch.testing.assert_close(torch.tensor(controller_settings(cfg, make_task_setup(cfg))["k_hat"]), k)
    given = [float(x) for x in DEFAULT_K_HAT * 0.5]  # an explicit controller.k_hat still wins
    cfg = load_config("tiny", overrides=["env.cell=realistic-v1", f"controller.k_hat={given}"])
    torch.testing.assert_close(torch.tensor(controller_settings(cfg, make_task_setup(cfg))["k_hat"]),
                               torch.tensor(given))


def test_a_constant_method_is_evaluated_with_its_cells_gains_and_episodes(monkeypatch):
    """``evaluate_method(cell=)`` (what ``fitrl evaluate --cell`` and the Ray cells pass) builds the constant
    controller from the cell's gains and the episodes from the cell's SimConfig."""
    import fitrl.evaluation.evaluate as ev
    from fitrl.envs.cells import cell_sim_config, cell_variation
    from fitrl.envs import FitRange, decompose_fit_range
    from fitrl.evaluation.ray_eval import EvalCell

    seen = []
    monkeypatch.setattr(ev, "make_agent_env", lambda ts, n, controller, config, **kw: seen.append((controller, config)))
    monkeypatch.setattr(ev, "evaluate_tasks", lambda make_env, policy_for, method, tasks, *a, **kw:
                        (make_env(tasks, 1, None), ([], []))[1])
    task = decompose_fit_range(FitRange())[:1]
    var = cell_variation("realistic-v1")
    ev.evaluate_method("fvfc-cp", task, 1, 0, var, cell="realistic-v1")
    EvalCell("fbcc", tuple(task), 1, 0, var, cell="realistic-v1").run()
    ev.evaluate_method("fvfc-cp", task, 1, 0, var)
    (c1, s1), (c2, s2), (c3, s3) = seen
    assert torch.equal(c1.k_hat, tuned_gains("fvfc-cp", "realistic-v1")) and s1 == cell_sim_config("realistic-v1")
    assert torch.equal(c2.k_hat, tuned_gains("fbcc", "realistic-v1")) and s2 == cell_sim_config("realistic-v1")
    assert torch.equal(c3.k_hat, DEFAULT_K_HAT) and s3 is None  # no cell named: the default cell's, as before


def test_gains_from_refuses_a_result_of_another_cell(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(gain_search, "gains_file", lambda method, cell="realistic": tmp_path / cell / f"{method}.yaml")
    cases = (
        (["--gains-from", str(RESULTS / "gain_search_fbcc_realistic_v1_impratio100.json"), "--cell", "realistic-v1"],
         "it is a search of cell 'realistic', not 'realistic-v1'"),
        (["--gains-from", str(RESULTS / V1_RESULTS["fbcc"])], "names cell 'realistic-v1', not 'realistic'"),
        (["--gains-from", str(RESULTS / "gain_search_fvfc-cp_realistic.json")], "is DEFAULT_K_HAT"),
        (["--method", "fvfc-cp", "--write-gains"], "is DEFAULT_K_HAT"),
    )
    for argv, said in cases:
        with pytest.raises(SystemExit) as e:
            gain_search.main(argv)
        assert e.value.code == 2 and said in capsys.readouterr().err, argv
    assert not any(tmp_path.rglob("*.yaml"))  # nothing written
    gain_search.main(["--gains-from", str(RESULTS / V1_RESULTS["fvfc-cp"]), "--cell", "realistic-v1"])
    assert (tmp_path / "realistic-v1" / "fvfc-cp.yaml").read_text() == gains_file("fvfc-cp", "realistic-v1").read_text()
