"""Inside the fused step's compiled graphs: extern matmuls, Inductor's C++ kernels and the Python wrapper.

For ``loss.update_path: fused`` (:class:`fitrl.losses.fused.FusedStep`, compiled) at a preset's nets
(4 tasks, obs (5, 40), action 10, the preset's mini-batch per task), once per ReLU backward
(``--relu-grads``, default ``mask,sign``: the fused step as first landed, and now), this script

* runs three updates with Inductor's Python wrapper (``fused_cpp_wrapper=False``: its ``call`` is Python,
  so its kernels can be swapped out; the default C++ wrapper runs the same kernels), so Inductor generates (or loads from its cache) the two graphs' Python modules;
* takes the modules that appeared (``torch._inductor.codecache.PyCodeCache.modules``): the *step* graph
  (losses, per-task gradients, PCGrad; the module with the most extern matmul calls) and the *target*
  graph (the other one);
* counts in each module's ``call``: extern matmul calls (``extern_kernels.bmm/mm/addmm/baddbmm``), calls
  of Inductor's generated C++ kernels, and how many of those kernels write a ``bool`` buffer;
* records the inputs one real update passes to each module's ``call`` (copies with their strides) and
  the wall time the module's ``call`` takes inside ``--calls`` real updates (``in_update_ms``);
* times the module's ``call`` on those recorded inputs (``--inputs random``: the module's own
  ``get_args``, random values of the same shapes, as this script did first) in four modes, interleaved in ``--blocks`` rounds of
  ``--calls`` calls, by **thread CPU time** (``time.thread_time``: on a shared machine it counts this
  thread's own cycles, not the waits):
  ``full``; ``no_matmul`` (extern matmuls replaced by no-ops); ``no_kernels`` (the C++ kernels
  no-ops); ``wrapper`` (both no-ops: the Python wrapper, allocations and views alone). So
  matmuls ≈ full - no_matmul, kernels ≈ full - no_kernels, wrapper ≈ wrapper (medians, ms per call).

Called on its own in a loop, a graph's ``call`` frees and re-allocates its large buffers every call,
and glibc can hand them back to the kernel and fault them in again (it did in an in-process check:
thousands of page faults and tens of ms of system time per step-graph call at the default nets,
charged to the kernels that first touch them; inside the update it does not: ``page_faults_per_call``,
``update_page_faults_per_update``). So the
script first raises glibc's mmap and trim thresholds (``mallopt``, where the C library is glibc;
``config.malloc``; ``--malloc default`` leaves them, to show the effect), and the split's ``full`` matches ``in_update_ms``. ``matmul_gflops`` is the
graphs' extern matmul FLOPs (from the recorded shapes) over their matmul time, beside this process's
fp32 matmul peak (``matmul_peak``, as ``benchmarks.perf.profile_update``).

Torch threads: ``--threads`` (default 1, as ``fitrl train``). Prints one JSON object and writes it with its
``provenance`` to ``benchmarks/results/fused_graph_split_<preset>.json`` (``--result PATH``; ``-``: print
only). Example::

    python -m benchmarks.perf.fused_graph_split
    python -m benchmarks.perf.fused_graph_split --preset paper --blocks 4 --calls 2
"""

from __future__ import annotations

import argparse
import copy
import ctypes
import ctypes.util
import inspect
import re
import statistics
import time
import types
import warnings
from collections.abc import Callable

import torch
from torch._inductor.codecache import PyCodeCache
from torch.utils.flop_counter import FlopCounterMode
from torchrl.objectives import ValueEstimators

from fitrl.common.provenance import write_and_print
from fitrl.common.validate import check_choice, check_int
from fitrl.losses import MTSACLoss
from fitrl.losses.fused import RELU_GRADS
from fitrl.models.networks import NETWORK_PRESETS, make_actor, make_qvalue, network_kwargs
from fitrl.training.update import SACUpdater

from benchmarks import RESULTS
from benchmarks.perf.learner import make_batch
from benchmarks.perf.profile_update import matmul_peak

warnings.filterwarnings("ignore")

OBS, ACTION, TASKS = (5, 40), 10, 4
MATMULS = ("bmm", "mm", "addmm", "baddbmm")
MODES = ("full", "no_matmul", "no_kernels", "wrapper")


def _noop(*args, **kwargs) -> None:
    return None


def _counts(mod: types.ModuleType) -> dict:
    """Extern matmul calls, C++ kernel calls and ``bool``-writing kernels in ``mod``'s ``call``."""
    src = inspect.getsource(mod)
    body = src[src.index("def call(self, args)"):]
    kernels = {k for k in vars(mod) if k.startswith("cpp_fused")}
    bool_kernels = {k for k in kernels if re.search(rf"^{k} = async_compile\.cpp_pybinding\([^\n]*'bool\*'", src, re.M)}
    calls = re.findall(r"^\s+(cpp_fused\w+)\(", body, re.M)
    return {
        "extern_matmul_calls": sum(len(re.findall(rf"extern_kernels\.{m}\(", body)) for m in MATMULS),
        "kernel_calls": len(calls),
        "kernel_calls_writing_bool": sum(c in bool_kernels for c in calls),
    }


def _quiet_malloc() -> str | None:
    """Raise glibc's mmap and trim thresholds to 1 GiB, so freed graph buffers stay mapped (see the
    module docstring); ``None`` where the C library is not glibc."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        ok = libc.mallopt(-3, 1 << 30) == 1 and libc.mallopt(-1, 1 << 30) == 1  # M_MMAP_THRESHOLD, M_TRIM_THRESHOLD
    except (OSError, AttributeError):
        return None
    return "glibc mallopt: M_MMAP_THRESHOLD and M_TRIM_THRESHOLD 1 GiB" if ok else None


def _capture_template(self, args):  # noqa: ANN001, ANN202 - its code replaces a Runner.call's for one update
    _fgs_captured.append([torch.empty_strided(a.size(), a.stride(), dtype=a.dtype).copy_(a)
                          if isinstance(a, torch.Tensor) else a for a in args])
    return _fgs_orig_call(self, args)


def _timing_template(self, args):  # noqa: ANN001, ANN202 - its code replaces a Runner.call's while timing
    t0 = _fgs_clock()
    out = _fgs_orig_call(self, args)
    _fgs_elapsed.append(_fgs_clock() - t0)
    return out


def _swap_call(mods: list[types.ModuleType], template: Callable | None) -> None:
    """Run each module's ``call`` through ``template``'s code (``None``: its own code again).

    The compiled function keeps its own reference to the bound ``call``, so the function's code is
    swapped, not the attribute."""
    for mod in mods:
        fn = mod.call.__func__
        if not hasattr(mod, "_fgs_orig_call"):
            mod._fgs_orig_call = types.FunctionType(fn.__code__, fn.__globals__, "orig_call")
            mod._fgs_captured, mod._fgs_elapsed, mod._fgs_clock, mod.torch = [], [], time.perf_counter, torch
        fn.__code__ = (template or mod._fgs_orig_call).__code__


def _minor_faults() -> int:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def _matmul_flops(mod: types.ModuleType, args: list) -> int:
    """FLOPs of one ``call`` on ``args``, by ``torch.utils.flop_counter`` (its C++ kernels are not ``aten``
    ops, so this counts the extern matmuls)."""
    counter = FlopCounterMode(display=False)
    with counter:
        mod.call(list(args))
    return int(counter.get_total_flops())


def _time_modes(mod: types.ModuleType, args: list, blocks: int, calls: int) -> dict:
    """Median thread CPU ms per ``call`` on ``args`` in each of :data:`MODES`, interleaved."""
    real_ek = mod.extern_kernels
    stub_ek = types.SimpleNamespace(**{k: getattr(real_ek, k) for k in dir(real_ek) if not k.startswith("__")})
    for m in MATMULS:
        setattr(stub_ek, m, _noop)
    kernels = {k: v for k, v in vars(mod).items() if k.startswith("cpp_fused")}

    def mode(name: str) -> None:
        mod.extern_kernels = stub_ek if name in ("no_matmul", "wrapper") else real_ek
        for k, v in kernels.items():
            setattr(mod, k, _noop if name in ("no_kernels", "wrapper") else v)

    def run() -> None:
        mod.call(list(args))

    ms: dict[str, list[float]] = {m: [] for m in MODES}
    try:
        mode("full")
        for _ in range(2):
            run()
        for _ in range(blocks):
            for m in MODES:
                mode(m)
                t0 = time.thread_time()
                for _ in range(calls):
                    run()
                ms[m].append((time.thread_time() - t0) / calls * 1e3)
    finally:
        mode("full")
    med = {m: round(statistics.median(v), 3) for m, v in ms.items()}
    faults = _minor_faults()
    for _ in range(calls):
        run()
    return {
        "cpu_ms": med,
        "page_faults_per_call": round((_minor_faults() - faults) / calls, 1),
        "matmul_ms": round(med["full"] - med["no_matmul"], 3),
        "kernels_ms": round(med["full"] - med["no_kernels"], 3),
        "wrapper_ms": med["wrapper"],
    }


def _updater(preset: str, relu_grad: str) -> tuple[SACUpdater, Callable[[], object]]:
    torch.manual_seed(0)
    net = network_kwargs(preset)
    actor = make_actor(OBS, ACTION, **net)
    qs = [make_qvalue(OBS, ACTION, **net) for _ in range(2)]
    loss = MTSACLoss(copy.deepcopy(actor), copy.deepcopy(qs), num_tasks=TASKS, compile_recurrence=True)
    loss.make_value_estimator(ValueEstimators.TD0, gamma=0.99)
    up = SACUpdater(loss, update_path="fused", fused_relu_grad=relu_grad, fused_cpp_wrapper=False)
    batch = make_batch(TASKS, NETWORK_PRESETS[preset]["batch_per_task"], *OBS, ACTION)
    return up, lambda: up.update(batch)


def run(args: argparse.Namespace) -> dict:
    torch.set_num_threads(args.threads)
    malloc = _quiet_malloc() if args.malloc == "quiet" else None
    out: dict = {"matmul_peak": matmul_peak(2048, 10),
                 "config": {"malloc": malloc, "inputs": args.inputs, "preset": args.preset, "tasks": TASKS, "obs": list(OBS), "action_dim": ACTION,
                            "batch_per_task": NETWORK_PRESETS[args.preset]["batch_per_task"],
                            "threads": args.threads, "blocks": args.blocks, "calls": args.calls,
                            "clock": "time.thread_time"}}
    for relu_grad in args.relu_grads:
        seen = {id(m) for m in PyCodeCache.modules}
        up, step = _updater(args.preset, relu_grad)
        for _ in range(3):
            step()
        if up.fused.failed:
            raise RuntimeError("the fused graphs did not compile here; nothing to split")
        new = [m for m in PyCodeCache.modules if id(m) not in seen and hasattr(m, "get_args")]
        if len(new) < 2:
            raise RuntimeError(f"relu_grad={relu_grad}: found {len(new)} new Inductor modules, expected 2 "
                               f"(a graph compiled earlier in this process is not loaded again)")
        counted = sorted(((m, _counts(m)) for m in new), key=lambda mc: -mc[1]["extern_matmul_calls"])[:2]
        mods = [m for m, _ in counted]
        _swap_call(mods, _capture_template)
        step()
        _swap_call(mods, _timing_template)
        faults = _minor_faults()
        for _ in range(args.calls):
            step()
        update_faults = (_minor_faults() - faults) / args.calls
        _swap_call(mods, None)
        res: dict = {"update_page_faults_per_update": round(update_faults, 1)}
        for name, (mod, cnt) in zip(("step", "target"), counted):
            inputs = mod._fgs_captured[0] if args.inputs == "recorded" else mod.get_args()
            flops = _matmul_flops(mod, inputs)
            res[name] = {**cnt, "in_update_ms": round(statistics.median(mod._fgs_elapsed) * 1e3, 3),
                         "matmul_gflop_per_call": round(flops / 1e9, 4),
                         **_time_modes(mod, inputs, args.blocks, args.calls)}
            res[name]["matmul_gflops"] = round(flops / 1e9 / (res[name]["matmul_ms"] / 1e3), 1) \
                if res[name]["matmul_ms"] > 0 else None
        out[f"relu_grad_{relu_grad}"] = res
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="default", help=f"one of {sorted(NETWORK_PRESETS)}")
    p.add_argument("--relu-grads", default="mask,sign", help=f"comma-separated, each one of {list(RELU_GRADS)}")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--inputs", default="recorded", help="recorded (the inputs of a real update, the default) or "
                   "random (the module's own get_args, as this script did before)")
    p.add_argument("--malloc", default="quiet", help="quiet (raise glibc's mmap/trim thresholds, the default) "
                   "or default (leave them: the graphs' page faults outside the update are timed too)")
    p.add_argument("--blocks", type=int, default=8, help="interleaved rounds of the four modes")
    p.add_argument("--calls", type=int, default=10, help="graph calls per mode and round")
    p.add_argument("--result", default=None,
                   help="where the JSON goes (default benchmarks/results/fused_graph_split_<preset>.json; '-': print only)")
    args = p.parse_args(argv)
    try:
        check_choice("--preset", args.preset, sorted(NETWORK_PRESETS))
        check_choice("--malloc", args.malloc, ("quiet", "default"))
        check_choice("--inputs", args.inputs, ("recorded", "random"))
        args.relu_grads = [check_choice("--relu-grads", r, tuple(RELU_GRADS)) for r in args.relu_grads.split(",")]
        for name in ("threads", "blocks", "calls"):
            check_int(f"--{name}", getattr(args, name), lo=1)
    except ValueError as e:
        p.error(str(e))
    write_and_print(args.result or RESULTS / f"fused_graph_split_{args.preset}.json", run(args))


if __name__ == "__main__":
    main()
