"""Environment throughput: control steps per second, all sides interleaved in one process.

(a) ``fitrl``: the batched TorchRL ``PegInHoleEnv`` (step, observations, reward, auto-reset);
(a') ``fitrl_agent``: the full agent env (force, vision, FVFC, state stack, task one-hot);
(b) ``mujoco_batch``: the same per-env models stepped by ``mujoco.batch`` alone, same control
    trajectory (straight descents into the four subtasks), no TorchRL; ``mj_step_loop``: a plain
    Python loop of ``mujoco.mj_step`` over N MjData;
(c) ``parallel_env``: TorchRL ``ParallelEnv`` of 2 single-robot fitrl envs (subprocesses);
(d) ``output_floor``: the raw batch's physics plus only the agent env's step output: every leaf of
    its ``step_and_maybe_reset`` result made fresh from a numpy array (float64 → float32 where the
    leaf is float), in the same nested TensorDicts (``_new_unsafe``, no validation), and the next root
    sharing those leaves; nothing is computed. No agent env that TorchRL's collectors can step (one
    that returns these keys) is faster: ``ratio_output_floor_vs_batch`` is the ceiling of
    ``ratio_fitrl_agent_vs_batch`` at that N.

For each N every side is built once, then the sides run in alternating short blocks
(``benchmarks/perf/ab.py``: one warm-up round discarded, then ``--pairs`` rounds of one block per side,
``--seconds`` of measurement per side split over them). A side's rate is the median over the blocks
(``sides``: median, IQR, mean, each block); a ratio (a / b, a' / b, a / c, a' / a) is taken per round
and reported as its median and IQR (``ratios``). The flat keys of each row (``fitrl``,
``ratio_fitrl_vs_batch`` …) are those medians.

``transform_breakdown`` (``--breakdown-n``, default 8): ms per control step of each transform of the
agent env's ``Compose`` (its ``_step``, ``_inv_call`` and ``_reset``, timed by shims on the instances),
of the base env's own ``_step``/``_reset`` (and, inside them, ``BatchSim.step``/``reset``: the
physics), and of TorchRL's glue around them (inside ``TransformedEnv._step``/``_reset``, and the
``EnvBase.step_and_maybe_reset`` bookkeeping outside); the parts sum to the instrumented total. Blocks
with and without the shims alternate, so the shims' own cost is visible (``ms_per_step``).

``--composed``: one more interleaved side per N, the agent env with TorchRL's composed state chain
(``make_agent_env(fused=False)``; ratios ``fitrl_agent_composed_vs_batch``, ``fitrl_agent_vs_composed``),
and its breakdown (``transform_breakdown_composed``).

Peak memory per env: RSS growth of a fresh process per env slot.

Usage: python -m benchmarks.perf.env [--sizes 1,8,32] [--seconds 5] [--pairs 10] [--result PATH]

Writes the JSON (with its ``provenance``) to ``benchmarks/results/bench_env.json`` unless ``--result``
says otherwise (``-``: no file) and prints it.
"""

from __future__ import annotations

import argparse
import copy
import resource
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
import torch

from fitrl.common.provenance import write_and_print
from fitrl.common.validate import check_int, check_number
from fitrl.envs import FitRange, PegInHoleEnv, Task, decompose_fit_range
from fitrl.envs.batch_sim import BatchSim, default_threads
from fitrl.envs.config import SimConfig

from benchmarks import RESULTS
from benchmarks.perf.ab import for_seconds, interleave, spread

RESULT = RESULTS / "bench_env.json"

# aligned starts, so every variant steps the same physics: straight descents into T1..T4
TASKS = [Task(t.name, t.fit, max_offset=0.0, max_tilt_deg=0.0) for t in decompose_fit_range(FitRange())]
EPISODE = 110  # steps per straight descent before a reset (≈ the env's success step)

Step = Callable[[], float]  # one control step of every env; returns the control steps done (N)

#: ratio name -> (numerator side, denominator side), each taken per round
RATIOS = {"fitrl_vs_batch": ("fitrl", "mujoco_batch"), "fitrl_agent_vs_batch": ("fitrl_agent", "mujoco_batch"),
          "fitrl_vs_parallel_env": ("fitrl", "parallel_env"), "fitrl_agent_vs_fitrl": ("fitrl_agent", "fitrl"),
          "output_floor_vs_batch": ("output_floor", "mujoco_batch")}


def descent_action(n: int) -> torch.Tensor:
    a = torch.zeros(n, 6)
    a[:, 2] = -5e-5
    return a


def fitrl_side(n: int) -> Step:
    env = PegInHoleEnv(TASKS, num_envs=n, seed=0)
    st = {"td": env.reset(), "k": 0}
    a = descent_action(n)

    def step() -> float:
        td = st["td"]
        td.set("action", a)
        _, st["td"] = env.step_and_maybe_reset(td)
        st["k"] += 1
        if st["k"] % EPISODE == 0:
            st["td"] = env.reset()
        return n

    return step


def agent_step(env, n: int) -> Step:
    """Zero actions through the agent env (its own auto-reset)."""
    st = {"td": env.reset()}
    a = torch.zeros(n, env.action_spec.shape[-1])

    def step() -> float:
        td = st["td"]
        td.set("action", a)
        _, st["td"] = env.step_and_maybe_reset(td)
        return n

    return step


def make_agent(n: int, fused: bool = True):
    """The agent env as training builds it (``fused=False``: the composed TorchRL state chain)."""
    from fitrl.transforms.agent_env import make_agent_env

    return make_agent_env(TASKS, n, vision="analytic", seed=0, fused=fused)


def batch_side(n: int) -> Step:
    sim = BatchSim(SimConfig(), n)
    for i in range(n):
        sim.set_fit(i, TASKS[i % len(TASKS)].fit)
    start = np.zeros((n, 6))
    start[:, 2] = 0.2e-3
    sim.reset(np.arange(n), start)
    st = {"ctrl": start.copy(), "k": 0}

    def step() -> float:
        st["ctrl"][:, 2] -= 5e-5
        sim.step(st["ctrl"])
        st["k"] += 1
        if st["k"] % EPISODE == 0:
            st["ctrl"] = start.copy()
            sim.reset(np.arange(n), start)
        return n

    return step


def output_floor_side(n: int, template: dict) -> Step:
    """The raw batch's physics + the agent env's step output built from numpy, nothing computed (module doc (d)).

    ``template``: the agent env's ``step_and_maybe_reset`` output (``{"td": ..., "next_root": ...}``) at
    this N, for its nested keys, shapes and dtypes."""
    from tensordict import TensorDict

    physics = batch_side(n)
    td, nxt = template["td"], template["next_root"]
    batch = torch.Size([n])

    def layout(t) -> dict:  # nested dict of (numpy source, dtype) per leaf
        out = {}
        for k, v in t.items():
            if k == "next":
                continue
            if isinstance(v, torch.Tensor):
                src = np.zeros(tuple(v.shape), dtype=np.float64 if v.is_floating_point() else v.numpy().dtype)
                out[k] = (src, v.numpy().dtype)
            else:
                out[k] = layout(v)
        return out

    next_layout, root_only = layout(td.get("next")), {k: v for k, v in td.items() if k != "next"}

    def build(lay: dict):
        return TensorDict._new_unsafe({k: build(v) if isinstance(v, dict) else torch.from_numpy(v[0].astype(v[1]))
                                       for k, v in lay.items()}, batch_size=batch)

    def share(t, keys):  # the next root: the next step's leaves, fresh containers (as step_mdp makes)
        return TensorDict._new_unsafe({k: share(v, v.keys()) if not isinstance(v, torch.Tensor) else v
                                       for k, v in ((k, t.get(k)) for k in keys)}, batch_size=batch)

    keep = [k for k in nxt.keys() if k in next_layout]
    root = TensorDict._new_unsafe(root_only, batch_size=batch)  # the step input: "next" is set into it

    def step() -> float:
        physics()
        new = build(next_layout)
        root._set_str("next", new, validated=True, inplace=False)
        share(new, keep)
        return n

    return step


def loop_side(n: int) -> Step:
    sim = BatchSim(SimConfig(), 1)
    models = []
    for i in range(n):
        sim.set_fit(0, TASKS[i % len(TASKS)].fit)
        models.append(copy.deepcopy(sim.models[0]))
    datas = [mujoco.MjData(m) for m in models]
    substeps = SimConfig().contact.substeps

    def reset():
        for m, d in zip(models, datas):
            mujoco.mj_resetData(m, d)
            d.qpos[2] = d.ctrl[2] = 0.2e-3
            mujoco.mj_forward(m, d)

    reset()
    st = {"k": 0}

    def step() -> float:
        for m, d in zip(models, datas):
            d.ctrl[2] -= 5e-5
            mujoco.mj_step(m, d, substeps)
        st["k"] += 1
        if st["k"] % EPISODE == 0:
            reset()
        return n

    return step


def _make_single():
    return PegInHoleEnv(TASKS[:1], num_envs=1, seed=0, nthread=1)


def parallel_side() -> tuple[Step, Callable[[], None]]:
    """``ParallelEnv`` of 2 single-robot envs: (step, close)."""
    from torchrl.envs import ParallelEnv

    env = ParallelEnv(2, _make_single)
    st = {"td": env.reset(), "k": 0}
    a = torch.zeros(2, 1, 6)
    a[..., 2] = -5e-5

    def step() -> float:
        td = st["td"]
        td.set("action", a)
        _, st["td"] = env.step_and_maybe_reset(td)
        st["k"] += 1
        if st["k"] % EPISODE == 0:
            st["td"] = env.reset()
        return 2

    return step, env.close


def bench_size(n: int, parallel: Step | None, seconds: float, pairs: int, warmup: int,
               composed: bool = False) -> dict:
    """All sides at N = ``n`` (the ParallelEnv side, if any, is shared), interleaved; one JSON row.
    Without a ParallelEnv its ratios are ``None``. ``composed``: one more side, the agent env with
    the composed TorchRL state chain (``make_agent_env(fused=False)``), ratio ``fitrl_agent_composed_vs_batch``."""
    agent = make_agent(n)
    first = agent.reset()
    first.set("action", torch.zeros(n, agent.action_spec.shape[-1]))
    out, next_root = agent.step_and_maybe_reset(first)
    sides = {"fitrl": fitrl_side(n), "fitrl_agent": agent_step(agent, n),
             "mujoco_batch": batch_side(n), "mj_step_loop": loop_side(n),
             "output_floor": output_floor_side(n, {"td": out, "next_root": next_root})}
    if composed:
        sides["fitrl_agent_composed"] = agent_step(make_agent(n, fused=False), n)
    if parallel is not None:
        sides["parallel_env"] = parallel
    block = seconds / pairs
    res = interleave({k: for_seconds(f, block) for k, f in sides.items()}, pairs=pairs, warmup=warmup)
    side = {k: res.side(k) for k in sides}
    ratios = {name: res.ratio_stats(a, b) for name, (a, b) in RATIOS.items() if a in sides and b in sides}
    if composed:
        ratios["fitrl_agent_composed_vs_batch"] = res.ratio_stats("fitrl_agent_composed", "mujoco_batch")
        ratios["fitrl_agent_vs_composed"] = res.ratio_stats("fitrl_agent", "fitrl_agent_composed")
    row: dict[str, Any] = {k: side[k]["median"] for k in ("fitrl", "fitrl_agent", "mujoco_batch", "mj_step_loop",
                                                          "output_floor")}
    row.update({f"ratio_{name}": ratios[name]["ratio_median"] if name in ratios else None for name in RATIOS})
    row.update({"pairs": pairs, "block_seconds": round(block, 4), "sides": side, "ratios": ratios})
    return row


# -- per-transform cost -------------------------------------------------------------------------
class Shims:
    """Timing shims on instance methods: each call's wall time is added to ``acc[key]``. ``install``
    puts them in the instances' ``__dict__`` (ahead of the class methods), ``remove`` takes them out."""

    def __init__(self) -> None:
        self.acc: dict[str, float] = defaultdict(float)
        self._targets: list[tuple[Any, str, Callable]] = []

    def add(self, obj: Any, attr: str, key: str) -> None:
        orig, acc, clock = getattr(obj, attr), self.acc, time.perf_counter

        def timed(*args, **kwargs):
            t0 = clock()
            try:
                return orig(*args, **kwargs)
            finally:
                acc[key] += clock() - t0

        self._targets.append((obj, attr, timed))

    def install(self) -> None:
        for obj, attr, f in self._targets:
            obj.__dict__[attr] = f

    def remove(self) -> None:
        for obj, attr, _ in self._targets:
            obj.__dict__.pop(attr, None)


def transform_breakdown(n: int, seconds: float, pairs: int, warmup: int, fused: bool = True) -> dict:
    """ms per control step of every part of one agent-env step at N = ``n`` (see module doc)."""
    env = make_agent(n, fused=fused)
    base = env.base_env
    names = [f"{i:02d} {type(t).__name__}" for i, t in enumerate(env.transform)]
    shims = Shims()
    for name, t in zip(names, env.transform):
        for phase, attr in (("step", "_step"), ("inv", "_inv_call"), ("reset", "_reset")):
            shims.add(t, attr, f"t/{name}/{phase}")
    shims.add(base, "_step", "base/step")
    shims.add(base, "_reset", "base/reset")
    shims.add(base.sim, "step", "physics/step")
    shims.add(base.sim, "reset", "physics/reset")
    shims.add(env, "_step", "env/step")
    shims.add(env, "_reset", "env/reset")
    step = agent_step(env, n)
    block = seconds / pairs
    plain, timed = for_seconds(step, block), for_seconds(step, block)
    calls = {"instrumented": 0}

    def instrumented() -> float:
        shims.install()
        try:
            return timed()
        finally:
            shims.remove()
            calls["instrumented"] += 1
            if calls["instrumented"] <= warmup:  # warm-up block: not counted
                shims.acc.clear()

    res = interleave({"plain": plain, "instrumented": instrumented}, pairs=pairs, warmup=warmup)
    steps_measured = res.side("instrumented")["units"] / n
    ms = {k: v * 1e3 / steps_measured for k, v in shims.acc.items()}
    total = sum(res.seconds["instrumented"]) * 1e3 / steps_measured
    per_t = {}
    for name in names:
        p = {ph: round(ms.get(f"t/{name}/{ph}", 0.0), 4) for ph in ("step", "inv", "reset")}
        per_t[name] = {**p, "total": round(sum(p.values()), 4)}
    t_sum = sum(v["total"] for v in per_t.values())
    base_ms = {"step": ms["base/step"], "reset": ms.get("base/reset", 0.0),
               "physics_step": ms["physics/step"], "physics_reset": ms.get("physics/reset", 0.0)}
    base_total = base_ms["step"] + base_ms["reset"]
    env_inside = ms["env/step"] + ms.get("env/reset", 0.0)
    glue = {"inside_transformed_env": env_inside - base_total - t_sum,  # Compose.inv clone, _complete_done, …
            "envbase_step_and_maybe_reset": total - env_inside}  # step_mdp, done checks, spec checks
    ms_plain = [1e3 * n / r for r in res.rates["plain"]]
    ms_instr = [1e3 * n / r for r in res.rates["instrumented"]]
    return {
        "num_envs": n, "pairs": pairs, "steps": int(steps_measured),
        "ms_per_step": {"plain": spread(ms_plain, 4), "instrumented": spread(ms_instr, 4)},
        "per_transform_ms": per_t,
        "transforms_ms": round(t_sum, 4),
        "base_env_ms": {**{k: round(v, 4) for k, v in base_ms.items()}, "total": round(base_total, 4),
                        "not_physics": round(base_total - base_ms["physics_step"] - base_ms["physics_reset"], 4)},
        "torchrl_glue_ms": {k: round(v, 4) for k, v in glue.items()},
        "sum_ms": round(t_sum + base_total + sum(glue.values()), 4),
        "total_ms": round(total, 4),
        "note": "ms per control step of N envs (resets amortised); the instrumented total includes the shims' own cost",
    }


def memory_per_env(n: int = 128) -> float:
    """MiB of peak RSS per env slot, from two fresh processes (n and 1 slots)."""
    code = ("import resource, torch; from fitrl.envs import *; e=PegInHoleEnv(decompose_fit_range(FitRange()),"
            " num_envs={n}); e.rollout(5); print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
    rss = [int(subprocess.check_output([sys.executable, "-c", code.format(n=k)]).decode().split()[-1]) for k in (1, n)]
    return (rss[1] - rss[0]) / 1024.0 / max(n - 1, 1)


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(s) for s in text.split(",")]
    except ValueError:
        sizes = []
    if not sizes or min(sizes) < 1:
        raise ValueError(f"--sizes={text!r}: expected comma-separated integers >= 1, e.g. 1,8,32")
    return sizes


def _check(args: argparse.Namespace) -> tuple[list[int], float]:
    """(sizes, breakdown seconds); ``ValueError`` naming the bad value."""
    sizes = _sizes(args.sizes)
    check_number("--seconds", args.seconds, lo=0, open_lo=True)
    check_int("--pairs", args.pairs, lo=1)
    check_int("--warmup", args.warmup, lo=0)
    check_int("--breakdown-n", args.breakdown_n, lo=0)
    if args.memory_envs != 0:
        check_int("--memory-envs", args.memory_envs, lo=2)
    bd_seconds = args.seconds if args.breakdown_seconds is None else args.breakdown_seconds
    check_number("--breakdown-seconds", bd_seconds, lo=0, open_lo=True)
    return sizes, bd_seconds


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", default="1,8,32", help="numbers of envs N, comma-separated")
    p.add_argument("--seconds", type=float, default=5.0,
                   help="measured seconds per side and N, split into --pairs blocks")
    p.add_argument("--pairs", type=int, default=10, help="measured rounds (one block per side each)")
    p.add_argument("--warmup", type=int, default=1, help="rounds run first and discarded")
    p.add_argument("--breakdown-n", type=int, default=8, help="N of the per-transform breakdown (0: none)")
    p.add_argument("--breakdown-seconds", type=float, default=None,
                   help="measured seconds per side of the breakdown (default: --seconds)")
    p.add_argument("--memory-envs", type=int, default=128,
                   help="env slots of the memory-per-env process (0: skip, memory_mib_per_env null)")
    p.add_argument("--composed", action="store_true",
                   help="also time the agent env with the composed TorchRL state chain (fused=False): one more "
                        "interleaved side per N and a second breakdown (transform_breakdown_composed)")
    p.add_argument("--no-parallel", action="store_true",
                   help="leave out the ParallelEnv side (its keys null): it spawns two processes")
    p.add_argument("--result", default=str(RESULT),
                   help="where the JSON goes (default benchmarks/results/bench_env.json; '-': print only)")
    args = p.parse_args(argv)
    try:
        sizes, bd_seconds = _check(args)
    except ValueError as e:
        p.error(str(e))
    torch.set_num_threads(1)
    par, close = (None, lambda: None) if args.no_parallel else parallel_side()
    rows = {}
    try:
        for n in sizes:
            print(f"[bench_env] N={n}", file=sys.stderr, flush=True)
            rows[str(n)] = bench_size(n, par, args.seconds, args.pairs, args.warmup, composed=args.composed)
    finally:
        close()
    out: dict[str, Any] = {"control_steps_per_s": rows, "parallel_env_2": None, "parallel_env_2_spread": None}
    if par is not None:  # the ParallelEnv side ran in every N's rounds: its rate over all of them
        par_rates = [r for row in rows.values() for r in row["sides"]["parallel_env"]["per_pair"]]
        out.update(parallel_env_2=round(spread(par_rates)["median"], 1), parallel_env_2_spread=spread(par_rates, 1))
    if args.breakdown_n:
        print(f"[bench_env] transform breakdown N={args.breakdown_n}", file=sys.stderr, flush=True)
        out["transform_breakdown"] = transform_breakdown(args.breakdown_n, bd_seconds, args.pairs, args.warmup)
        if args.composed:
            out["transform_breakdown_composed"] = transform_breakdown(args.breakdown_n, bd_seconds, args.pairs,
                                                                      args.warmup, fused=False)
    out.update({"memory_mib_per_env": round(memory_per_env(args.memory_envs), 3) if args.memory_envs else None,
                "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
                "threads": default_threads(), "substeps_per_step": SimConfig().contact.substeps,
                "interleaving": {"pairs": args.pairs, "warmup_pairs": args.warmup, "seconds_per_side": args.seconds,
                                 "order": list(rows[str(sizes[0])]["sides"])}})
    write_and_print(args.result, out, indent=2)


if __name__ == "__main__":
    main()
