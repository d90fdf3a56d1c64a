"""benchmarks/studies/moment_sources.py: the moment maxima are set at the landing (F_z times a lever of a few mm),
a softer landing lowers them, and bad input is refused with the value."""

import pytest

from fitrl.envs import FitRange, decompose_fit_range
from fitrl.envs.cells import cell_sim_config, cell_variation
from fitrl.transforms.controller import K_HAT_V1

from benchmarks.studies import moment_sources as ms

TASKS = decompose_fit_range(FitRange())
T3 = 2
#: the claims below were measured in the first calibrated cell with its k̂ (moment_sources.json)
V1 = cell_sim_config("realistic-v1")


def test_fvfc_cp_moment_peaks_at_the_landing():
    """Measured (8 episodes, seed 1), the first calibrated cell (realistic-v1, K_HAT_V1): median peak 0.05 mm deep, F_z 3.2 N, lever 3.5 mm: the peg
    lands on the top face (the cell's 0.135 mm hand-eye error reaches past the chamfer) and the moment peaks there;
    in realistic-v0 (0.2 mm start gap) 0.04-0.06 mm, 1.7-3.0 N."""
    p = ms.peak_row(ms.constant_env("constant", K_HAT_V1, cell_variation("realistic-v1"), 1, config=V1), ms.zero_for,
                    TASKS, T3, 8, 1, "fvfc-cp")
    assert p["success"] >= 0.75
    assert p["peak_depth_mm_p10_50_90"][1] < 0.2  # at the mouth, not inside the hole
    assert 1.5 < p["peak_fz_n_median"] < 5.0  # a press on the top face, below the 5 N limit
    assert 2.0 < p["lever_mm_median"] < 6.0


def test_in_the_first_calibrated_cell_a_softer_landing_lowers_the_moment_maxima():
    """k_F,z 1.7e-5 until 0.9 mm against k̂'s 8.2e-6 on T3's own episodes (24, seed 1): moments 0.0028 vs 0.0033 N·m
    (−14 %), F_z 1.02 vs 1.33 N (−24 %); success 21 and 22 of 24. The landings on the top face are what a soft landing
    softens (in the first calibrated cell, with no such landings, it left the maxima within 3 %; in realistic-v0 it
    cut the moments by 16-26 %, moment_sources.json). On 8 episodes the cut was −20 % (moments) and −29 % (F_z); on
    T1's episodes, which a one-task list replayed before episodes were keyed by the task, −38 %."""
    var = cell_variation("realistic-v1")
    stiff = ms.cell_rows(ms.constant_env("constant", K_HAT_V1, var, 1, config=V1), ms.zero_for, TASKS[T3:T3 + 1], 24,
                         1, "fvfc-cp")
    soft = ms.cell_rows(ms.constant_env("fvfc", K_HAT_V1, var, 1, 1.0, config=V1), ms.landing_policy(1.0, 1.7e-5, 0.9),
                        TASKS[T3:T3 + 1], 24, 1, "landing")
    assert soft["per_task"]["T3"]["success"] >= 0.75 and stiff["per_task"]["T3"]["success"] >= 0.75
    assert soft["forces"]["moment_nm"] < 0.9 * stiff["forces"]["moment_nm"]
    assert soft["forces"]["axial_n"] < 0.85 * stiff["forces"]["axial_n"]


@pytest.mark.parametrize("argv, message", [
    (["--trials", "0"], "--trials 0: expected >= 1"),
    (["--sections", "peak,forces"], "['forces']; allowed: fvfc_gains"),
    (["--sections", ","], "none given"),
    (["--run", "/nonexistent/run"], "run folder /nonexistent/run does not exist"),
])
def test_bad_input_is_refused_with_the_value(argv, message):
    with pytest.raises(SystemExit) as e:
        ms.main([*argv, "--result", "-"])
    assert message in str(e.value)
