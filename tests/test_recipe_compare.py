"""benchmarks/studies/recipe_compare.py: recipes side by side over seeds, DR from the last file that trained it."""

import json

import pytest

from benchmarks.studies import recipe_compare as rc


def seed(g: float, sweep_low: float, dr_g: float | None = None, step: int = 10) -> dict:
    out = {"best_step": step, "train_seconds": 100.0, "student": {t: 0.9 for t in rc.SUBTASKS},
           "student_groups": {x: g for x in rc.GROUPS}, "student_sweep": {"f-0.040": sweep_low, "f+0.000": 1.0}}
    if dr_g is not None:
        out |= {"dr_groups": {x: dr_g for x in rc.GROUPS}, "dr_sweep": {"f-0.040": 0.9, "f+0.000": 0.9}}
    return out


def write(path, seeds: dict) -> str:
    path.write_text(json.dumps({"seeds": seeds, "provenance": {"command": "x"}}))
    return str(path)


def test_dr_comes_from_the_last_file_that_trained_it_and_margins_follow(tmp_path, capsys):
    a = write(tmp_path / "a.json", {"0": seed(0.8, 0.7, dr_g=0.7), "1": seed(0.6, 0.9, dr_g=0.7)})
    b = write(tmp_path / "b.json", {"0": seed(0.9, 0.8), "1": seed(0.7, 0.9)})
    dr2 = write(tmp_path / "dr2.json", {"1": seed(0.0, 0.0, dr_g=0.5)})
    out = tmp_path / "out.json"
    assert rc.main(["--recipe", f"first={a}", "--recipe", f"second={b}", "--dr", a, "--dr", dr2,
                    "--result", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["dr_from"] == {"0": "a.json", "1": "dr2.json"}
    first = res["recipes"]["first"]["pd_minus_dr"]["groups"]["per_seed"]
    assert first["0"]["mean"] == pytest.approx(0.1) and first["1"]["mean"] == pytest.approx(0.1)
    second = res["recipes"]["second"]
    assert second["g_mean"]["per_seed"] == pytest.approx({"0": 0.9, "1": 0.7})
    assert second["pd_minus_dr"]["groups"]["seeds_pd_better"] == [0, 1]
    assert res["minus_first"]["second"]["g_mean"]["per_seed"] == pytest.approx({"0": 0.1, "1": 0.1})
    assert res["minus_first"]["second"]["sweep_lowest"]["per_seed"] == pytest.approx({"0": 0.1, "1": 0.0})
    assert "provenance" in res and json.loads(capsys.readouterr().out)["dr_from"] == res["dr_from"]


def test_bad_input_is_one_line_naming_it(tmp_path, capsys):
    with pytest.raises(SystemExit):
        rc.main(["--recipe", f"x={tmp_path / 'missing.json'}"])
    assert "--recipe" in capsys.readouterr().err
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps({"seeds": {"0": {"best_step": 1}}}))
    assert rc.main(["--recipe", f"x={bare}"]) == 2
    assert "run seeds.py with --distill --groups --sweep-points" in capsys.readouterr().err
