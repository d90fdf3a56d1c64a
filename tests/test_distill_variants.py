"""benchmarks/reproduce/distill_variants.py: bad input refused before any student is made."""

import pytest

from benchmarks.reproduce import distill_variants as dv


def test_rounds_parse():
    assert dv._rounds("0,1") == [0, 1] and dv._rounds(" 2 ") == [2]


@pytest.mark.parametrize("argv, message", [
    (["--dagger-rounds", ","], "--dagger-rounds=',': expected comma-separated integers >= 0"),
    (["--dagger-rounds", "0,-1"], "'-1' is not an integer >= 0"),
    (["--dagger-rounds", "0,x"], "'x' is not an integer >= 0"),
    (["--dagger-rounds", "1,1"], "each value once"),
    (["--trials", "0"], "--trials=0: expected an integer >= 1"),
])
def test_bad_input_is_refused(tmp_path, capsys, argv, message):
    teacher = tmp_path / "t"
    teacher.mkdir()
    (teacher / "actor_meta.json").write_text("{}")
    assert dv.main([str(teacher), *argv, "--result", str(tmp_path / "r.json")]) == 2
    assert message in capsys.readouterr().err
    assert not (teacher / "distill-variants").exists() and not (tmp_path / "r.json").exists()


def test_a_folder_without_teachers_is_refused(tmp_path, capsys):
    assert dv.main([str(tmp_path), "--result", "-"]) == 2
    assert "not a fitrl train folder (no actor_meta.json)" in capsys.readouterr().err
    assert dv.main([]) == 2
    assert "give TEACHER_RUN" in capsys.readouterr().err
