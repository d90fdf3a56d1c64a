"""``make bench``: env-throughput and learner-update benchmarks, one JSON summary with the ratios
against their baselines (raw mujoco.batch loop, ParallelEnv, TorchRL SACLoss), each measured side by
side in the same run. Each benchmark runs in its own process (clean thread state)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def run(script: str, *args: str) -> dict:
    out = subprocess.check_output([sys.executable, str(HERE / script), *args], text=True)
    return json.loads(out[out.index("{"):])


def main() -> None:
    env = run("bench_env.py", "--sizes", "1,8,32", "--seconds", "3")
    learner = {p: run("bench_learner.py", "--preset", p) for p in ("default", "paper")}
    summary = {
        "env": env,
        "learner": learner,
        "ratios": {
            **{f"fitrl_vs_mujoco_batch_N{n}": r["ratio_fitrl_vs_batch"] for n, r in env["control_steps_per_s"].items()},
            **{f"fitrl_vs_parallel_env_N{n}": r["ratio_fitrl_vs_parallel_env"]
               for n, r in env["control_steps_per_s"].items()},
            # > 1: MTSAC + PCGrad does more updates per second than TorchRL's SACLoss on the same nets/batch
            **{f"mtsac_pcgrad_updates_per_s_over_sacloss_{p}": round(v["mtsac"]["updates_per_s"] / v["sac"]["updates_per_s"], 3)
               for p, v in learner.items()},
        },
    }
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
