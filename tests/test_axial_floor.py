"""benchmarks/studies/axial_floor.py: its settings, one tiny run, and bad input refused with the value."""

import pytest

from benchmarks.studies import axial_floor as af
from fitrl.envs.cells import cell_values
from fitrl.transforms.controller import DEFAULT_K_HAT


def test_default_settings_are_k_hat_the_residual_tops_and_the_table_2_bound():
    k = float(DEFAULT_K_HAT[af.I_KFZ])
    assert af.DEFAULT_K_FZ[0] == pytest.approx(k)
    assert af.DEFAULT_K_FZ[1] == pytest.approx(k + 0.4 * 1.5e-5, rel=1e-5)
    assert af.DEFAULT_K_FZ[2] == pytest.approx(k + 1.0 * 1.5e-5, rel=1e-5)
    assert af.DEFAULT_K_FZ[3] == 3e-5


def test_one_setting_runs_in_the_recorded_cell():
    out = af.main(["--k-fz", "2e-5", "--trials", "1", "--result", "-"])
    assert out["cell_values"] == cell_values("realistic")
    (row,) = out["settings"]
    assert row["k_Fz"] == 2e-5 and row["stall_force_n"] == 2.5
    assert set(row["success"]) == {"T1", "T2", "T3", "T4"}
    assert {"F_z", "F_z_p10_50_90", "share_F_z_under_0.5n"} <= set(row["T4"])


@pytest.mark.parametrize("argv, message", [
    (["--k-fz", "4e-5"], "--k-fz: 4e-05 is outside (0, 3e-05] m/N"),
    (["--k-fz", "0"], "--k-fz: 0 is outside"),
    (["--k-fz", "soft"], "--k-fz: 'soft' is not a number"),
    (["--trials", "0"], "--trials=0: expected >= 1"),
])
def test_bad_input_is_refused_with_the_value(argv, message, capsys):
    with pytest.raises(SystemExit):
        af.main([*argv, "--result", "-"])
    assert message in capsys.readouterr().err
