"""Collection and evaluation on Ray (``collection.backend: ray``, ``fitrl evaluate --backend ray``).

Skipped as a whole where Ray is not installed (``pip install 'fitrl[ray]'``; the dev extra has it).
Each test starts at most one Ray cluster of 2 CPUs (a local one, or a simulated multi-node one on
loopback) and runs in well under a minute on 2 cores.
"""

from __future__ import annotations

import ast
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

ray = pytest.importorskip("ray")

from fitrl.collectors import load_task_buffers  # noqa: E402
from fitrl.collectors.ray_collection import RayWorkerLost, connect, policy_vector  # noqa: E402
from fitrl.training import loop  # noqa: E402
from fitrl.training.config import ConfigError, load_config, validate_config  # noqa: E402
from fitrl.training.run import run_train  # noqa: E402
from fitrl.training.trainer import Trainer  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
RAY = ["collection.backend=ray", "collection.workers=2"]


@pytest.fixture
def local_ray():
    """A 2-CPU Ray runtime in this process (kept between tests; fitrl reuses it and leaves it up)."""
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=256 * 1024**2)
    yield ray


@pytest.fixture(scope="module", autouse=True)
def _stop_ray_at_the_end():
    yield
    if ray.is_initialized():
        ray.shutdown()


@pytest.fixture
def trainers(monkeypatch):
    """The Trainer each ``run_train`` in the test builds (its Ray collector and workers)."""
    built: list[Trainer] = []
    build = loop.build_trainer

    def capture(*a, **k):
        built.append(build(*a, **k))
        return built[-1]

    monkeypatch.setattr(loop, "build_trainer", capture)
    return built


def _ray_imports(path: Path) -> tuple[list[int], list[int]]:
    """Line numbers of ``import ray`` / ``from ray …`` in ``path``: (inside functions, at module level)."""
    tree = ast.parse(path.read_text())
    inside = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            inside.update(id(n) for n in ast.walk(fn))
    lazy, top = [], []
    for n in ast.walk(tree):
        names = ([a.name for a in n.names] if isinstance(n, ast.Import)
                 else [n.module or ""] if isinstance(n, ast.ImportFrom) and n.level == 0 else [])
        if any(x == "ray" or x.startswith("ray.") for x in names):
            (lazy if id(n) in inside else top).append(n.lineno)
    return lazy, top


# ------------------------------------------------------------------------------ no Ray needed locally
def test_the_local_backend_needs_no_ray(tmp_path):
    """Ray is imported inside the Ray code path only, and a local run works where Ray cannot be imported."""
    users = {}
    for f in (REPO / "fitrl").rglob("*.py"):
        lazy, top = _ray_imports(f)
        assert not top, f"{f.relative_to(REPO)} imports ray at module level (lines {top})"
        if lazy:
            users[f.relative_to(REPO).as_posix()] = lazy
    assert set(users) == {"fitrl/collectors/ray_collection.py", "fitrl/evaluation/ray_eval.py",
                          "fitrl/common/ray_jobs.py"}, users
    code = (
        "import sys, json\n"
        "sys.modules['ray'] = None  # as if Ray were not installed: any `import ray` fails\n"
        "import fitrl.cli\n"
        "from fitrl.training.config import ConfigError, load_config, validate_config\n"
        "from fitrl.training.run import run_train\n"
        "s = run_train(['total_steps=32', 'eval.trials=0'], config='tiny', run_dir=sys.argv[1])\n"
        "try:\n"
        "    validate_config(load_config('tiny', ['collection.backend=ray', 'collection.workers=2']))\n"
        "    err = None\n"
        "except ConfigError as e:\n"
        "    err = str(e)\n"
        "print(json.dumps({'steps': s['steps'], 'counts': s['buffer_counts'], 'err': err}))\n"
    )
    p = subprocess.run([sys.executable, "-c", code, str(tmp_path / "run")], capture_output=True, text=True,
                       timeout=300, cwd=REPO, env={**os.environ, "WANDB_MODE": "disabled"})
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["steps"] == 32 and sum(out["counts"]) == 32
    assert "pip install 'fitrl[ray]'" in out["err"] and "collection.backend='ray'" in out["err"]


# ------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("override, match", [
    (["collection.backend=spark"], r"collection.backend='spark'.*local, ray"),
    (["collection.workers=0"], r"collection.workers=0: expected an integer >= 1"),
    (["collection.workers=two"], r"collection.workers='two'"),
    (["collection.ray_address=nowhere"], r"collection.ray_address='nowhere'.*host:port"),
    (["collection.ray_address=head:99999"], r"collection.ray_address='head:99999'"),
    (["collection.ray_address=ray://head:10001"], r"Ray Client addresses are not supported"),
    (RAY + ["collection.num_envs=5"], r"collection.workers=2: collection.num_envs=5 must be a multiple"),
    (RAY + ["collection.mode=sequential"], r"collection.mode='sequential' with collection.backend='ray'"),
    (RAY + ["collection.parallel_tasks=selector"], r"collection.parallel_tasks='selector'.*round_robin"),
    (["collection.backend=ray", f"collection.workers={2 * (os.cpu_count() or 1)}",
      f"collection.num_envs={4 * (os.cpu_count() or 1)}"], r"local Ray cluster .* has \d+ CPUs"),
])
def test_bad_collection_keys_are_clear_errors(override, match):
    with pytest.raises(ConfigError, match=match):
        validate_config(load_config("tiny", override))


def test_ray_not_installed_is_a_clear_error(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` fails as if it were not installed
    with pytest.raises(ConfigError, match=r"collection.backend='ray' needs Ray.*pip install 'fitrl\[ray\]'"):
        validate_config(load_config("tiny", RAY))
    from fitrl.cli import main

    assert main(["evaluate", "--backend", "ray", "--method", "fbcc", "--trials", "1"]) == 2
    assert "pip install 'fitrl[ray]'" in capsys.readouterr().err
    assert main(["evaluate", "--workers", "2", "--method", "fbcc", "--trials", "1"]) == 2
    assert "--workers 2 is read by --backend ray only" in capsys.readouterr().err


def test_unreachable_or_too_small_clusters_fail_before_any_work(tmp_path, monkeypatch, local_ray):
    ray.shutdown()  # joining needs a process without a runtime
    joins: list = []  # ray.init would retry an unreachable address for minutes: the probe must refuse it first
    init = ray.init
    monkeypatch.setattr(ray, "init", lambda *a, **k: (joins.append(k.get("address")), init(*a, **k))[1])
    with pytest.raises(ConnectionError, match=r"collection.ray_address='127.0.0.1:9': no Ray cluster answers at "
                                              r"127.0.0.1:9.*ray start --head --port=9"):
        connect("127.0.0.1:9", 2)
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:9")
    with pytest.raises(ConnectionError, match=r"'auto': no Ray cluster answers at 127.0.0.1:9 \(from 'auto'\)"):
        connect("auto", 2)
    monkeypatch.delenv("RAY_ADDRESS")
    # through `fitrl train`: the error comes before buffers, envs or networks exist
    run = tmp_path / "r"
    with pytest.raises(ConnectionError, match="127.0.0.1:9"):
        run_train(RAY + ["collection.ray_address=127.0.0.1:9"], config="tiny", run_dir=str(run))
    assert not (run / "buffers").exists() and not (run / "checkpoints").exists()
    assert joins == []  # refused by the probe, before any ray.init
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=256 * 1024**2)
    with pytest.raises(ValueError, match=r"collection.workers=3: the Ray cluster this process had already joined "
                                         r"has 2 CPUs and 3 workers need 3"):
        connect("auto", 3)
    assert ray.is_initialized()  # a runtime fitrl did not start is left as it was


# ------------------------------------------------------------------------------ training on Ray
@pytest.mark.slow  # the fast tier trains on Ray in test_a_worker_killed_before_a_weight_push_is_named_too
def test_two_worker_local_cluster_trains_and_its_buffers_hold_what_was_collected(tmp_path, trainers, monkeypatch):
    if ray.is_initialized():
        ray.shutdown()  # ray_address=null: fitrl starts (and stops) a 2-CPU cluster itself
    from fitrl.collectors.ray_collection import RayBatches

    batches = []
    iterate = RayBatches.__iter__

    def keep(self):
        for b in iterate(self):
            batches.append(b.reshape(-1).select("task_id", "observation").clone())
            yield b

    monkeypatch.setattr(RayBatches, "__iter__", keep)
    run = tmp_path / "r"
    s = run_train(RAY + ["tasks=[T1,T2,T3,T4]", "total_steps=240", "eval.interval=0", "checkpoint.interval=0"],
                  config="tiny", run_dir=str(run))
    t = trainers[0]
    c = t.env.collector
    assert not ray.is_initialized()  # the cluster it started is stopped again
    assert s["steps"] == 240 and c.frames.sum() == 240
    assert len({i["pid"] for i in c.info}) == 2
    # worker 0 steps slots T1, T2 and worker 1 slots T3, T4 (num_envs = 4, round robin, split in order)
    assert c.frames.tolist() == [[60, 60, 0, 0], [0, 0, 60, 60]]
    assert s["buffer_counts"] == c.frames.sum(0).tolist() == [60, 60, 60, 60]
    # the saved buffers hold exactly the collected transitions, each in its task's buffer
    state = torch.load(run / "checkpoints" / "last.pt", weights_only=True)
    saved = load_task_buffers(run / state["buffers_dir"], storage="lazy")
    got = torch.cat(batches)
    for j in range(4):
        rb = saved[j]
        data = rb[: len(rb)]
        assert bool((data["task_id"] == j).all())
        mine = got[got["task_id"].reshape(-1) == j]
        assert torch.allclose(data["observation"].sum(0), mine["observation"].sum(0), rtol=1e-5, atol=1e-4)
    # the weights went out after every round of updates: utd 0.25 x 16 frames = 4 updates a round
    assert s["updates"] > 0 and c.stats["pushes"] == s["updates"] // 4
    assert s["final_eval"] is not None


@pytest.mark.slow
def test_simulated_multi_node_cluster_weight_updates_reach_every_worker(tmp_path, trainers, monkeypatch):
    """A 0-CPU head and two 1-CPU nodes on loopback: one worker per node; after each update round the
    parameters and the warm-up flag on both workers equal the learner's."""
    if ray.is_initialized():
        ray.shutdown()
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    try:
        nodes = {cluster.add_node(num_cpus=1).node_id for _ in range(2)}
        cluster.wait_for_nodes()
        checks = []
        update = Trainer.update

        def checked(self, k):
            before = self.updater.updates
            update(self, k)
            if self.updater.updates > before and len(checks) < 3:
                checks.append((policy_vector(self.policy), self.env.collector.worker_weights()))

        monkeypatch.setattr(Trainer, "update", checked)
        s = run_train(RAY + [f"collection.ray_address={cluster.address}", "total_steps=112", "eval.trials=0",
                             "checkpoint.interval=0"], config="tiny", run_dir=str(tmp_path / "r"))
        c = trainers[0].env.collector
        assert s["steps"] == 112 and s["updates"] > 0
        assert {i["node_id"] for i in c.info} == nodes  # each worker on its own (non-head) node
        assert len(checks) == 3
        for (learner, flag), workers in checks:
            assert flag is False
            for params, wflag in workers:
                assert wflag is False and torch.equal(params, learner)
        assert not torch.equal(checks[0][0][0], checks[-1][0][0])  # the updates moved the weights
    finally:
        if ray.is_initialized():
            ray.shutdown()
        cluster.shutdown()


@pytest.mark.slow
def test_a_killed_worker_stops_the_run_clearly_and_it_resumes_with_nothing_lost(tmp_path, trainers, monkeypatch,
                                                                                  local_ray):
    run = tmp_path / "r"
    killed = {}
    save = Trainer.checkpoint

    def kill_after_first_checkpoint(self):
        save(self)
        if not killed:
            killed.update(self.env.collector.info[1], step=self.run.step)
            os.kill(killed["pid"], signal.SIGKILL)

    monkeypatch.setattr(Trainer, "checkpoint", kill_after_first_checkpoint)
    with pytest.raises(RayWorkerLost) as e:
        run_train(RAY + ["total_steps=240", "checkpoint.interval=96", "eval.trials=0"], config="tiny",
                  run_dir=str(run))
    msg = str(e.value)
    assert killed["step"] == 96
    assert f"Ray collection worker 1 of 2 (pid {killed['pid']} on node {killed['ip']}" in msg
    assert "its last checkpoint (step 96)" in msg and f"fitrl train --resume {run}" in msg
    state = torch.load(run / "checkpoints" / "last.pt", weights_only=True)
    assert state["step"] == 96 and sum(state["buffer_counts"]) == 96
    monkeypatch.setattr(Trainer, "checkpoint", save)
    s = run_train(resume=str(run))
    assert s["steps"] == 240 and sum(s["buffer_counts"]) == 240  # 96 kept + 144 collected after the resume
    assert trainers[-1].run.resumes == 1 and trainers[-1].env.collector.frames.sum() == 240 - 96


def test_a_worker_killed_before_a_weight_push_is_named_too(tmp_path, monkeypatch, local_ray):
    """The push after the first updates meets the dead worker (a gloo error there): still named, in a
    fraction of a second, and without a checkpoint the hint says there is nothing to resume."""
    killed = {}
    update = Trainer.update

    def kill_then_update(self, k):
        if not self.policy.warming_up and not killed:
            killed.update(self.env.collector.info[0])
            os.kill(killed["pid"], signal.SIGKILL)
            time.sleep(1.0)
            killed["updates"] = 0
        if killed:
            killed["updates"] += 1
        update(self, k)

    monkeypatch.setattr(Trainer, "update", kill_then_update)
    with pytest.raises(RayWorkerLost, match=r"Ray collection worker 0 of 2 \(pid \d+ on node .*, slots T1,T2\) "
                                            r"died: .* the run stopped at step 48 before its first checkpoint"):
        run_train(RAY + ["total_steps=96", "checkpoint.interval=0", "eval.trials=0"], config="tiny",
                  run_dir=str(tmp_path / "r"))
    assert killed["updates"] == 1  # named at the first weight push after the kill, not after a time-out


# ------------------------------------------------------------------------------ evaluation on Ray
def _untrained_run(path: Path) -> Path:
    """A run folder holding an (untrained) tiny MTSAC actor, as `fitrl train` writes it."""
    from fitrl.models.saved_actor import save_actor
    from fitrl.training.factory import actor_meta, make_env, make_networks, make_task_setup

    cfg = load_config("tiny", [])
    setup = make_task_setup(cfg)
    env = make_env(cfg, setup, num_envs=1, seed=0, slot_tasks=[0])
    obs, adim = tuple(env.observation_spec["observation"].shape[-2:]), int(env.action_spec.shape[-1])
    torch.manual_seed(3)
    actor, _ = make_networks(cfg, obs, adim)
    path.mkdir()
    save_actor(path, actor, actor_meta(cfg, setup, obs, adim), "best", step=0)
    return path


def test_evaluation_on_ray_equals_local_for_the_same_seeds(tmp_path, local_ray, capsys):
    from fitrl.cli import main
    from fitrl.envs.tasks import FitRange, decompose_fit_range
    from fitrl.envs.variation import VariationConfig
    from fitrl.evaluation.evaluate import evaluate_method, select_tasks

    run = _untrained_run(tmp_path / "mtrl")
    tasks = select_tasks(["T1", "T2"], decompose_fit_range(FitRange()))
    variation = VariationConfig.from_name("realistic")
    local = []
    for m in ("fbcc", "fvfc-mtrl"):
        cells, _ = evaluate_method(m, tasks, 2, 7, variation, run_dir=str(run))
        local += [c.row() for c in cells]
    assert main(["evaluate", "--backend", "ray", "--workers", "2", "--method", "fbcc,fvfc-mtrl", "--run", str(run),
                 "--tasks", "T1,T2", "--trials", "2", "--seed", "7", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert [(r["method"], r["task"]) for r in rows] == [("fbcc", "T1"), ("fbcc", "T2"), ("fvfc-mtrl", "T1"),
                                                        ("fvfc-mtrl", "T2")]
    from fitrl.common.io import json_safe

    assert rows == json.loads(json.dumps(json_safe(local)))  # the same rows, every number equal
    # and a different seed gives different episodes (the comparison above can fail)
    other, _ = evaluate_method("fbcc", tasks, 2, 8, variation)
    assert [c.row()["mean_reward"] for c in other] != [r["mean_reward"] for r in rows[:2]]
    assert np.isfinite([r["mean_reward"] for r in rows]).all()


# ------------------------------------------------------------------------------ the projection in docs/ray.md
def test_projection_puts_the_bottleneck_where_collection_and_updates_take_equal_time(tmp_path):
    """benchmarks/perf/ray_collection.py: W* workers collect a round in exactly the time its updates take."""
    from benchmarks.perf import ray_collection as bench

    learner = tmp_path / "bench_all.json"  # make bench's summary: its learner block
    learner.write_text(json.dumps({"learner": {"default": {"mtsac": {"ms_per_update": 20.0}},
                                               "paper_threads2": {"mtsac": {"ms_per_update": 200.0}}}}))
    k, n, worker_ms = 16, 8, 128.0  # one worker: 128 transitions in 128 ms = 1000 steps/s
    row = {"steps_per_s": {"local": {"median": 500.0}},
           "ray1": {"batch_transfer": {"worker_collect_ms": {"median": worker_ms}, "overhead_ms": {"median": 0.0}}},
           "ray2": {"weight_push_ms": {"median": 0.0}}}
    coll = {"slots": n, "per_k": {str(k): row}, "paper_actor_push": {"weight_push_ms": {"median": 0.0}}}
    out = bench.projection(coll, learner)
    utd = {"default": float(load_config(None, []).utd), "paper": float(load_config("paper", []).utd)}
    for preset, t_upd in (("default", 20.0), ("paper", 200.0)):
        p = out["presets"][preset]
        w_star = p["workers_at_learner_bottleneck"]
        assert w_star == pytest.approx(1e3 / (1000.0 * utd[preset] * t_upd), rel=1e-3)
        # at W*: one round's collection (n k / r_w) equals its W* n k utd updates
        assert worker_ms == pytest.approx(w_star * n * k * utd[preset] * t_upd, rel=1e-3)
        rates = list(p["train_steps_per_s_ray"].values())
        assert all(b >= a for a, b in zip(rates, rates[1:])) and rates[0] < rates[-1] <= p["ceiling_steps_per_s"]
        assert p["ceiling_steps_per_s"] == pytest.approx(1e3 / (utd[preset] * t_upd), rel=1e-3)


def test_a_worker_running_other_code_is_refused_by_name():
    """The driver compares each worker's fitrl version, torchrl version and code digest with its own."""
    from types import SimpleNamespace

    import torchrl

    import fitrl
    from fitrl.collectors.ray_collection import RayBatches, code_digest

    same = {"ip": "10.0.0.7", "fitrl": fitrl.__version__, "torchrl": torchrl.__version__, "code": code_digest(),
            "fitrl_path": "/opt/fitrl"}
    RayBatches._check_versions(SimpleNamespace(info=[same, dict(same)]))  # all the same: accepted
    with pytest.raises(ValueError, match=r"Ray worker 1 on node 10.0.0.7 runs other fitrl code \(/opt/fitrl\).*"
                                         r"FITRL_RAY_SHIP_CODE=1"):
        RayBatches._check_versions(SimpleNamespace(info=[same, {**same, "code": "0" * 24}]))
    with pytest.raises(ValueError, match=r"Ray worker 0 on node 10.0.0.7 runs fitrl 0.1.0 / torchrl"):
        RayBatches._check_versions(SimpleNamespace(info=[{**same, "fitrl": "0.1.0"}]))


def test_a_worker_whose_process_is_gone_on_this_node_is_dead_without_asking_ray():
    """_dead_workers names a worker of this node whose pid no longer runs at once (a reaped child here), and asks
    Ray (the ready ping) only when no local process is known gone; another node's pid is never looked up."""
    import subprocess
    import sys
    from types import SimpleNamespace

    from fitrl.collectors.ray_collection import RayBatches, process_gone

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()  # reaped: its pid runs nothing now
    assert process_gone(child.pid) and not process_gone(os.getpid())
    pinged = []
    fake_ray = SimpleNamespace(get_runtime_context=lambda: SimpleNamespace(get_node_id=lambda: "node-a"))
    inner = SimpleNamespace(remote_collectors=[])
    me = SimpleNamespace(ray=fake_ray, inner=inner, info=[{"node_id": "node-a", "pid": os.getpid()},
                                                          {"node_id": "node-a", "pid": child.pid},
                                                          {"node_id": "node-b", "pid": child.pid}])
    assert RayBatches._dead_workers(me) == [1]
    me.info = [{"node_id": "node-a", "pid": os.getpid()}, {"node_id": "node-b", "pid": child.pid}]
    inner.remote_collectors = [SimpleNamespace(__ray_ready__=SimpleNamespace(remote=lambda: pinged.append(1)))]
    fake_ray.get = lambda ref, timeout: None  # both alive as far as Ray knows
    assert RayBatches._dead_workers(me) == [] and pinged == [1]
