"""Soak benchmark: a long ``fitrl train`` run (collection + updates + evaluations + checkpoints) at a
reduced network size; does memory stay flat once the replay buffers are full, and do file handles leak?

Runs the real training loop (:func:`fitrl.training.run.run_train`, configs/default.yaml with the
``tiny`` network preset, a small ``utd`` and small per-task buffers so they fill early) and, every
``--every`` collected env steps, samples this process's resident memory (``/proc/self/status``:
``VmRSS`` = ``RssAnon`` + ``RssFile`` + ``RssShmem``; the memmap replay buffers count as ``RssFile``)
and its open file descriptors (``/proc/self/fd``). The sampler wraps ``Trainer.collect`` (it adds one
``/proc`` read per 10k steps, nothing else).

Writes ``benchmarks/results/soak.json`` (``--result``): the curve (one row per sample: step, RSS
total / anon / file MiB, open fds, buffer counts, seconds), start / peak / end RSS, the step where
every task buffer was full, the RSS there, and the growth after it::

    growth_after_full_pct       = 100 * (end RSS - RSS at full) / RSS at full
    peak_growth_after_full_pct  = 100 * (max RSS after full - RSS at full) / RSS at full
    rss_slope_after_full_mib_per_100k_steps: least-squares slope of RSS over the samples after full
    rss_slope_last_half_mib_per_100k_steps: the same over the last half of all samples (steady state:
        after the first evaluation's and checkpoint's one-time allocations)

``flat`` is ``growth_after_full_pct <= --goal-pct`` (5) and ``fds_flat``: no more fds other than those on
``logs/`` at the end than when the buffers filled, and never more open handles on ``logs/`` than files
there (TorchRL's ``CSVLogger`` keeps one handle per scalar CSV, plus its hparams text; a scalar's first
value, e.g. a task's first finished episode, opens one). Examples::

    python -m benchmarks.perf.soak                                   # 300k steps, 4 x 25k buffers (~20 min, 1 core)
    python -m benchmarks.perf.soak --steps 30000 --capacity 2500 --result /tmp/soak_check.json   # a quick check
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("WANDB_MODE", "disabled")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from fitrl.common.provenance import write_and_print  # noqa: E402
from fitrl.common.validate import check_int, check_number  # noqa: E402
from benchmarks import RESULTS



def proc_memory() -> dict[str, float]:
    """Resident memory of this process in MiB (``/proc/self/status``)."""
    out = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        key, _, rest = line.partition(":")
        if key in ("VmRSS", "RssAnon", "RssFile", "RssShmem", "VmHWM"):
            out[key] = int(rest.split()[0]) / 1024.0  # kB -> MiB
    return out


def open_fds(log_dir: Path) -> tuple[int, int]:
    """(all open fds, those on files under ``log_dir``): TorchRL's ``CSVLogger`` keeps one file per
    scalar name open for appending, so that part grows with the number of names, once each."""
    total = logs = 0
    prefix = str(log_dir.resolve()) + os.sep
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:  # the fd of the listdir itself, closed meanwhile
            continue
        total += 1
        logs += target.startswith(prefix)
    return total, logs


class Sampler:
    """Every ``every`` collected steps: RSS, open fds, buffer counts (rows of the curve)."""

    def __init__(self, every: int, log_dir: Path) -> None:
        self.every, self.next, self.t0, self.log_dir = every, every, time.perf_counter(), log_dir
        self.rows: list[dict] = []

    def sample(self, step: int, counts: list[int]) -> None:
        m = proc_memory()
        fds, log_fds = open_fds(self.log_dir)
        self.rows.append({"step": step, "rss_mib": round(m["VmRSS"], 1), "rss_anon_mib": round(m["RssAnon"], 1),
                          "rss_file_mib": round(m["RssFile"], 1), "open_fds": fds, "open_log_fds": log_fds,
                          "other_fds": fds - log_fds,
                          "log_files": sum(1 for f in self.log_dir.rglob("*") if f.is_file()),
                          "buffer_counts": counts, "seconds": round(time.perf_counter() - self.t0, 1)})

    def after_collect(self, trainer) -> None:
        from fitrl.collectors import buffer_counts

        if trainer.run.step >= self.next:
            self.sample(trainer.run.step, buffer_counts(trainer.buffers))
            self.next = (trainer.run.step // self.every + 1) * self.every


def _slope_per_100k(rows: list[dict]) -> float | None:
    """Least-squares slope of RSS (MiB) over env steps, per 100k steps."""
    if len(rows) < 2:
        return None
    xs, ys = [r["step"] for r in rows], [r["rss_mib"] for r in rows]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)
    return round(slope * 1e5, 2)


def summarise(rows: list[dict], capacity: int, goal_pct: float) -> dict:
    """Start / peak / end RSS and the growth after every buffer is full (see the module doc)."""
    rss = [r["rss_mib"] for r in rows]
    full = next((i for i, r in enumerate(rows) if min(r["buffer_counts"]) >= capacity), None)
    out = {"start_rss_mib": rss[0], "peak_rss_mib": max(rss), "end_rss_mib": rss[-1],
           "start_open_fds": rows[0]["open_fds"], "peak_open_fds": max(r["open_fds"] for r in rows),
           "end_open_fds": rows[-1]["open_fds"], "start_other_fds": rows[0]["other_fds"],
           "end_other_fds": rows[-1]["other_fds"], "buffers_full_at_step": None, "rss_at_full_mib": None,
           "growth_after_full_pct": None, "peak_growth_after_full_pct": None, "goal_pct": goal_pct, "flat": None}
    if full is not None and full < len(rows) - 1:
        at = rss[full]
        out.update(buffers_full_at_step=rows[full]["step"], rss_at_full_mib=at,
                   growth_after_full_pct=round(100.0 * (rss[-1] - at) / at, 2),
                   peak_growth_after_full_pct=round(100.0 * (max(rss[full:]) - at) / at, 2),
                   other_fds_at_full=rows[full]["other_fds"])
        out["rss_slope_after_full_mib_per_100k_steps"] = _slope_per_100k(rows[full:])
        out["rss_slope_last_half_mib_per_100k_steps"] = _slope_per_100k(rows[len(rows) // 2:])
        # fds: nothing but the logger's per-file handles may grow, and those never beyond one per log file
        fds_ok = (rows[-1]["other_fds"] <= rows[full]["other_fds"]
                  and all(r["open_log_fds"] <= r["log_files"] for r in rows))
        out["fds_flat"] = bool(fds_ok)
        out["flat"] = bool(out["growth_after_full_pct"] <= goal_pct and fds_ok)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=300_000, help="collected env steps (total_steps)")
    p.add_argument("--capacity", type=int, default=25_000, help="buffer.capacity_per_task (4 tasks)")
    p.add_argument("--every", type=int, default=10_000, help="sample RSS / fds every this many env steps")
    p.add_argument("--utd", type=float, default=0.05, help="updates per collected transition")
    p.add_argument("--num-envs", type=int, default=16, help="collection.num_envs (parallel slots)")
    p.add_argument("--eval-every", type=int, default=50_000, help="eval.interval (env steps), 2 trials per task")
    p.add_argument("--checkpoint-every", type=int, default=50_000, help="checkpoint.interval (buffers saved too)")
    p.add_argument("--storage", default="memmap", choices=["memmap", "lazy"], help="buffer.storage")
    p.add_argument("--goal-pct", type=float, default=5.0, help="allowed RSS growth after the buffers are full")
    p.add_argument("--run-dir", default=None, help="run folder (default: a temporary one, deleted after)")
    p.add_argument("--result", default=str(RESULTS / "soak.json"), help="result JSON ('-': none)")
    args = p.parse_args(argv)
    for name in ("steps", "capacity", "every", "num_envs", "eval_every", "checkpoint_every"):
        check_int(f"--{name.replace('_', '-')}", getattr(args, name), lo=1)
    check_number("--utd", args.utd, lo=0.0, open_lo=True)
    if args.steps < 2 * args.every:
        raise SystemExit(f"--steps={args.steps}: expected >= 2 x --every ({2 * args.every}) for a curve")

    import logging

    import torch

    from fitrl.training.run import run_train
    from fitrl.training.trainer import Trainer

    torch.set_num_threads(1)
    logging.getLogger("torchrl").setLevel(logging.WARNING)  # its INFO lines go to stdout, the JSON's place
    overrides = [f"total_steps={args.steps}", "network.preset=tiny", f"utd={args.utd}",
                 f"buffer.capacity_per_task={args.capacity}", f"buffer.storage={args.storage}",
                 "warmup_steps=2000", f"collection.num_envs={args.num_envs}", "collection.frames_per_env=4",
                 f"eval.interval={args.eval_every}", "eval.trials=2", f"checkpoint.interval={args.checkpoint_every}",
                 "logger.wandb=false", "logger.progress=false", "threads=1"]
    tmp = None
    if args.run_dir is None:
        tmp = tempfile.mkdtemp(prefix="fitrl-soak-")
        run_dir = Path(tmp) / "soak"
    else:
        run_dir = Path(args.run_dir)
    sampler = Sampler(args.every, run_dir / "logs")
    collect = Trainer.collect

    def collect_and_sample(self, batches):
        k = collect(self, batches)
        sampler.after_collect(self)
        return k

    Trainer.collect = collect_and_sample
    t0 = time.perf_counter()
    try:
        summary = run_train(overrides, run_dir=str(run_dir), echo=lambda m: print(m, file=sys.stderr, flush=True))
    finally:
        Trainer.collect = collect
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    wall = time.perf_counter() - t0
    out = {"overrides": overrides, "config": "default", "steps": summary["steps"], "updates": summary["updates"],
           "wall_s": round(wall, 1), "env_steps_per_s": round(summary["steps"] / wall, 1),
           "buffer_counts": summary["buffer_counts"], "every": args.every,
           **summarise(sampler.rows, args.capacity, args.goal_pct), "curve": sampler.rows}
    write_and_print(None if args.result == "-" else args.result, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
