"""``fitrl evaluate --fits``: cells at the fit amounts a user has, their geometry, and every bad input."""

from __future__ import annotations

import json
import re

import pytest

from fitrl.cli import main
from fitrl.cli.evaluate import fit_tasks


def test_fit_tasks_carry_the_fit_and_the_geometry():
    plain = fit_tasks([-0.037, 0.013])
    assert [(t.name, t.fit, t.geometry) for t in plain] == [("f-0.037", -0.037e-3, {}), ("f+0.013", 0.013e-3, {})]
    assert (plain[0].max_offset, plain[0].max_tilt_deg) == (0.3e-3, 0.5)  # the paper's start errors, not easier
    (g7,) = fit_tasks([-0.02], chamfer_mm=0.0)
    assert g7.geometry == {"chamfer": 0.0}
    (g8,) = fit_tasks([-0.02], deform_um=5.0)
    assert g8.geometry == {"deform": "bulge", "deform_size": pytest.approx(5e-6)}


def test_fits_give_the_same_json_rows(capsys):
    assert main(["evaluate", "--method", "fbcc", "--fits", "-0.02,0.013", "--trials", "1", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert [(r["method"], r["task"], r["fit_mm"], r["trials"]) for r in rows] == [
        ("fbcc", "f-0.020", pytest.approx(-0.02), 1), ("fbcc", "f+0.013", pytest.approx(0.013), 1)]
    assert {"success_rate", "max_force_n", "raw_max_force_n", "mean_steps"} <= set(rows[0])


@pytest.mark.parametrize("argv, pattern", [
    (["--fits", "-0.5"], r"--fits: -0\.5 mm outside the contact model's validated range \[-0\.2, 0\.2\] mm"),
    (["--fits", "nan"], r"--fits: nan mm outside"),
    (["--fits", "0.01,0.0101"], r"each fit amount once"),
    (["--fits", "0.01", "--chamfer-mm", "-1"], r"--chamfer-mm=-1\.0: expected a number in \[0, 1\] mm"),
    (["--fits", "0.01", "--deform-um", "0"], r"--deform-um=0\.0: expected a bulge in \(0, 100\] µm"),
    (["--fits", "0.01", "--deform-um", "500"], r"--deform-um=500\.0"),
    (["--chamfer-mm", "0"], r"give --fits too"),
    (["--fits", "0.01", "--tasks", "T1"], r"--tasks and --fits: give one of them"),
    (["--fits", "0.01", "--method", "fvfc-mtrl", "--run", "x"], r"fvfc-mtrl is given a subtask id"),
])
def test_bad_fits_name_the_value(argv, pattern, capsys):
    assert main(["evaluate", "--method", "fbcc", "--trials", "1", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("fitrl evaluate: error:") and re.search(pattern, err), err


def test_fits_that_are_not_numbers(capsys):
    with pytest.raises(SystemExit) as e:
        main(["evaluate", "--fits", "a,b"])
    assert e.value.code == 2
    assert "expected comma-separated numbers (mm)" in capsys.readouterr().err
