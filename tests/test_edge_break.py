"""Edge breaks make a hole without chamfer (paper G7) enterable, as real deburred parts are (measured).

Straight descents at 50 µm per step (``fitrl physics``), ideal simulator (no variation). Default
breaks: peg bottom edge rounded to 30 µm, hole edge (no chamfer) a 30 µm 45° chamfer.
"""

import json
from pathlib import Path

import pytest

from benchmarks.studies import scripted_g7
from fitrl.cli import main
from fitrl.envs.batch_sim import BatchSim
from fitrl.envs.config import GeometryConfig, SimConfig
from fitrl.envs.model_builder import build_cell
from fitrl.evaluation import physics_check
from fitrl.evaluation.physics_check import descent_config, run_physics_check

from fitrl.envs.config import EpisodeConfig

SUCCESS_DEPTH_MM = EpisodeConfig().success_depth * 1e3  # a successful descent reaches it

ROOT = Path(__file__).resolve().parents[1]
NO_CHAMFER = descent_config(chamfer_mm=0.0)  # default edge breaks
FORCE_LIMIT = 5.0  # N, |F'_z| bound of Table 2


@pytest.fixture(scope="module")
def broken():
    return {c["fit_mm"]: c for c in run_physics_check([0.02, -0.01, -0.02, -0.03], config=NO_CHAMFER)["cases"]}


def test_no_chamfer_interference_enters_with_the_edge_break(broken):
    for f in (-0.01, -0.02, -0.03):
        c = broken[f]
        assert c["outcome"] == "success" and c["depth_mm"] >= SUCCESS_DEPTH_MM, c
        assert c["chamfer_mm"] == 0.0 and c["peg_edge_break_mm"] == pytest.approx(0.03)
    # measured at f = -0.02 mm: peak F'_z 1.87 N = the sliding force (no entry peak), far below 5 N
    assert broken[-0.02]["max_axial_force_n"] < 2.5
    assert broken[-0.02]["max_axial_force_n"] < FORCE_LIMIT
    # the interference force is the wall's, as in the chamfered hole (1.87 N there at -0.02 mm)
    assert 1.6 < broken[-0.02]["axial_force_n"] < 2.1


def test_without_edge_breaks_the_sharp_rim_stops_the_same_descent(capsys):
    assert main(["physics", "--chamfer-mm", "0", "--edge-break-mm", "0", "--fits=-0.02", "--json"]) == 0
    c = json.loads(capsys.readouterr().out)["cases"][0]
    # measured: F'_z reaches 5.02 N with the peg 1 µm below the mouth (the old behaviour of G7)
    assert c["outcome"] == "force_limit", c
    assert c["depth_mm"] < 0.01 and c["max_axial_force_n"] >= FORCE_LIMIT


@pytest.mark.parametrize("peg_mm, hole_mm, enters", [(0.0, 0.03, True), (0.03, 0.0, False)])
def test_which_break_does_it(peg_mm, hole_mm, enters):
    """Aligned, the hole's break is the one that lets the peg in (measured: peak 2.61 N with a sharp
    peg); the peg's rounded edge alone does not get past a sharp hole edge (5.13 N at 29 µm)."""
    cfg = descent_config(chamfer_mm=0.0, peg_edge_break_mm=peg_mm, hole_edge_break_mm=hole_mm)
    c = run_physics_check([-0.02], config=cfg)["cases"][0]
    assert (c["outcome"] == "success") is enters, c
    if enters:
        assert c["max_axial_force_n"] < 3.5


def test_no_chamfer_clearance_aligned_descent_is_contact_free(broken):
    c = broken[0.02]
    assert c["outcome"] == "success" and c["depth_mm"] >= SUCCESS_DEPTH_MM
    assert c["max_lateral_force_n"] < 0.05 and abs(c["max_axial_force_n"]) < 0.05  # measured 0.000 N


@pytest.mark.parametrize("offset_mm", [0.02, 0.05])
def test_no_chamfer_small_offsets_enter(offset_mm):
    """Measured peaks: +0.02 mm clearance 0.02 / 0.39 N, -0.02 mm interference 1.87 / 1.87 N."""
    for c in run_physics_check([0.02, -0.02], offset_mm=offset_mm, config=NO_CHAMFER)["cases"]:
        assert c["outcome"] == "success", c
        assert c["max_axial_force_n"] < 2.5


def test_no_chamfer_large_offset_still_stops_on_the_top_face():
    for c in run_physics_check([0.02, -0.02], offset_mm=0.3, config=NO_CHAMFER)["cases"]:
        assert c["outcome"] == "force_limit" and c["depth_mm"] < 0.2, c


def test_peg_edge_break_keeps_the_chamfered_hole_interference_force():
    """Default 0.1 mm chamfer: the rounded peg edge leaves the sliding force as it was (measured
    1.8665 → 1.8665 N at -0.02, 3.2858 → 3.2857 N at -0.04) and lowers the entry peak a sharp
    corner gives (2.51 → 1.87 N at -0.02 mm)."""
    fits = [-0.02, -0.04]
    new = run_physics_check(fits)["cases"]
    old = run_physics_check(fits, config=descent_config(edge_break_mm=0.0))["cases"]
    for a, b in zip(old, new):
        assert a["outcome"] == b["outcome"] == "success"
        assert b["axial_force_n"] == pytest.approx(a["axial_force_n"], rel=0.01)
        assert b["max_axial_force_n"] <= a["max_axial_force_n"] + 0.02


@pytest.mark.parametrize("kw, match", [
    ({"peg_edge_break": -1e-6}, r"peg_edge_break=-1e-06 m .*expected \[0, 0.2\] mm"),
    ({"hole_edge_break": 0.25e-3}, r"hole_edge_break=0.00025 m \(0.25 mm\): expected \[0, 0.2\] mm"),
    ({"hole_edge_break": 0.1e-3, "wall_thickness": 0.1e-3, "chamfer": 0.0}, r"expected \[0, 0.05\] mm .*wall"),
    ({"peg_edge_break": 0.19e-3, "shape": "square", "diameter": 1e-3}, r"expected \[0, 0.1768\] mm .*inset limit"),
    ({"peg_edge_break": float("nan")}, r"peg_edge_break=nan"),
])
def test_bad_edge_breaks_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        GeometryConfig(**kw)


@pytest.mark.parametrize("argv, message", [
    (["--offset-mm=-5"], "--offset-mm=-5.0: expected a number in (-0.6, 0.6) mm"),
    (["--tilt-deg", "90"], "--tilt-deg=90.0: expected a number in (-5, 5) deg"),
    (["--offset-mm", "0.59", "--tilt-deg=-1"], "puts the peg bottom 0.6773 mm off the hole axis"),
    (["--edge-break-mm=-0.01"], "--edge-break-mm=-0.01: expected a number in [0, 0.2] mm"),
    (["--chamfer-mm", "3"], "--chamfer-mm=3.0: expected a number in [0, 1] mm"),
])
def test_cli_refuses_bad_input_before_simulating(argv, message, capsys, monkeypatch):
    def no_sim(*a, **k):
        raise AssertionError("simulated despite bad input")

    monkeypatch.setattr(physics_check, "run_descent", no_sim)
    assert main(["physics", *argv]) == 2
    assert message in capsys.readouterr().err


def test_no_chamfer_hole_shares_the_chamfered_model_layout():
    """With the break, G7's side prism has the chamfered one's 5-point section: one batch can hold both."""
    layout = lambda g: BatchSim._layout_of(build_cell(SimConfig(geometry=g)).model)  # noqa: E731
    assert layout(GeometryConfig(chamfer=0.0)) == layout(GeometryConfig())
    assert layout(GeometryConfig(chamfer=0.0, hole_edge_break=0.0)) != layout(GeometryConfig())


def _scripted():
    return scripted_g7


def test_scripted_privileged_controller_inserts_g7_under_realistic_variation():
    """8 seeded episodes; the 50-episode figure is benchmarks/results/scripted_g7.json."""
    scripted = _scripted()
    row = scripted.run(["G7"], trials=8, seed=0)["groups"][0]
    assert row["group"] == "G7" and row["geometry"] == {"chamfer": 0.0}
    assert row["success_rate"] >= 7 / 8, row  # measured 8/8, interference force 2.34 N
    assert row["max_max_fz_n"] < FORCE_LIMIT
    # the same controller and episodes with mathematically sharp edges: measured 0/8 (it backs off at 4 N)
    sharp = SimConfig(geometry=GeometryConfig(peg_edge_break=0.0, hole_edge_break=0.0))
    assert scripted.run(["G7"], trials=8, seed=0, config=sharp)["groups"][0]["success_rate"] <= 1 / 8
