"""Issue 14: the batch groups match Table 6, the F_z failure rule, and the reconstructed episode geometry.

Straight aligned descents at 50 µm per step (``benchmarks/tools/calibrate_groups.py``'s measurement: the
evaluation's interference force, mean raw F'_z at 1.5–4 mm depth), ideal simulator.
"""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from benchmarks.tools import calibrate_groups
from fitrl.envs.cells import cell_sim_config
from fitrl.envs.config import EpisodeConfig, SimConfig
from fitrl.envs.limits import ForceLimitCheck, axial_limit_applies, bottom_edge_depth, over_force_limit
from fitrl.envs.tasks import (
    BEYOND_RANGE_FIT,
    CALIBRATED_GROUP_FITS,
    G8_BULGE,
    TABLE6_INTERFERENCE_FORCE,
    FitRange,
    batch_groups,
    decompose_fit_range,
)
from fitrl.evaluation.physics_check import run_physics_check

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "benchmarks" / "results" / "calibrate_groups.json"
LIMITS = (2.0, 2.0, 5.0, 0.2, 0.2, 0.2)


CAL = calibrate_groups
GROUPS = {t.name: t for t in batch_groups()}


# ---- groups from Table 6 ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def group_descents():
    names = list(TABLE6_INTERFERENCE_FORCE)
    return dict(zip(names, CAL.measure([GROUPS[g] for g in names])))


@pytest.mark.parametrize("group", list(TABLE6_INTERFERENCE_FORCE))
def test_group_interference_force_matches_table6(group, group_descents):
    row = group_descents[group]
    target = TABLE6_INTERFERENCE_FORCE[group]
    assert row["success"], row
    # measured 2.664 / 0.919 / 3.023 / 5.171 / 2.569 / 4.916 N against 2.67 / 0.92 / 3.03 / 5.18 / 2.57 / 4.90
    assert abs(row["interference_force_n"] - target) <= 0.15 * target, row


def test_group_kinds_as_the_paper_describes_them(group_descents):
    forces = {g: r["interference_force_n"] for g, r in group_descents.items()}
    assert min(forces, key=forces.get) == "G4"  # the light group (≈ T2's 1 N)
    assert max(forces, key=forces.get) == "G6"  # beyond the trained range: above T1's ≈ 3 N
    fr = FitRange()
    assert BEYOND_RANGE_FIT < fr.low and all(fr.low <= CALIBRATED_GROUP_FITS[g] < 0 for g in ("G3", "G4", "G5"))
    assert GROUPS["G7"].geometry == {"chamfer": 0.0}
    assert GROUPS["G8"].geometry == {"deform": "bulge", "deform_size": G8_BULGE}
    assert GROUPS["G1"].fit > 0 and GROUPS["G2"].fit > 0


def test_committed_group_values_are_the_calibration_scripts():
    out = json.loads(RESULT.read_text())
    rows = {r["group"]: r for r in out["groups"]}
    for g in ("G3", "G4", "G5", "G6", "G7"):
        assert GROUPS[g].fit * 1e3 == pytest.approx(rows[g]["value_mm"], abs=1e-5), g
    assert G8_BULGE * 1e3 == pytest.approx(rows["G8"]["value_mm"], abs=1e-5)
    assert all(abs(r["rel_error"]) <= 0.15 for r in out["batch_groups_now"])
    assert out["linearity"]["r2"] >= 0.99  # interference force linear in |f| (0.002–0.1 mm)
    assert out["episode_geometry"]["default_matches"]  # EpisodeConfig's H is the script's reconstruction


def test_target_outside_the_models_force_range_names_it():
    with pytest.raises(ValueError, match=r"target G6=20 N: outside the model's interference-force range \[0\.\d+, 7\.\d+\] N"):
        CAL.calibrate({"G6": 20.0})
    with pytest.raises(ValueError, match=r"groups=\['G1'\]"):
        CAL.calibrate({"G1": 1.0})


# ---- the F_z failure rule (fitrl.envs.limits) ---------------------------------------------------
def test_g6_is_not_failed_by_its_own_interference_force():
    g6 = GROUPS["G6"]
    ep = EpisodeConfig()
    strict = SimConfig(episode=replace(ep, rim_depth=0.999 * ep.success_depth))  # the bound all the way down
    rule, old = CAL.measure([g6])[0], CAL.measure([g6], strict)[0]
    # measured: success in 97 steps at 5.17 N sliding, 6.89 N filtered peak at the chamfer
    assert rule["success"] and rule["max_fz_n"] > ep.force_limit[2], rule
    # measured: the strict bound ends it at the chamfer, 28 steps from a 0.2 mm start gap (v0), 42 from the
    # calibrated 0.94 mm: the 50 µm steps of the gap plus < 36 at the rim
    assert not old["success"] and old["failure"] == "force_limit", old
    assert old["steps"] < int(ep.start_gap / 5e-5) + 36, old


@pytest.mark.parametrize("config", [None, SimConfig(geometry=replace(SimConfig().geometry, chamfer=0.0))],
                         ids=["chamfer", "no_chamfer"])
def test_a_rim_landing_over_5n_still_fails(config):
    cases = run_physics_check([0.02, -0.02, BEYOND_RANGE_FIT * 1e3], offset_mm=0.3, config=config)["cases"]
    for c in cases:  # measured: 5.38–5.48 N, peg centre 9–29 µm below the mouth
        assert c["outcome"] == "force_limit", c
        assert 5.0 < c["max_axial_force_n"] < 6.0 and c["depth_mm"] < 0.05, c


def test_bottom_edge_depth_is_the_highest_edge_point():
    r = 5e-3
    pose = np.array([[0.0, 0.0, -1e-3, 0.0, 0.0, 0.0],
                     [0.0, 0.0, -1e-3, np.radians(0.5), 0.0, 0.3],
                     [0.0, 0.0, -1e-3, np.radians(0.3), np.radians(0.4), 0.0]])
    tilt = np.arccos(np.cos(np.radians(0.3)) * np.cos(np.radians(0.4)))
    np.testing.assert_allclose(bottom_edge_depth(pose, r),
                               [1e-3, 1e-3 - r * np.sin(np.radians(0.5)), 1e-3 - r * np.sin(tilt)], rtol=1e-12)


def test_the_rule_per_component():
    fz6 = np.array([[0.0, 0.0, 6.0, 0.0, 0.0, 0.0]])
    lat = np.array([[2.5, 0.0, 1.0, 0.0, 0.0, 0.0]])
    mom = np.array([[0.0, 0.0, 1.0, 0.0, 0.25, 0.0]])
    inside, rim = np.array([1e-3]), np.array([0.01e-3])
    inter, clear = np.array([-0.03e-3]), np.array([0.03e-3])
    assert not over_force_limit(fz6, LIMITS, inside, inter, 0.02e-3)[0]  # in-hole interference: F_z exempt
    assert over_force_limit(fz6, LIMITS, rim, inter, 0.02e-3)[0]  # at the rim: bounded
    assert over_force_limit(fz6, LIMITS, inside, clear, 0.02e-3)[0]  # clearance: bounded everywhere
    for w in (lat, mom):  # lateral forces and moments: bounded everywhere
        assert over_force_limit(w, LIMITS, inside, inter, 0.02e-3)[0]
    assert axial_limit_applies(np.array([np.nan]), inter, 0.02e-3).tolist() == [False]


def test_the_check_reads_the_mean_filtered_wrench():
    ep = EpisodeConfig()  # window 3
    check = ForceLimitCheck(ep, 1, radius=5e-3)
    pose, fit = np.zeros((1, 6)), np.array([0.02e-3])
    seq = [0.0, 0.0, 9.0, 0.0, 0.0, 6.0, 6.0, 6.0]  # a one-step 9 N spike averages to 3 N; 6 N held trips
    got = [bool(check(np.array([[0, 0, f, 0, 0, 0]]), pose, fit, np.array([k + 1]))[0]) for k, f in enumerate(seq)]
    assert got == [False] * 7 + [True]
    # a new episode (step 1) restarts the window from its own reading
    assert not check(np.array([[0, 0, 1.0, 0, 0, 0]]), pose, fit, np.array([1]))[0]
    with pytest.raises(ValueError, match=r"radius=0 m: expected a number > 0"):
        ForceLimitCheck(ep, 1, radius=0)


# ---- episode geometry (docs/episode_geometry.md) ------------------------------------------------
@pytest.mark.parametrize("cell, min_steps, t2_most", [("realistic", 80, 86), ("realistic-v1", 73, 79), ("realistic-v0", 76, 81)])
def test_aligned_descents_take_the_cells_number_of_steps(cell, min_steps, t2_most):
    """The calibrated cell's travel (0.94 + 3.05 mm) is 80 steps at 50 µm; T2's interference holds the peg for 5
    more (85 measured: the paper's FVFC-CP T2 mean of 88.9 is reachable). The first fit's (0.94 + 2.70 mm) is 73
    (78 on T2), v0's 3.8 mm 76."""
    config = cell_sim_config(cell)
    ep = config.episode
    assert ep.min_steps() == min_steps and ep.min_steps() <= ep.max_steps
    t = {x.name: x for x in decompose_fit_range(FitRange())}
    rows = dict(zip(("T4", "T2"), CAL.measure([t["T4"], t["T2"]], config)))
    assert rows["T4"]["success"] and rows["T4"]["steps"] == ep.min_steps(), rows  # clearance: no contact
    # the cup compresses under T2's 1.16 N: a few steps more
    assert rows["T2"]["success"] and ep.min_steps() < rows["T2"]["steps"] <= t2_most, rows


@pytest.mark.parametrize("kw, match", [
    ({"success_depth": 0.0}, r"success_depth=0.0 m: expected a number in \(0, 10\] mm"),
    ({"start_gap": -1e-4}, r"start_gap=-0.0001 m: expected a number in \[0, 10\] mm"),
    ({"rim_depth": 4e-3}, r"rim_depth=0.004 m: expected < success_depth"),
    ({"force_filter_window": 0}, r"force_filter_window=0: expected an integer in \[1, 50\]"),
])
def test_bad_episode_geometry_is_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        EpisodeConfig(**kw)


def test_episode_geometry_in_mm():
    ep = EpisodeConfig.from_mm(success_depth_mm=4.0, start_gap_mm=0.1)
    assert ep.success_depth == pytest.approx(4e-3) and ep.travel == pytest.approx(4.1e-3) and ep.min_steps() == 82
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['depth_mm'\]"):
        EpisodeConfig.from_mm(depth_mm=4.0)
    with pytest.raises(ValueError, match=r"step=0.0002 m: expected a number in \(0, 0.0001\] m"):
        ep.min_steps(2e-4)
