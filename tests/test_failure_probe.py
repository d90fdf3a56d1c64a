"""benchmarks/studies/failure_probe.py: probes set only their own factor over the cell, bad input is refused."""

import pytest

from benchmarks.studies import failure_probe as fp
from fitrl.envs.cells import cell_values


def test_all_stressed_holds_every_variation_probe_and_the_hand_eye_probes_only_the_cell():
    for name, (cell_over, extra, _) in fp.PROBES.items():
        assert set(extra.items()) <= set(fp.ALL_STRESSED.items()), name
        assert bool(cell_over) == name.startswith("hand_eye_"), name  # a cell parameter, not a variation field


def test_one_probe_runs_in_the_recorded_cell():
    out = fp.main(["--probes", "cell,grasp_offset_0.1mm", "--trials", "1", "--result", "-"])
    assert out["cell_values"] == cell_values("realistic")
    assert [r["probe"] for r in out["probes"]] == ["cell", "grasp_offset_0.1mm"]
    assert out["probes"][1]["variation_overrides"] == {"grasp_offset": 0.1e-3}
    assert all(0 <= s <= 1 for r in out["probes"] for s in r["success"].values())


@pytest.mark.parametrize("argv, message", [
    (["--probes", "nope"], "--probes: unknown ['nope']"),
    (["--trials", "0"], "--trials=0: expected >= 1"),
])
def test_bad_input_is_refused_with_the_value(argv, message, capsys):
    with pytest.raises(SystemExit):
        fp.main([*argv, "--result", "-"])
    assert message in capsys.readouterr().err
