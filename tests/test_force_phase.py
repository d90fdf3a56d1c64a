"""benchmarks/studies/force_phase.py: where each axis's maximum falls, and the per-phase sums."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks.studies import force_phase as fp


def _episode(depths, fz, success=True):
    w = np.zeros((len(depths), 6))
    w[:, 2] = fz
    w[:, 0] = 0.1
    return {"depth": np.array(depths, float), "wrench": w, "reward": np.ones(len(depths)),
            "gains": np.tile([1e-5, 2e-5, 6e-6], (len(depths), 1)), "success": success, "start": np.zeros(6)}


def test_the_maximum_is_placed_in_the_phase_of_its_step_and_failures_are_left_out():
    eps = [_episode([-0.3, -0.01, 0.05, 0.3, 2.0], [0.0, 3.0, 1.0, 0.5, 0.2]),   # F_z peaks on the top face
           _episode([-0.3, 0.02, 0.2, 1.0, 2.0], [0.0, 0.4, 0.6, 1.2, 0.9]),    # ... in the middle
           _episode([-0.3, 0.0], [0.0, 9.0], success=False)]                     # a failure: not counted
    s = fp.summarise(eps)
    fz = s["axes"]["F_z"]
    assert s["successes"] == 2 and fz["mean_max"] == pytest.approx(2.1)
    assert fz["phase_share"] == {"above": 0.5, "chamfer": 0.0, "entry": 0.0, "middle": 0.5, "deep": 0.0}
    assert fz["mean_max_by_phase"]["above"] == pytest.approx(3.0) and fz["mean_max_by_phase"]["chamfer"] is None
    assert sum(s["axes"]["F_x"]["phase_share"].values()) == pytest.approx(1.0)
    # every step of a successful episode is in one phase: steps and reward add up to the episode's
    assert sum(p["steps_mean"] for p in s["phases"].values()) == pytest.approx(5.0)
    assert sum(p["reward_mean"] for p in s["phases"].values()) == pytest.approx(5.0)
    assert s["phases"]["above"]["abs_mean"]["F_z"] == pytest.approx(1.0)  # (0 + 3 + 0) / 3 steps above the mouth
    assert s["phases"]["deep"]["gains_mean"]["k_Fz"] == pytest.approx(6e-6)


def test_common_maxima_compare_the_episodes_every_method_passed_on_the_same_starts():
    a = [_episode([-0.1, 0.5], [0.0, 1.0]), _episode([-0.1, 0.5], [0.0, 3.0])]
    b = [_episode([-0.1, 0.5], [0.0, 2.0]), _episode([-0.1, 0.5], [0.0, 9.0], success=False)]
    c = fp.common_maxima({"pd": a, "cp": b})
    assert c["episodes"] == 1 and c["mean_max"]["pd"]["F_z"] == 1.0 and c["mean_max"]["cp"]["F_z"] == 2.0
    b[0]["start"] = np.ones(6)  # other starts: not comparable
    assert fp.common_maxima({"pd": a, "cp": b}) is None


def test_the_study_runs_fvfc_cp_in_the_cell_and_refuses_a_bad_run(tmp_path, capsys, monkeypatch):
    import sys

    out = tmp_path / "fp.json"
    argv = ["--task", "T4", "--episodes", "2", "--result", str(out)]
    monkeypatch.setattr(sys, "argv", [fp.__file__, *argv])  # as python -m benchmarks.studies.force_phase
    fp.main(argv)
    r = json.loads(out.read_text())
    assert r["cell"] == "realistic" and r["methods"]["fvfc-cp"]["episodes"] == 2
    assert r["provenance"]["command"].startswith("python -m benchmarks.studies.force_phase")
    with pytest.raises(SystemExit) as e:
        fp.main(["--run", f"fvfc-mtrl={tmp_path}"])
    assert e.value.code == 2 and "expected METHOD=RUN_DIR" in capsys.readouterr().err
