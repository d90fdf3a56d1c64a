"""Collection on Ray vs in-process, side by side in one run; per-worker overheads; a training on each.

(1) Collection only (no learner, no updates): the default training env (4 subtasks, N = 8 slots,
analytic vision, realistic variation) and the default actor (after warm-up: LSTM inference every
step) stepped by (a) the in-process ``torchrl.collectors.Collector`` (``local``), (b) TorchRL's
synchronous RayCollector with 1 worker stepping all 8 slots (``ray1``) and (c) with 2 workers of 4
slots each (``ray2``), for each ``frames_per_env`` k of ``--frames-per-env`` (a batch is N x k
transitions). All sides are built once, then run in interleaved blocks (``benchmarks/perf/ab.py``), so
the machine's drifts hit every side alike; rates are env steps (transitions) per second.

(2) Per-worker overheads, in ms: ``ray.init`` of a local cluster; building the collector (actor
start, env build) and its first weight sync; a weight push (``update_policy_weights_``) of the
default and of the paper-size actor; a batch's transfer and scheduling (the driver's round trip of a
worker's ``next()`` minus that call's own duration on the worker). Peak resident memory per worker
process and of this (driver) process.

(3) ``projection``: with the learner's ms/update (the ``learner`` block of ``make bench``'s
``benchmarks/results/bench_all.json``, written by :mod:`benchmarks.perf.run_all`) and each
preset's ``utd``, the number of workers at which the learner becomes the bottleneck (:func:`projection`).

(4) Training: the quick config (``configs/quick.yaml``) for ``--train-steps`` steps, ``backend=local``
and ``backend=ray`` (2 workers), for each of ``--seeds``; each final actor is then evaluated on the
same ``--eval-trials`` seeded episodes per task. A Ray run collects other episodes than the local
run of its seed (each worker has its own env seed), so the difference of the mean successes is
compared with the seed-to-seed spread (``diff_se``: pooled run-to-run sd x sqrt(2 / seeds)).

Usage: python -m benchmarks.perf.ray_collection [--frames-per-env 2,16] [--batches 6] [--pairs 3]
       [--train-steps 2000] [--eval-trials 20] [--seeds 0,1] [--result PATH]

Writes ``benchmarks/results/ray_collection.json`` (with its ``provenance``) unless ``--result`` says
otherwise (``-``: no file) and prints it.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import resource
import tempfile
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fitrl.collectors.factory import make_collector
from fitrl.collectors.ray_collection import RaySession, RayWorkers, WorkerEnv, split_slots, worker_seeds
from fitrl.collectors.schedule import CollectionPolicy
from fitrl.common.provenance import write_and_print
from fitrl.common.validate import check_int
from fitrl.training.config import load_config
from fitrl.training.factory import collection_envs, make_env, make_networks, make_task_setup

from benchmarks import RESULTS
from benchmarks.perf.ab import interleave, repeat, spread

RESULT = RESULTS / "ray_collection.json"
LEARNER = RESULTS / "bench_all.json"  # benchmarks.perf.run_all: its "learner" block holds the ms per update
N_SLOTS = 8


def _timed_next(collector) -> tuple[float, Any]:
    """Runs on a worker (pickled by value from this script): one batch and how long it took there."""
    t0 = time.perf_counter()
    td = collector.next()
    return time.perf_counter() - t0, td


def _policy(cfg, setup, preset: str | None = None) -> CollectionPolicy:
    env = make_env(cfg, setup, num_envs=1, seed=0, slot_tasks=[0])
    obs, adim = tuple(env.observation_spec["observation"].shape[-2:]), int(env.action_spec.shape[-1])
    if preset is not None:
        cfg = load_config(None, [f"network.preset={preset}"])
    actor, _ = make_networks(cfg, obs, adim)
    return CollectionPolicy(actor, adim, 0.1, torch.Generator().manual_seed(5), warming_up=False)


def _ray_side(cfg, setup, session: RaySession, policy, workers: int, slot_tasks: list[int], k: int):
    slots = split_slots(slot_tasks, workers)
    fns = [WorkerEnv(partial(make_env, cfg, setup, num_envs=len(s), seed=es, slot_tasks=s))
           for s, es in zip(slots, worker_seeds(0, workers))]
    w = RayWorkers(fns, session, worker_seeds(5, workers), slots, [t.name for t in setup.train])
    return w.make_collector(policy, len(slot_tasks) * k)


def _transfer_ms(ray, collector, times: int) -> dict:
    """Driver round trip of a worker's ``next()`` minus its duration on the worker (ms, per batch)."""
    over, work = [], []
    for _ in range(times):
        t0 = time.perf_counter()
        refs = [a.__ray_call__.remote(_timed_next) for a in collector.inner.remote_collectors]
        out = ray.get(refs)
        rt = time.perf_counter() - t0
        w = max(x[0] for x in out)
        work.append(1e3 * w)
        over.append(1e3 * (rt - w))
    return {"overhead_ms": spread(over, 2), "worker_collect_ms": spread(work, 2), "batches": times}


def _push_ms(collector, times: int) -> dict:
    ms = []
    for _ in range(times):
        t0 = time.perf_counter()
        collector.push_weights(force=True)
        ms.append(1e3 * (time.perf_counter() - t0))
    return spread(ms, 2)


def collection(ks: list[int], batches: int, pairs: int, push_times: int) -> dict:
    import ray

    cfg = load_config(None, [f"collection.num_envs={N_SLOTS}"])
    setup = make_task_setup(cfg)
    _, slot_tasks, _ = collection_envs(cfg, setup)
    policy = _policy(cfg, setup)
    n_params = sum(p.numel() for p in policy.parameters())
    t0 = time.perf_counter()
    # 3 logical CPUs so that ray1 (1 worker) and ray2 (2 workers) stay up together for the interleaving;
    # idle actors cost no CPU, and only one side steps at a time
    ray.init(address="local", num_cpus=3, include_dashboard=False, log_to_driver=False,
             object_store_memory=512 * 1024**2)
    init_ms = 1e3 * (time.perf_counter() - t0)
    session = RaySession(address=None, owns=False, cpus=3.0)
    out: dict[str, Any] = {"slots": N_SLOTS, "tasks": [t.name for t in setup.train], "policy_params": n_params,
                           "ray_init_ms": round(init_ms, 1), "per_k": {}}
    try:
        for k in ks:
            fpb = N_SLOTS * k
            local = make_collector(make_env(cfg, setup, num_envs=N_SLOTS, seed=0, slot_tasks=slot_tasks), policy, fpb)
            sides = {"local": local}
            built = {}
            for w in (1, 2):
                sides[f"ray{w}"] = c = _ray_side(cfg, setup, session, policy, w, slot_tasks, k)
                built[f"ray{w}"] = {"build_ms": round(1e3 * c.stats["build_s"], 1),
                                    "first_sync_ms": round(1e3 * c.stats["first_sync_s"], 1)}
            its = {name: iter(c) for name, c in sides.items()}
            blocks = {name: repeat(lambda it=it: float(next(it).numel()), batches) for name, it in its.items()}
            res = interleave(blocks, pairs=pairs, warmup=1)
            row: dict[str, Any] = {"frames_per_batch": fpb,
                                   "steps_per_s": {n: res.side(n) for n in sides},
                                   "ratio_ray1_vs_local": res.ratio_stats("ray1", "local"),
                                   "ratio_ray2_vs_local": res.ratio_stats("ray2", "local"),
                                   "ratio_ray2_vs_ray1": res.ratio_stats("ray2", "ray1")}
            for w in (1, 2):
                c = sides[f"ray{w}"]
                row[f"ray{w}"] = {**built[f"ray{w}"], "batch_transfer": _transfer_ms(ray, c, 10),
                                  "weight_push_ms": _push_ms(c, push_times),
                                  "worker_peak_rss_mb": [round(x, 1) for x in c.worker_memory_mb()]}
            out["per_k"][str(k)] = row
            local.shutdown()
            for w in (1, 2):
                sides[f"ray{w}"].inner.shutdown()
        paper = _policy(cfg, setup, "paper")
        c = _ray_side(cfg, setup, session, paper, 2, slot_tasks, 1)
        out["paper_actor_push"] = {"policy_params": sum(p.numel() for p in paper.parameters()),
                                   "workers": 2, "weight_push_ms": _push_ms(c, push_times)}
        c.inner.shutdown()
    finally:
        ray.shutdown()
    out["driver_peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)
    return out


def training(steps: int, eval_trials: int, seeds: list[int]) -> dict:
    """The quick config on each backend and seed for ``steps`` steps, then the same seeded evaluation of
    each final actor. The Ray run collects other episodes than the local one (each worker has its own
    env seed), so the noise to compare against is the seed-to-seed spread, measured here too."""
    from fitrl.envs.variation import VariationConfig
    from fitrl.evaluation.evaluate import evaluate_method
    from fitrl.training import loop
    from fitrl.training.run import run_train

    built = []
    build = loop.build_trainer
    loop.build_trainer = lambda *a, **kw: built.append(build(*a, **kw)) or built[-1]
    out: dict[str, Any] = {"config": "quick", "steps": steps, "seeds": seeds, "eval_trials_per_task": eval_trials,
                           "eval_seed": 2000, "runs": {}}
    quiet = ["logger.wandb=false", "logger.progress=false", f"total_steps={steps}", "eval.interval=0",
             "checkpoint.interval=0"]
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for seed in seeds:
                for backend in ("local", "ray"):
                    over = quiet + [f"seed={seed}", f"collection.backend={backend}"] + (
                        ["collection.workers=2"] if backend == "ray" else [])
                    run = Path(tmp) / f"{backend}-s{seed}"
                    s = run_train(over, config="quick", run_dir=str(run), echo=lambda m: None)
                    t = built[-1]
                    cells, _ = evaluate_method("fvfc-mtrl", list(t.setup.train), eval_trials, out["eval_seed"],
                                               VariationConfig.from_name(str(t.cfg.env.variation)),
                                               vision=str(t.cfg.env.vision), run_dir=str(run), which="final")
                    n = eval_trials * len(cells)
                    p = float(np.mean([c.success_rate for c in cells]))
                    row = {"wall_s": s["wall_s"], "env_steps_per_s": s["env_steps_per_s"],
                           "collect_steps_per_s": s["collect_steps_per_s"], "updates": s["updates"],
                           "update_ms": s["update_ms"], "buffer_counts": s["buffer_counts"],
                           "eval_success": round(p, 4), "eval_success_se": round(math.sqrt(p * (1 - p) / n), 4),
                           "eval_success_per_task": {c.task: c.success_rate for c in cells},
                           "eval_reward": round(float(np.mean([c.mean_reward for c in cells])), 3)}
                    if backend == "ray":
                        c = t.env.collector
                        row["ray"] = {"init_ms": round(1e3 * t.env.session.init_s, 1),
                                      "build_ms": round(1e3 * c.stats["build_s"], 1),
                                      "first_sync_ms": round(1e3 * c.stats["first_sync_s"], 1),
                                      "pushes": c.stats["pushes"], "push_ms": spread(c.stats["push_ms"], 2),
                                      "batch_wait_ms": spread(c.stats["wait_ms"], 2),
                                      "frames_per_worker": c.frames.sum(1).tolist()}
                    out["runs"][f"{backend}-s{seed}"] = row
    finally:
        loop.build_trainer = build
    succ = {b: [out["runs"][f"{b}-s{s}"]["eval_success"] for s in seeds] for b in ("local", "ray")}
    mean = {b: float(np.mean(v)) for b, v in succ.items()}
    out["eval_success_mean"] = {b: round(m, 4) for b, m in mean.items()}
    out["eval_success_diff_ray_minus_local"] = round(mean["ray"] - mean["local"], 4)
    if len(seeds) > 1:  # run-to-run sd pooled over both backends; SE of the difference of the two means
        var = np.mean([np.var(v, ddof=1) for v in succ.values()])
        se = math.sqrt(var * 2 / len(seeds))
        out["seed_sd_pooled"] = round(math.sqrt(var), 4)
        out["diff_se"] = round(se, 4)
        out["within_2_se"] = bool(abs(mean["ray"] - mean["local"]) <= 2 * se + 1e-12)
    return out


def projection(coll: dict, learner_file: Path = LEARNER) -> dict:
    """Where the learner becomes the bottleneck, from this run's collection numbers and the learner's
    measured ms/update at each preset's ``utd``: ``learner.<label>.mtsac.ms_per_update`` of ``learner_file``
    (``make bench``'s ``bench_all.json``; label ``default``: 1 torch thread as ``fitrl train``, ``paper_threads2``).

    The RayCollector here is synchronous: a round is ``n k / r_w`` (every worker steps its ``n`` slots
    for ``k`` steps at ``r_w`` steps/s, all at once) + the batch overhead ``o`` + ``W n k x utd``
    updates of ``t_upd`` + one weight push. Collection and updates do not overlap, so with ``W`` workers
    throughput = ``W n k / (n k / r_w + o + W n k utd t_upd + push)``; collection stops being the larger
    part at ``W* = 1 / (r_w utd t_upd)`` workers, and ``W -> inf`` tends to ``1 / (utd t_upd)``.
    """
    import json

    learner = json.loads(learner_file.read_text())["learner"]
    k = max(coll["per_k"], key=int)
    row = coll["per_k"][k]
    n, kk = coll["slots"], int(k)
    # one worker stepping all n slots, timed on the worker (the round trip's extra is o)
    r_w = 1e3 * n * kk / row["ray1"]["batch_transfer"]["worker_collect_ms"]["median"]
    r_local = row["steps_per_s"]["local"]["median"]
    o = row["ray1"]["batch_transfer"]["overhead_ms"]["median"]
    out: dict[str, Any] = {"frames_per_env": kk, "slots_per_worker": n, "worker_steps_per_s": round(r_w, 1),
                           "local_steps_per_s": r_local, "batch_overhead_ms": o, "presets": {}}
    for preset, key, config in (("default", "default", None), ("paper", "paper_threads2", "paper")):
        t_upd = float(learner[key]["mtsac"]["ms_per_update"])
        utd = float(load_config(config, []).utd)
        push = (row["ray2"]["weight_push_ms"]["median"] if preset == "default"
                else coll["paper_actor_push"]["weight_push_ms"]["median"])
        learner_ms = utd * t_upd  # per collected transition
        f = n * kk

        def rate(w: int) -> float:
            return w * f / (1e3 * f / r_w + o + w * f * learner_ms + push) * 1e3

        local = f / (1e3 * f / r_local + f * learner_ms) * 1e3
        out["presets"][preset] = {
            "ms_per_update": t_upd, "learner_file_key": key, "utd": utd, "learner_ms_per_transition": learner_ms,
            "worker_ms_per_transition": round(1e3 / r_w, 3), "weight_push_ms": push,
            "workers_at_learner_bottleneck": round(1e3 / (r_w * learner_ms), 3),
            # the utd below which one worker's collection, not the learner, is the larger part of a round
            "utd_at_balance_one_worker": round(1e3 / (r_w * t_upd), 4),
            "train_steps_per_s_local": round(local, 2),
            "train_steps_per_s_ray": {str(w): round(rate(w), 2) for w in (1, 2, 4, 8, 16, 32)},
            "ceiling_steps_per_s": round(1e3 / learner_ms, 2)}
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames-per-env", default="2,16", help="k values (a batch is 8 x k transitions)")
    p.add_argument("--batches", type=int, default=6, help="batches per block")
    p.add_argument("--pairs", type=int, default=3, help="measured rounds (one block per side each)")
    p.add_argument("--pushes", type=int, default=20, help="weight pushes timed per side")
    p.add_argument("--train-steps", type=int, default=2000, help="quick-config training steps per backend (0: skip)")
    p.add_argument("--eval-trials", type=int, default=20, help="seeded evaluation episodes per task")
    p.add_argument("--seeds", default="0,1", help="training seeds per backend")
    p.add_argument("--result", default=str(RESULT), help="output JSON ('-': none)")
    args = p.parse_args(argv)
    for name in ("batches", "pairs", "pushes", "eval_trials"):
        check_int(f"--{name.replace('_', '-')}", getattr(args, name), lo=1)
    check_int("--train-steps", args.train_steps, lo=0)
    ks = [int(x) for x in args.frames_per_env.split(",") if x.strip()]
    for k in ks:
        check_int("--frames-per-env", k, lo=1)
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    os.environ.setdefault("WANDB_MODE", "disabled")
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    out: dict[str, Any] = {"measured": "shared 2-core machine (other jobs running): compare sides of one run only",
                           "torch_threads": 1, "collection": collection(ks, args.batches, args.pairs, args.pushes)}
    out["projection"] = projection(out["collection"])
    if args.train_steps:
        out["training"] = training(args.train_steps, args.eval_trials, [int(x) for x in args.seeds.split(",")])
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    write_and_print(args.result, out)


if __name__ == "__main__":
    main()
