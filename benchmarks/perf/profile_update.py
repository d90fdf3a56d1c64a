"""Where one learner update goes: ``torch.profiler`` per phase, op count, FLOPs against the matmul peak.

For each preset (``--presets``, default ``default,paper``; 4 tasks, obs (5, 40), action 10, the preset's
mini-batch per task) and each update path (``--paths``: ``loss.update_path`` ``reference`` and ``fused``, both
with ``loss.lstm_recurrence: compiled`` as ``fitrl train`` runs them; ``--recurrence eager``: both eager) this script

* times ``--timed`` updates without a profiler (ms per update: median and IQR over single updates);
* profiles ``--updates`` more with ``torch.profiler`` (CPU): per phase (the ``update/...``
  ``record_function`` labels of :mod:`fitrl.training.update` and :mod:`fitrl.losses.task_gradients`),
  the CPU time inside the label and the ``aten::`` ops dispatched inside it, per update; "other" is
  the rest of the update (zero_grad, stats, Python). Profiling adds a per-op cost, so the phases'
  sum exceeds the un-profiled time: the percentages are of the profiled update;
* counts the update's matmul FLOPs (``torch.utils.flop_counter.FlopCounterMode`` over one eager
  reference update: mm/bmm/addmm forward and backward; elementwise work is not counted);
* measures the fp32 matmul peak of this machine with the same threads: ``torch.mm`` of two
  ``--peak-n`` square matrices, best and median of ``--peak-reps`` (GFLOP/s = 2 n³ / s),

and reports achieved GFLOP/s = matmul FLOPs / median ms. Torch threads: ``--threads`` (default 1, as
``fitrl train``). Prints one JSON object and writes it with its ``provenance`` to
``benchmarks/results/profile_update.json`` (``--result PATH``; ``-``: print only). Example::

    python -m benchmarks.perf.profile_update
    python -m benchmarks.perf.profile_update --presets default --updates 10 --result -
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
import warnings
from collections import defaultdict

import torch
from torch.profiler import ProfilerActivity, profile, record_function
from torch.utils.flop_counter import FlopCounterMode
from torchrl.objectives import ValueEstimators

from fitrl.common.provenance import write_and_print
from fitrl.common.validate import check_choice, check_int
from fitrl.losses import MTSACLoss
from fitrl.models.networks import NETWORK_PRESETS, make_actor, make_qvalue, network_kwargs
from fitrl.training.update import UPDATES, SACUpdater

from benchmarks import RESULTS
from benchmarks.perf.ab import spread
from benchmarks.perf.learner import make_batch

warnings.filterwarnings("ignore")

OBS, ACTION, TASKS = (5, 40), 10, 4


def matmul_peak(n: int, reps: int) -> dict:
    """fp32 ``torch.mm`` of two ``n x n`` matrices: best and median GFLOP/s over ``reps`` calls."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    torch.mm(a, b)  # warm-up
    secs = []
    for _ in range(reps):
        t0 = time.perf_counter()
        torch.mm(a, b)
        secs.append(time.perf_counter() - t0)
    flops = 2.0 * n ** 3
    return {"n": n, "reps": reps, "gflops_best": round(flops / min(secs) / 1e9, 1),
            "gflops_median": round(flops / statistics.median(secs) / 1e9, 1)}


def _updater(preset: str, path: str, compiled: bool, seed: int = 0) -> SACUpdater:
    torch.manual_seed(seed)
    kw = network_kwargs(preset)
    actor = make_actor(OBS, ACTION, **kw)
    qs = [make_qvalue(OBS, ACTION, **kw) for _ in range(2)]
    loss = MTSACLoss(copy.deepcopy(actor), qs, num_tasks=TASKS, compile_recurrence=compiled)
    loss.make_value_estimator(ValueEstimators.TD0, gamma=0.99)
    return SACUpdater(loss, pcgrad=True, tau=0.005, update_path=path)


def matmul_flops(preset: str, batch, path: str = "fused") -> dict:
    """Matmul FLOPs of one eager update of ``path`` (forward and backward), total and per op."""
    up = _updater(preset, path, compiled=False)
    up.update(batch.clone())
    counter = FlopCounterMode(display=False)
    with counter:
        up.update(batch.clone())
    by_op = {str(op): int(f) for op, f in counter.get_flop_counts().get("Global", {}).items()}
    return {"total": int(counter.get_total_flops()), "by_op": dict(sorted(by_op.items()))}


def _descendant_ops(event) -> int:
    n = 0
    stack = list(event.cpu_children)
    while stack:
        e = stack.pop()
        if e.name.startswith("aten::"):
            n += 1
        stack.extend(e.cpu_children)
    return n


def profile_path(up: SACUpdater, batch, updates: int, timed: int, warmup: int) -> dict:
    """Un-profiled ms per update, then the per-phase profile of ``updates`` updates."""
    for _ in range(warmup):  # the first call compiles (seconds to minutes); not timed
        up.update(batch)
    ms = []
    for _ in range(timed):
        t0 = time.perf_counter()
        up.update(batch)
        ms.append(1e3 * (time.perf_counter() - t0))
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(updates):
            with record_function("update"):
                up.update(batch)
    phase_us: dict[str, float] = defaultdict(float)
    phase_ops: dict[str, int] = defaultdict(int)
    total_us, total_ops = 0.0, 0
    for e in prof.events():
        if e.name == "update":
            total_us += e.cpu_time_total
            total_ops += _descendant_ops(e)
        elif e.name.startswith("update/"):
            phase_us[e.name[len("update/"):]] += e.cpu_time_total
            phase_ops[e.name[len("update/"):]] += _descendant_ops(e)
    # nested labels (the reference path's task_gradients parts sit inside update/task_gradients)
    nested = {"next_actions", "actor_forward", "target", "critic_forward", "backward"}
    if "task_gradients" in phase_us:
        inner_us = sum(v for k, v in phase_us.items() if k in nested)
        inner_ops = sum(v for k, v in phase_ops.items() if k in nested)
        phase_us["task_gradients (losses, checks, rest)"] = phase_us.pop("task_gradients") - inner_us
        phase_ops["task_gradients (losses, checks, rest)"] = phase_ops.pop("task_gradients") - inner_ops
    rest_us = total_us - sum(phase_us.values())
    rest_ops = total_ops - sum(phase_ops.values())
    rows = [{"phase": k, "ms": round(v / 1e3 / updates, 3), "pct": round(100 * v / total_us, 1),
             "aten_ops": round(phase_ops[k] / updates)} for k, v in phase_us.items()]
    rows.append({"phase": "other", "ms": round(rest_us / 1e3 / updates, 3), "pct": round(100 * rest_us / total_us, 1),
                 "aten_ops": round(rest_ops / updates)})
    s = spread(ms, digits=2)
    return {"ms_per_update_median": s["median"], "ms_per_update_iqr": s["iqr"], "timed_updates": timed,
            "profiled_ms_per_update": round(total_us / 1e3 / updates, 2),
            "aten_ops_per_update": round(total_ops / updates), "phases": rows}


def run(args: argparse.Namespace) -> dict:
    torch.set_num_threads(args.threads)
    peak = matmul_peak(args.peak_n, args.peak_reps)
    out: dict = {"config": {"presets": args.presets, "paths": args.paths, "tasks": TASKS, "obs": list(OBS),
                            "action_dim": ACTION, "threads": args.threads, "updates_profiled": args.updates,
                            "updates_timed": args.timed, "warmup_updates": args.warmup,
                            "lstm_recurrence": args.recurrence},
                 "matmul_peak": peak, "presets": {}}
    for preset in args.presets:
        torch.manual_seed(0)
        batch = make_batch(TASKS, NETWORK_PRESETS[preset]["batch_per_task"], OBS[0], OBS[1], ACTION)
        flops = matmul_flops(preset, batch)
        res = {"batch_per_task": NETWORK_PRESETS[preset]["batch_per_task"], "matmul_flops_per_update": flops,
               "paths": {}}
        for path in args.paths:
            up = _updater(preset, path, compiled=args.recurrence == "compiled")
            r = profile_path(up, batch, args.updates, args.timed, args.warmup)
            r["achieved_gflops"] = round(flops["total"] / (r["ms_per_update_median"] / 1e3) / 1e9, 2)
            r["achieved_over_peak"] = round(r["achieved_gflops"] / peak["gflops_best"], 4)
            res["paths"][path] = r
        out["presets"][preset] = res
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--presets", default="default,paper", help="comma-separated NETWORK_PRESETS names")
    p.add_argument("--paths", default=",".join(UPDATES), help="comma-separated loss.update_path values")
    p.add_argument("--recurrence", choices=["compiled", "eager"], default="compiled",
                   help="loss.lstm_recurrence of both paths (compiled: the fused path's graphs are compiled too)")
    p.add_argument("--updates", type=int, default=20, help="profiled updates per path")
    p.add_argument("--timed", type=int, default=30, help="un-profiled timed updates per path")
    p.add_argument("--warmup", type=int, default=3, help="untimed updates first (the first compiles)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (fitrl train: 1)")
    p.add_argument("--peak-n", type=int, default=2048, help="matrix size of the matmul peak")
    p.add_argument("--peak-reps", type=int, default=10, help="timed torch.mm calls of the peak")
    p.add_argument("--result", default=None, help="where the JSON goes (default benchmarks/results/"
                                                  "profile_update.json; '-': print only)")
    args = p.parse_args(argv)
    try:
        for name, lo in (("updates", 1), ("timed", 1), ("warmup", 1), ("threads", 1), ("peak_n", 1),
                         ("peak_reps", 1)):
            check_int(f"--{name.replace('_', '-')}", getattr(args, name), lo=lo)
        args.presets = [check_choice("--presets", s, sorted(NETWORK_PRESETS)) for s in args.presets.split(",")]
        args.paths = [check_choice("--paths", s, UPDATES) for s in args.paths.split(",")]
    except ValueError as e:
        p.error(str(e))
    write_and_print(args.result or RESULTS / "profile_update.json", run(args), indent=None)


if __name__ == "__main__":
    main()
