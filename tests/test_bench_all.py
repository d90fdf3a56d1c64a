"""``make bench``: stdout is the JSON summary and nothing else; the same JSON goes to the result file.

Runs ``make bench BENCH_ARGS="--quick --result <tmp>"`` (tiny measurements, the full run's keys),
with ``-o .venv/.installed`` so that a stale install stamp never triggers a pip install from a test.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _finite_positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


@pytest.mark.slow  # every benchmark once, quick: a minute on 2 cores
@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
@pytest.mark.skipif(not (ROOT / ".venv" / "bin" / "python").exists(), reason="no .venv (make bench runs it)")
def test_make_bench_quick_prints_json_only(tmp_path):
    result = tmp_path / "bench_all.json"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run(["make", "--no-print-directory", "-o", ".venv/.installed", "bench",
                        f"BENCH_ARGS=--quick --result {result}"],
                       cwd=ROOT, capture_output=True, text=True, timeout=1500, env=env, check=False)  # a hang guard: a fresh clone compiles every graph (no Inductor cache)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout)  # the whole of stdout: no make echo, no progress lines
    assert out == json.loads(result.read_text())
    assert out["quick"] is True
    assert {"env", "learner", "ratios", "ratio_spreads", "wall_s", "provenance"} <= set(out)
    assert out["provenance"]["command"].startswith("python -m benchmarks.perf.run_all --quick")

    # the contract keys of the full run, filled (ParallelEnv left out in quick mode: null)
    for n in ("1", "8"):
        row = out["env"]["control_steps_per_s"][n]
        for k in ("fitrl", "fitrl_agent", "mujoco_batch", "mj_step_loop", "ratio_fitrl_vs_batch"):
            assert _finite_positive(row[k]), (n, k, row[k])
        assert row["ratio_fitrl_vs_parallel_env"] is None
        assert row["pairs"] == 2 and len(row["sides"]["fitrl"]["per_pair"]) == 2
        assert out["ratios"][f"fitrl_vs_mujoco_batch_N{n}"] == row["ratio_fitrl_vs_batch"]
        spread = out["ratio_spreads"][f"fitrl_agent_vs_mujoco_batch_N{n}"]
        lo, hi = spread["ratio_iqr"]
        assert lo <= spread["ratio_median"] <= hi and spread["pairs"] == 2
        # the output floor (physics + the step output, nothing computed) is measured; that it bounds the agent env
        # from above is a speed comparison, which the benchmark's numbers show and no test asserts
        assert _finite_positive(row["output_floor"])
        assert out["ratios"][f"output_floor_vs_mujoco_batch_N{n}"] == row["ratio_output_floor_vs_batch"]

    bd = out["env"]["transform_breakdown"]
    assert bd["num_envs"] == 8 and len(bd["per_transform_ms"]) >= 5
    # nested timers never exceed their parents: physics inside the base env's step, the transforms and
    # the base env inside TransformedEnv._step/_reset, those inside the whole step_and_maybe_reset
    base = bd["base_env_ms"]
    assert 0 < base["physics_step"] <= base["step"] and base["physics_reset"] <= base["reset"]
    assert bd["torchrl_glue_ms"]["inside_transformed_env"] >= 0
    assert bd["torchrl_glue_ms"]["envbase_step_and_maybe_reset"] >= 0
    assert bd["transforms_ms"] + base["total"] <= bd["total_ms"]
    assert all(v["total"] >= 0 for v in bd["per_transform_ms"].values())
    # the controller maps the policy's action to the robot command in its inverse pass
    assert any(k.endswith("FVFCController") and v["inv"] > 0 for k, v in bd["per_transform_ms"].items())

    for preset in ("default", "paper"):
        lr = out["learner"][preset]
        assert lr["config"]["threads"] == 1 and lr["pairs"] == 2
        for side in ("sac", "mtsac"):
            assert _finite_positive(lr[side]["updates_per_s"]) and _finite_positive(lr[side]["ms_per_update"])
        ratio = out["ratios"][f"mtsac_pcgrad_updates_per_s_over_sacloss_{preset}"]
        assert _finite_positive(ratio) and ratio == lr["ratio_median"]
        # per pair, the updates/s ratio is the inverse of the ms ratio (medians of 2 pairs: means)
        assert lr["ratio_mtsac_pcgrad_vs_sac"] == pytest.approx(
            sum(1 / x for x in lr["ratio_per_pair"]) / 2, rel=0.02)


def test_run_all_rejects_unknown_flags():
    r = subprocess.run([sys.executable, "-m", "benchmarks.perf.run_all", "--pairs", "3"],
                       capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 2 and "unrecognized arguments: --pairs 3" in r.stderr and r.stdout == ""
