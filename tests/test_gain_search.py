"""benchmarks/tools/gain_search.py: the committed configs/gains/fbcc.yaml is what the tool writes from its
committed search result, and a tiny search runs end to end (result JSON and gains file)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from benchmarks import RESULTS
from benchmarks.tools import gain_search
from fitrl.transforms.methods import gains_file

ROOT = Path(__file__).resolve().parents[1]
RESULT = "benchmarks/results/gain_search_fbcc_realistic.json"


def test_committed_fbcc_gains_are_what_the_tool_writes_from_the_committed_result(tmp_path):
    result = json.loads((ROOT / RESULT).read_text())
    committed = gains_file("fbcc").read_text()
    assert gain_search.gains_yaml(result, RESULT) == committed
    assert gain_search.gains_yaml(result, ROOT / RESULT) == committed  # an absolute path is written relative
    out = gain_search.write_gains_file(result, RESULT, tmp_path / "fbcc.yaml")
    assert out.read_text() == committed
    assert yaml.safe_load(committed)["gains"] == result["best"]["gains"]  # the chosen set, to the last bit


def test_gains_from_cli_writes_the_file_and_refuses_a_result_of_the_wrong_method(tmp_path, monkeypatch, capsys):
    target = tmp_path / "gains" / "fbcc.yaml"
    monkeypatch.setattr(gain_search, "gains_file", lambda method, cell="realistic": target)
    gain_search.main(["--gains-from", str(ROOT / RESULT)])
    assert target.read_text() == gains_file("fbcc").read_text()
    bad = tmp_path / "fvfc.json"
    bad.write_text(json.dumps({"method": "fvfc-cp", "best": {}, "budget": {}}))
    with pytest.raises(SystemExit) as e:
        gain_search.main(["--gains-from", str(bad)])
    assert e.value.code == 2 and "--gains-from=" in capsys.readouterr().err


def test_seed_comes_from_the_result_or_its_command():
    assert gain_search._seed({"seed": 3}) == 3
    assert gain_search._seed({"provenance": {"command": "python -m benchmarks.tools.gain_search --seed 5"}}) == 5
    assert gain_search._seed({"provenance": {"command": "python -m benchmarks.tools.gain_search"}}) == 0


def test_a_tiny_search_writes_its_result_and_gains_file(tmp_path, monkeypatch, capsys):
    target = tmp_path / "gains" / "fbcc.yaml"
    monkeypatch.setattr(gain_search, "gains_file", lambda method, cell="realistic": target)
    result = tmp_path / "search.json"
    args = ["--method", "fbcc", "--sets", "2", "--local-sets", "0", "--trials", "1", "--refine", "1",
            "--refine-trials", "1", "--max-envs", "16", "--result", str(result), "--write-gains"]
    monkeypatch.setattr(sys, "argv", [gain_search.__file__, *args])  # as python -m benchmarks.tools.gain_search
    gain_search.main(args)
    out = json.loads(result.read_text())
    assert out["method"] == "fbcc" and out["seed"] == 0 and out["budget"]["evaluated_sets"] == 2
    assert set(out["best"]["gains"]) == set(out["gain_names"]) and len(out["top"]) == 1
    assert out["provenance"]["command"].startswith("python -m benchmarks.tools.gain_search --method fbcc")
    # the gains file written by the search is the one --gains-from writes from its result
    assert target.read_text() == gain_search.gains_yaml(out, result)
    assert yaml.safe_load(target.read_text())["search"]["final_trials"] == 1


def test_bad_flags_exit_2_naming_the_flag():
    r = subprocess.run([sys.executable, "-m", "benchmarks.tools.gain_search", "--sets", "1"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--sets=1: expected >= 2" in r.stderr


def test_impratio_is_checked_recorded_and_kept_out_of_the_gains_file(tmp_path, capsys):
    for bad, said in ((("--impratio", "0.5"), "--impratio=0.5: expected in [1, 100]"),
                      (("--impratio", "10", "--method", "fbcc", "--write-gains"), "--write-gains: configs/gains/")):
        with pytest.raises(SystemExit) as e:
            gain_search.main(list(bad))
        assert e.value.code == 2 and said in capsys.readouterr().err
    result = tmp_path / "search.json"
    gain_search.main(["--method", "fbcc", "--sets", "2", "--local-sets", "0", "--trials", "1", "--refine", "1",
                      "--refine-trials", "1", "--max-envs", "16", "--impratio", "10", "--result", str(result)])
    assert json.loads(result.read_text())["impratio"] == 10.0


@pytest.mark.parametrize("name, result_file", [("DEFAULT_K_HAT", "gain_search_fvfc-cp_realistic.json"),
                                               ("K_HAT_V1", "gain_search_fvfc-cp_realistic_v1.json")])
def test_each_k_hat_is_the_searchs_best_set_on_its_cell(name, result_file):
    """FVFC-CP's k̂ is the best set of the seeded search on the default (calibrated) cell, to 7 digits;
    ``K_HAT_V1`` the same on the first fit (written when that cell was called ``realistic``)."""
    import torch

    from fitrl.transforms import controller

    result = json.loads((RESULTS / result_file).read_text())
    assert result.get("cell", "realistic") == "realistic"
    best = torch.tensor([float(f"{result['best']['gains'][n]:.7g}") for n in controller.GAIN_NAMES])
    torch.testing.assert_close(getattr(controller, name), best)
