"""``fitrl run-job ROOT NAME``: one job of a parallel ``fitrl run`` (what its scheduler starts).

``ROOT`` is a ``fitrl run`` folder (its ``run_config.yaml`` is the config); ``NAME`` one of its jobs
(:func:`fitrl.pipeline.jobs.pipeline_jobs`: ``physics``, ``train-mtrl``, ``train-dr``, ``distill``,
``eval-<method>``, ``eval-merge``, ``report``, …). Finished work is skipped, a training with a
checkpoint resumes; the job's record goes to ``ROOT/jobs/NAME.json``. The job holds ``ROOT``'s lock, or
shares it with the ``fitrl run`` that started it (:mod:`fitrl.common.lock`).

    python -m fitrl run-job runs/quick train-dr --sim-threads 1
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from fitrl.common.lock import check_free, hold
from fitrl.pipeline.config import load_saved_run_config
from fitrl.pipeline.jobs import run_job
from fitrl.training.config import ConfigError

__all__ = ["add_parser", "limit_sim_threads"]


def limit_sim_threads(n: int) -> None:
    """Step every MuJoCo batch of this process on ``n`` threads (``$FITRL_SIM_THREADS``; ``BatchSim``'s
    default is min(2, cpus)): a job beside others on 2 cores uses one, as it uses one torch thread.
    Measured under load, two processes stepping N = 8 on one thread each made 6.1k control steps/s
    together, on two threads each 4.4k."""
    import os

    from fitrl.envs.batch_sim import SIM_THREADS_ENV

    if n < 1:
        raise ValueError(f"--sim-threads={n}: expected an integer >= 1")
    os.environ[SIM_THREADS_ENV] = str(n)


def _run(args: argparse.Namespace) -> int:
    root = Path(args.root)
    saved = root / "run_config.yaml"
    if not saved.exists():
        raise ConfigError(f"{root} is not a fitrl run folder (no run_config.yaml)")
    check_free(root)
    cfg = load_saved_run_config(saved)
    if args.sim_threads is not None:
        limit_sim_threads(args.sim_threads)
    with hold(root):
        info = run_job(root, cfg, args.name, echo=lambda m: print(m, file=sys.stderr, flush=True))
    print(json.dumps(info, default=str))
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("run-job", help="one job of a parallel fitrl run (started by fitrl run with jobs >= 2)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("root", help="the fitrl run folder (holds run_config.yaml)")
    p.add_argument("name", help="the job, e.g. train-mtrl, eval-fbcc, report")
    p.add_argument("--sim-threads", type=int, default=None, help="MuJoCo batch threads (default: min(2, cpus))")
    p.set_defaults(func=_run)
