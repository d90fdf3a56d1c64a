"""Physical claims of the contact model, measured (docs/simulator.md, re-measured here)."""

import numpy as np
import pytest

from fitrl.evaluation.physics_check import run_physics_check

from fitrl.envs.config import EpisodeConfig

SUCCESS_DEPTH_MM = EpisodeConfig().success_depth * 1e3  # a successful descent reaches it

CLEARANCE = [0.005, 0.02, 0.04]
INTERFERENCE = [-0.005, -0.01, -0.02, -0.03, -0.04]


@pytest.fixture(scope="module")
def aligned():
    return run_physics_check(CLEARANCE + INTERFERENCE)


@pytest.fixture(scope="module")
def soft_interference():
    """The aligned interference descents at MuJoCo's default friction hardness (impratio 1, the first fit's)."""
    from dataclasses import replace

    from fitrl.envs.config import ContactConfig, SimConfig

    return run_physics_check(INTERFERENCE, config=replace(SimConfig(), contact=ContactConfig(impratio=1.0)))


def test_aligned_clearance_reaches_depth_without_side_force(aligned):
    for c in aligned["cases"][: len(CLEARANCE)]:
        assert c["outcome"] == "success", c
        assert c["depth_mm"] >= SUCCESS_DEPTH_MM
        assert c["max_lateral_force_n"] < 0.05


def test_interference_force_is_linear_monotone_and_in_range(aligned):
    cases = aligned["cases"][len(CLEARANCE):]
    forces = [c["axial_force_n"] for c in cases]
    for c in cases:
        assert c["outcome"] == "success", c
        assert c["depth_mm"] >= SUCCESS_DEPTH_MM
        assert np.isfinite(c["axial_force_n"])
        assert 0.5 <= c["axial_force_n"] <= 5.0
        assert c["max_lateral_force_n"] < 0.05
        assert c["max_moment_nm"] < 2e-3  # measured 5e-5 (f = -0.005) … 6.8e-4 Nm (f = -0.04)
    assert all(b > a for a, b in zip(forces, forces[1:])), forces
    assert aligned["fit"]["r2"] >= 0.98
    # the paper's orders of magnitude: ≈1 N for T2 (f = −0.01), ≈3 N for T1 (f = −0.03)
    assert 0.8 <= forces[1] <= 1.5 and 2.0 <= forces[3] <= 3.5
    assert 50 <= aligned["fit"]["slope_n_per_mm"] <= 100


def test_small_offset_enters_via_chamfer():
    res = run_physics_check([0.02, -0.02], offset_mm=0.05)
    for c in res["cases"]:
        assert c["outcome"] == "success", c
        assert 0.05 < c["max_lateral_force_n"] < 0.5  # the chamfer pushes the peg sideways


def test_large_offset_straight_descent_trips_the_axial_force_limit():
    res = run_physics_check([0.04, 0.02, -0.02], offset_mm=0.3)
    for c in res["cases"]:
        assert c["outcome"] == "force_limit", c
        assert c["depth_mm"] < 0.2  # stopped on the stiff top face (no sinking into the rim)


def test_tilted_start_still_behaves():
    res = run_physics_check([0.02, -0.02], tilt_deg=0.3)
    for c in res["cases"]:
        assert c["outcome"] in ("success", "force_limit"), c
        # measured 3.1e-3 Nm (f = +0.02 mm) and 6.4e-3 Nm (f = -0.02 mm); aligned starts stay below
        # 7e-4 Nm. The lower bound says the 0.3 deg tilt does reach the contact.
        assert 1e-3 < c["max_moment_nm"] < 1e-2, c


def test_entry_peak_stays_at_the_sliding_force(aligned, soft_interference):
    """Test the entry peak, not only the sliding force (docs/simulator.md, "Hole and peg construction").
    With the peg's rounded 30 µm bottom edge (GeometryConfig.peg_edge_break) the peak F'_z of an
    aligned descent through the 0.1 mm chamfer is the sliding force at MuJoCo's default friction
    hardness (impratio 1): measured 1.16 / 1.87 / 2.58 / 3.43 N against 1.16 / 1.87 / 2.58 / 3.29 N sliding at
    f = -0.01 / -0.02 / -0.03 / -0.04 mm (a sharp peg corner: 1.27 / 2.51 / 3.75 N peaks). In the calibrated
    cell (impratio 67.1) the harder friction adds a breakaway peak on the tighter fits, below the 5 N axial
    limit: 1.21 / 2.01 / 3.08 / 4.15 N against 1.21 / 1.94 / 2.68 / 3.42 N (up to +21 %)."""
    from fitrl.envs.config import SimConfig

    for c in soft_interference["cases"]:
        assert c["max_axial_force_n"] <= 1.08 * c["axial_force_n"] + 0.02, c
        assert c["peg_edge_break_mm"] == pytest.approx(0.03) and c["chamfer_mm"] == pytest.approx(0.1)
    assert SimConfig().contact.impratio > 10
    for c in aligned["cases"][len(CLEARANCE):]:
        assert c["max_axial_force_n"] <= 1.25 * c["axial_force_n"] + 0.02, c
        assert c["max_axial_force_n"] < EpisodeConfig().force_limit[2], c


def test_impratio_reaches_the_model_and_is_bounded():
    """``ContactConfig.impratio`` is MuJoCo's ``option/impratio``; outside [1, 100] it is refused by name."""
    from dataclasses import replace

    from fitrl.envs.config import ContactConfig, SimConfig
    from fitrl.envs.model_builder import build_cell

    assert build_cell(SimConfig()).model.opt.impratio == SimConfig().contact.impratio
    assert build_cell(replace(SimConfig(), contact=ContactConfig(impratio=1.0))).model.opt.impratio == 1.0
    cfg = replace(SimConfig(), contact=ContactConfig(impratio=30.0))
    assert build_cell(cfg).model.opt.impratio == 30.0
    for bad in (0.5, 101.0, float("nan")):
        with pytest.raises(ValueError, match=r"contact.impratio=.* outside the allowed range \[1, 100\]"):
            ContactConfig(impratio=bad)


def test_harder_friction_keeps_the_interference_force_of_the_contact_calibration(soft_interference):
    """impratio 100 (the allowed top) moves the interference force slope by under 10 %, so it leaves the
    contact calibration (the aligned descents) against impratio 1 as it is (measured: 70.9 -> 73.8 N/mm)."""
    from dataclasses import replace

    from fitrl.envs.config import ContactConfig, SimConfig

    hard = run_physics_check(INTERFERENCE, config=replace(SimConfig(), contact=ContactConfig(impratio=100.0)))
    assert all(c["outcome"] == "success" for c in hard["cases"])
    ratio = hard["fit"]["slope_n_per_mm"] / soft_interference["fit"]["slope_n_per_mm"]
    assert 1.0 < ratio < 1.1, ratio


def test_harder_friction_keeps_a_peg_on_the_top_face_that_constant_gains_would_creep_off():
    """The claim behind ``realistic-hard-friction`` and the refit (docs/simulator.md, "Harder friction"): in the
    first fit's cell (``realistic-v1``) its k̂ recovers most top-face landings by creeping off the face at
    impratio 1; at 100 they stay and end on the 5 N axial limit (measured on 100 T4 episodes: 97 -> 71 %,
    F_z failures 3 -> 29)."""
    from dataclasses import replace

    from fitrl.envs.cells import cell_sim_config, cell_variation
    from fitrl.envs.tasks import FitRange, decompose_fit_range
    from fitrl.evaluation.evaluate import evaluate_method
    from fitrl.transforms.controller import K_HAT_V1

    t4 = decompose_fit_range(FitRange())[3:]
    rows = {}
    for x in (1.0, 100.0):
        sim = cell_sim_config("realistic-v1")
        sim = replace(sim, contact=replace(sim.contact, impratio=x))
        cells, _ = evaluate_method("fvfc-cp", t4, 40, 0, cell_variation("realistic-v1"), config=sim, k_hat=K_HAT_V1)
        rows[x] = cells[0].row()
    soft, hard = rows[1.0], rows[100.0]
    assert hard["success_rate"] <= soft["success_rate"] - 0.1, (soft["success_rate"], hard["success_rate"])
    fz = lambda r: r["failure_causes"]["force_limit"]["F_z"]  # noqa: E731
    assert fz(hard) - fz(soft) >= 0.8 * 40 * (soft["success_rate"] - hard["success_rate"])  # the new failures: F_z
