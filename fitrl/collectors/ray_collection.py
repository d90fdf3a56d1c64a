"""Collection on Ray (``collection.backend: ray``) through TorchRL's own ``RayCollector``.

The learner (one process: networks, losses, the per-task replay buffers RB_1 … RB_n of §3.3, the
Eq. 18 selectors, checkpoints) stays where it is; only env stepping moves out. Each of ``W`` workers
is a Ray actor running a stock :class:`torchrl.collectors.Collector` over its own batched
``PegInHoleEnv`` — ``N / W`` of the ``N`` env slots, with those slots' subtasks (the round-robin
slot→subtask list split in order), its own env seed and its own warm-up RNG — built by the training
env factory (``fitrl.training.factory.make_env``, handed in as ``env_fns``). The learner iterates a
synchronous ``torchrl.collectors.Collector(..., backend="ray", sync=True)``: every round each worker
returns ``[N / W, k]`` and the batch is ``[W, N / W, k]``, the same ``N × k`` transitions (slot-major
after ``reshape(-1)``) the local collector returns, which extend the learner's buffers as locally.

After each round of updates the policy's tensors are pushed (``update_policy_weights_``, TorchRL's
``RayWeightSyncScheme``): the actor's parameters and :class:`~fitrl.collectors.schedule.CollectionPolicy`'s
``warming_up`` flag, a registered buffer for this reason (Python attributes do not travel).

Checked pitfalls of torchrl 0.14.1 / Ray 2.61 (``docs/ray.md``, "Pitfalls handled") and what is done about them:
``total_frames=-1`` collects nothing (:data:`FRAMES_FOREVER` instead); CPUs are budgeted explicitly
(1 per worker, no 2 GiB memory reservation, a local cluster of exactly ``W`` CPUs); MuJoCo's batch
steps on the worker's CPUs (:class:`WorkerEnv`); each worker's policy RNG is seeded on its own
(a pickled generator would repeat one stream everywhere); Ray is started and stopped here, not by
the collector. Ray is imported inside functions only: the local backend never needs it.

Example::

    session = connect(None, workers=2)                       # a local 2-CPU cluster
    workers = RayWorkers([WorkerEnv(partial(make_env, ...)), ...], session, policy_seeds=[5, 1005])
    collector = workers.make_collector(policy, frames_per_batch=16)
    for batch in collector:                                  # [2, N/2, k]
        ...; workers.after_updates(True)                     # push the new weights
    collector.shutdown()
"""

from __future__ import annotations

import os
import socket
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from fitrl.common.ray_jobs import RAY_INSTALL_HINT, check_ray_address
from fitrl.common.ray_jobs import import_ray as _import_ray

__all__ = [
    "CPUS_PER_WORKER",
    "FRAMES_FOREVER",
    "RAY_INSTALL_HINT",
    "RayBatches",
    "RaySession",
    "RayWorkerLost",
    "RayWorkers",
    "WorkerEnv",
    "check_address",
    "code_digest",
    "connect",
    "import_ray",
    "policy_vector",
    "probe_address",
    "split_slots",
    "worker_seeds",
]

#: CPUs reserved per collection worker (its MuJoCo batch steps on as many threads).
CPUS_PER_WORKER = 1
#: ``total_frames`` of the RayCollector: its loop runs while ``collected < total_frames`` and
#: ``-1`` collects nothing in torchrl 0.14.1; the training loop decides when to stop.
FRAMES_FOREVER = 2**62
#: Seconds the driver waits for the workers to join the gloo group of the first weight sync. TorchRL 0.14.1 fixes
#: 60 s (``torchrl.weight_update._ray._DIST_TIMEOUT``), too short when other jobs starve the workers' start.
FIRST_SYNC_TIMEOUT_S = 180.0
#: Seed distance between workers (env and policy RNG), far from the resume offset 1_000_003.
WORKER_SEED_STRIDE = 1_000
#: ``FITRL_RAY_SHIP_CODE=1``: joining a cluster, ship this fitrl package to every node (runtime_env py_modules).
SHIP_CODE_ENV = "FITRL_RAY_SHIP_CODE"
#: Object store of a local cluster started here: batches are tens of kB, results smaller.
LOCAL_OBJECT_STORE_BYTES = 512 * 1024**2
_PASS_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM")  # rendering set-up the workers of a joined cluster need
_PROBE_TIMEOUT_S = 5.0
_FREE_CPU_WAIT_S = 30.0


class RayWorkerLost(ConnectionError):
    """A Ray worker (collector actor, or its node) died; the message names it and what to do.

    A ``ConnectionError`` (an ``OSError``): the CLI prints it as one line and exits 2.
    """


def import_ray(what: str = "collection.backend='ray'"):
    """The ``ray`` module, or a ``ModuleNotFoundError`` saying how to install it (:func:`fitrl.common.ray_jobs.import_ray`)."""
    return _import_ray(what)


def check_address(name: str, address: Any) -> str | None:
    """``None`` (start a local cluster), ``"auto"`` or ``"host:port"``; anything else is a ValueError
    (:func:`fitrl.common.ray_jobs.check_ray_address`: the job runner's rule, one rule for both)."""
    return check_ray_address(name, address)


def split_slots(slot_tasks: Sequence[int], workers: int) -> list[list[int]]:
    """The slot→subtask list cut in ``workers`` equal runs, in order (worker ``w``: slots ``w·m … w·m+m−1``)."""
    n = len(slot_tasks)
    if workers < 1 or n % workers:
        raise ValueError(f"{n} env slots cannot be split over {workers} workers: collection.num_envs must be a "
                         f"multiple of collection.workers")
    m = n // workers
    return [list(slot_tasks[w * m:(w + 1) * m]) for w in range(workers)]


def worker_seeds(base: int, workers: int) -> list[int]:
    """One seed per worker: ``base + 1000 w`` (worker 0 keeps the local seed)."""
    return [int(base) + WORKER_SEED_STRIDE * w for w in range(workers)]


# ------------------------------------------------------------------------------ the cluster
@dataclass
class RaySession:
    """This process's connection to a Ray cluster (for one run or one evaluation).

    Attributes:
        address: what was asked (``None``: a local cluster started here).
        owns: ``ray.init`` was called here, so :meth:`close` calls ``ray.shutdown`` (a cluster joined
            stays up; only this driver leaves it). A runtime this process had already started is reused
            and left as it was.
        cpus: the cluster's CPUs when connected.
        init_s: seconds ``ray.init`` took (0 when reused).
        reused: the runtime was there before (this process had started or joined it).
    """

    address: str | None
    owns: bool
    cpus: float
    init_s: float = 0.0
    reused: bool = False

    def close(self) -> None:
        if self.owns:
            import ray

            if ray.is_initialized():
                ray.shutdown()
            self.owns = False

    @property
    def where(self) -> str:
        if self.reused:
            return "this process had already joined"
        return "started here" if self.address is None else f"at {self.address}"


def _runtime_env() -> dict | None:
    env = {k: os.environ[k] for k in _PASS_ENV if os.environ.get(k)}
    out: dict[str, Any] = {"env_vars": env} if env else {}
    if os.environ.get(SHIP_CODE_ENV) == "1":
        import fitrl

        out["py_modules"] = [os.path.dirname(os.path.abspath(fitrl.__file__))]
    return out or None


def _resolve(name: str, address: str) -> str:
    """``host:port`` of ``address`` ("auto": ``$RAY_ADDRESS``, else the cluster ``ray start`` left here)."""
    if address != "auto":
        return address
    env = os.environ.get("RAY_ADDRESS")
    if env:
        return env
    from ray._private.services import canonicalize_bootstrap_address_or_die

    try:
        return canonicalize_bootstrap_address_or_die("auto")
    except ConnectionError as e:
        raise ConnectionError(f"{name}='auto': no Ray cluster found ({str(e).splitlines()[0]}); start one with "
                              "`ray start --head` on this node (and `ray start --address=HEAD:6379` on the "
                              "others), set RAY_ADDRESS=HEAD:6379, or set the address, or null for a local "
                              "cluster") from None


def _probe(name: str, asked: str, target: str) -> None:
    """Fail in seconds where ``ray.init`` would retry for minutes: is anything listening at ``target``?"""
    host, _, port = target.rpartition(":")
    host = host.strip("[]")
    try:
        with socket.create_connection((host, int(port)), timeout=_PROBE_TIMEOUT_S):
            pass
    except (OSError, ValueError) as e:
        via = "" if asked == target else f" (from {asked!r})"
        raise ConnectionError(f"{name}={asked!r}: no Ray cluster answers at {target}{via}: {e}. Start the head "
                              f"there with `ray start --head --port={port}` (workers: `ray start "
                              f"--address={target}`), fix the address, or set {name}=null to start a local "
                              "cluster") from None


def probe_address(address: str | None, name: str = "collection.ray_address") -> str | None:
    """Where ``address`` points (``host:port``; ``None`` for a local cluster), checked in seconds without
    starting Ray: a ``ConnectionError`` naming ``name``, the address and what to do when nothing answers.
    (What :func:`connect` does first; a caller may run it before it writes anything.)"""
    asked = check_address(name, address)
    if asked is None:
        return None
    import_ray()
    target = _resolve(name, asked)
    _probe(name, asked, target)
    return target


def connect(address: str | None, workers: int, *, cpus_per_worker: int = CPUS_PER_WORKER,
            name: str = "collection.ray_address", workers_name: str = "collection.workers") -> RaySession:
    """Start (``address=None``) or join a Ray cluster for ``workers`` workers of ``cpus_per_worker`` CPUs.

    Errors before anything runs: Ray missing (``ModuleNotFoundError``), an address where no cluster
    answers (``ConnectionError``), a cluster with fewer CPUs than the workers need (``ValueError``).
    """
    ray = import_ray()
    need = int(workers) * int(cpus_per_worker)
    t0 = time.perf_counter()
    if ray.is_initialized():  # this process already joined or started one (e.g. a test's cluster)
        session = RaySession(address=address, owns=False, cpus=0.0, reused=True)
    elif address is None:
        have = os.cpu_count() or 1
        if need > have:
            raise ValueError(f"{workers_name}={workers}: a local Ray cluster on this machine has {have} CPUs and "
                             f"{workers} workers need {need}: lower {workers_name}, or join a bigger cluster "
                             f"with {name}=auto or host:port")
        ray.init(address="local", num_cpus=need, include_dashboard=False, log_to_driver=False,
                 object_store_memory=LOCAL_OBJECT_STORE_BYTES)
        session = RaySession(address=None, owns=True, cpus=0.0)
    else:
        asked = check_address(name, address)
        target = probe_address(asked, name)
        try:
            ray.init(address=target, log_to_driver=False, runtime_env=_runtime_env())
        except ConnectionError as e:
            raise ConnectionError(f"{name}={address!r}: cannot join the Ray cluster at {target}: "
                                  f"{str(e).splitlines()[0]}") from None
        session = RaySession(address=asked, owns=True, cpus=0.0)
    session.init_s = time.perf_counter() - t0 if session.owns else 0.0
    try:
        session.cpus = float(ray.cluster_resources().get("CPU", 0.0))
        if need > session.cpus:
            raise ValueError(f"{workers_name}={workers}: the Ray cluster {session.where} has {session.cpus:g} CPUs "
                             f"and {workers} workers need {need} ({cpus_per_worker} each): lower {workers_name} "
                             "or add nodes (`ray start --address=HEAD:PORT` on more machines)")
        _wait_for_cpus(ray, need, session, workers_name, workers)
    except BaseException:
        session.close()
        raise
    return session


def _wait_for_cpus(ray, need: int, session: RaySession, workers_name: str, workers: int) -> None:
    """Actors that cannot be placed wait silently forever: refuse instead (after a short grace period,
    in which the actors of a collector just shut down give their CPUs back)."""
    deadline = time.monotonic() + _FREE_CPU_WAIT_S
    while True:
        free = float(ray.available_resources().get("CPU", 0.0))
        if free >= need:
            return
        if time.monotonic() > deadline:
            raise ValueError(f"{workers_name}={workers}: only {free:g} of the {session.cpus:g} CPUs of the Ray "
                             f"cluster {session.where} are free (other jobs hold the rest) and {workers} workers "
                             f"need {need}: wait for them, lower {workers_name}, or add nodes")
        time.sleep(0.5)


# ------------------------------------------------------------------------------ the workers
@dataclass
class WorkerEnv:
    """A worker's env factory (cloudpickled into its actor): ``make()`` with MuJoCo on ``sim_threads``.

    ``BatchSim`` steps on min(2, cpus of the machine) threads by default; a worker owns
    ``sim_threads`` CPUs of its node, so its process steps on that many (as ``fitrl run-job
    --sim-threads`` does for a job process).
    """

    make: Callable[[], Any]
    sim_threads: int = CPUS_PER_WORKER

    def __call__(self):
        from fitrl.envs.batch_sim import SIM_THREADS_ENV

        os.environ[SIM_THREADS_ENV] = str(int(self.sim_threads))  # this actor's process steps only this env
        return self.make()


def code_digest() -> str:
    """BLAKE2 digest of this fitrl package's ``*.py`` files (paths and contents): equal on the driver and a
    worker only if both run the same code, whatever the version number says."""
    import hashlib

    import fitrl

    root = Path(fitrl.__file__).resolve().parent
    h = hashlib.blake2b(digest_size=12)
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def _worker_info(collector) -> dict:
    """Runs on a worker: who it is (for error messages and the version check)."""
    import ray
    import torchrl

    import fitrl

    ctx = ray.get_runtime_context()
    return {"pid": os.getpid(), "node_id": ctx.get_node_id(), "ip": ray.util.get_node_ip_address(),
            "fitrl": fitrl.__version__, "torchrl": torchrl.__version__,
            "fitrl_path": os.path.dirname(os.path.abspath(fitrl.__file__)), "code": code_digest()}


def process_gone(pid: int) -> bool:
    """True if no live process has ``pid`` on this machine (a killed, not yet reaped one, a zombie, counts as
    gone). Without ``/proc`` (not Linux) a process that still has its pid counts as alive.

    >>> process_gone(os.getpid())
    False
    """
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False  # someone else's process: alive
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as f:
            return f.read().rsplit(")", 1)[-1].split()[0] in ("Z", "X")
    except (OSError, IndexError):
        return False


def _seed_policy(collector, seed: int) -> None:
    """Runs on a worker: its own stream for the warm-up draws and noise (one generator, shared by both)."""
    gen = getattr(collector.policy, "generator", None)
    if gen is not None:
        gen.manual_seed(int(seed))


def policy_vector(policy) -> tuple[Any, bool]:
    """The policy's parameters as one flat tensor, and its warm-up flag (compare learner and workers)."""
    import torch

    flat = torch.cat([p.detach().reshape(-1) for p in policy.parameters()])
    return flat, bool(getattr(policy, "warming_up", False))


def _worker_policy_vector(collector) -> tuple[Any, bool]:
    """Runs on a worker: :func:`policy_vector` of the policy its collector acts with."""
    return policy_vector(collector.policy)


def _peak_rss_mb(collector) -> float:
    """Runs on a worker: the peak resident memory of its process (MB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@dataclass(eq=False)
class RayWorkers:
    """The Ray backend's stand-in for the local env: what :func:`fitrl.collectors.factory.make_collector`
    builds a :class:`RayBatches` collector from.

    Args:
        env_fns: one env factory per worker (:class:`WorkerEnv`), each with its own seed and slots.
        session: the cluster connection (closed when the collector shuts down).
        policy_seeds: per-worker seed of the collection policy's RNG (:func:`worker_seeds`).
        slot_tasks: per worker, the task ids of its slots (messages, checks).
        task_names: names of the task ids.
        resume_hint: ``() -> str``, what to do when a worker dies (e.g. the ``--resume`` command).
    """

    env_fns: list[Callable[[], Any]]
    session: RaySession
    policy_seeds: list[int]
    slot_tasks: list[list[int]]
    task_names: list[str]
    resume_hint: Callable[[], str] | None = None
    collector: RayBatches | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        if not (len(self.env_fns) == len(self.policy_seeds) == len(self.slot_tasks) > 0):
            raise ValueError(f"{len(self.env_fns)} env factories, {len(self.policy_seeds)} policy seeds and "
                             f"{len(self.slot_tasks)} slot lists: expected one of each per worker")

    @property
    def num_workers(self) -> int:
        return len(self.env_fns)

    def make_collector(self, policy: TensorDictModuleBase, frames_per_batch: int) -> RayBatches:
        """The synchronous RayCollector over these workers, seeded and with the policy's weights sent."""
        if self.collector is not None:
            raise RuntimeError("these Ray workers already have a collector")
        self.collector = RayBatches(self, policy, frames_per_batch)
        return self.collector

    def after_updates(self, updated: bool) -> None:
        """After the learner's round of updates: push the weights if they changed (or the warm-up flag did)."""
        if self.collector is not None:
            self.collector.push_weights(force=updated)


@contextmanager
def first_sync_timeout(seconds: float) -> Iterator[None]:
    """Give TorchRL's weight-sync rendezvous at least ``seconds`` while the block runs (its first sync).

    TorchRL 0.14.1 reads ``torchrl.weight_update._ray._DIST_TIMEOUT`` (60 s) on the driver when it builds the gloo
    group, so it is raised here for that call and restored after; nothing changes where the name is absent.

    Examples:
        >>> from torchrl.weight_update import _ray as sync
        >>> before = sync._DIST_TIMEOUT
        >>> with first_sync_timeout(180.0):
        ...     sync._DIST_TIMEOUT.total_seconds()
        180.0
        >>> sync._DIST_TIMEOUT == before
        True
    """
    try:
        from torchrl.weight_update import _ray as sync
    except ImportError:  # no Ray weight sync in this torchrl
        yield
        return
    before = getattr(sync, "_DIST_TIMEOUT", None)
    if not isinstance(before, timedelta):
        yield
        return
    sync._DIST_TIMEOUT = max(before, timedelta(seconds=seconds))
    try:
        yield
    finally:
        sync._DIST_TIMEOUT = before


class RayBatches:
    """A started ``torchrl.collectors.Collector(..., backend="ray", sync=True)`` with fitrl's bookkeeping.

    Iterating yields the RayCollector's batches ``[W, N / W, k]`` and tallies them (:attr:`frames`:
    transitions per worker and task id). A dead worker (killed process, lost node) becomes a :class:`RayWorkerLost` that
    names it. :attr:`stats` holds the measured costs (build, first sync, pushes, batch waits).
    """

    def __init__(self, workers: RayWorkers, policy: TensorDictModuleBase, frames_per_batch: int) -> None:
        import ray
        from torchrl.collectors import Collector

        self.workers, self.policy, self.ray = workers, policy, ray
        w = workers.num_workers
        per = [len(s) for s in workers.slot_tasks]
        if frames_per_batch % w or len(set(per)) != 1 or (frames_per_batch // w) % per[0]:
            raise ValueError(f"frames_per_batch={frames_per_batch} does not split into {w} equal worker batches "
                             f"of whole time steps over {per} slots")
        self.stats: dict[str, Any] = {"workers": w, "build_s": None, "first_sync_s": None, "pushes": 0,
                                      "push_ms": [], "batches": 0, "wait_ms": []}
        self.frames = np.zeros((w, len(workers.task_names)), dtype=np.int64)  # collected [worker, task id]
        self._pushed_flag = bool(getattr(policy, "warming_up", False))
        t0 = time.perf_counter()
        self.inner = Collector(
            list(workers.env_fns), policy, backend="ray", sync=True, frames_per_batch=int(frames_per_batch),
            total_frames=FRAMES_FOREVER,
            backend_options={
                "remote_configs": {"num_cpus": CPUS_PER_WORKER},  # no 2 GiB memory reservation per actor
                "trust_policy": True,  # the policy writes "action" itself
                "collector_kwargs": {"track_traj_ids": False, "auto_register_policy_transforms": False},
            })
        try:
            actors = self.inner.remote_collectors
            self.info = self._call_all(_worker_info)
            self._check_versions()
            ray.get([a.__ray_call__.remote(_seed_policy, s) for a, s in zip(actors, workers.policy_seeds)])
            self.stats["build_s"] = time.perf_counter() - t0
            t1 = time.perf_counter()
            with first_sync_timeout(FIRST_SYNC_TIMEOUT_S):
                self.inner.update_policy_weights_()  # the learner's weights and warm-up flag, before the first batch
            self.stats["first_sync_s"] = time.perf_counter() - t1
        except BaseException:
            self.inner.shutdown()
            raise
        self._actor_ids = [a._actor_id.hex() for a in actors]

    # ------------------------------------------------------------------ the collector protocol
    def __iter__(self) -> Iterator[TensorDictBase]:
        it = iter(self.inner)
        while True:
            t0 = time.perf_counter()
            try:
                batch = next(it)
            except StopIteration:
                return
            except self.ray.exceptions.RayActorError as e:
                raise self._lost(e) from e
            self.stats["wait_ms"].append(1e3 * (time.perf_counter() - t0))
            self._tally(batch)
            yield batch

    def update_policy_weights_(self) -> None:
        self.push_weights(force=True)

    def push_weights(self, force: bool = True) -> None:
        """Send the policy's tensors to every worker (``force=False``: only if the warm-up flag changed)."""
        flag = bool(getattr(self.policy, "warming_up", False))
        if not force and flag == self._pushed_flag:
            return
        t0 = time.perf_counter()
        try:
            self.inner.update_policy_weights_()
        except Exception as e:  # noqa: BLE001 - a dead peer shows up as a gloo or Ray error: name it if so
            dead = self._dead_workers()
            if dead:
                raise self._lost(e, dead[0]) from e
            raise
        self._pushed_flag = flag
        self.stats["pushes"] += 1
        self.stats["push_ms"].append(1e3 * (time.perf_counter() - t0))

    def shutdown(self) -> None:
        """Stop the workers, then leave (or stop) the cluster."""
        try:
            self.inner.shutdown()
        finally:
            self.workers.session.close()

    # ------------------------------------------------------------------ worker access
    def worker_weights(self) -> list[tuple[Any, bool]]:
        """Each worker's :func:`policy_vector` (after a push: equal to the learner's)."""
        return self._call_all(_worker_policy_vector)

    def worker_memory_mb(self) -> list[float]:
        """Peak resident memory of each worker process (MB)."""
        return [float(x) for x in self._call_all(_peak_rss_mb)]

    def _call_all(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        return self.ray.get([a.__ray_call__.remote(fn, *args) for a in self.inner.remote_collectors])

    # ------------------------------------------------------------------ helpers
    def _tally(self, batch: TensorDictBase) -> None:
        self.stats["batches"] += 1  # a sync batch is [W, N / W, k]: worker-major
        n = self.frames.shape[1]
        ids = batch.get("task_id").reshape(self.workers.num_workers, -1).numpy()
        for i, row in enumerate(ids):
            self.frames[i] += np.bincount(row, minlength=n)[:n]

    def _check_versions(self) -> None:
        """Every worker runs this driver's fitrl code and torchrl version, or a ValueError says which does not."""
        import torchrl

        import fitrl

        mine = (fitrl.__version__, torchrl.__version__, code_digest())
        for i, inf in enumerate(self.info):
            if (inf["fitrl"], inf["torchrl"], inf["code"]) != mine:
                what = ("other fitrl code" if inf["fitrl"] == mine[0] and inf["torchrl"] == mine[1]
                        else f"fitrl {inf['fitrl']} / torchrl {inf['torchrl']}")
                raise ValueError(f"Ray worker {i} on node {inf['ip']} runs {what} ({inf['fitrl_path']}) than this "
                                 f"driver (fitrl {mine[0]} / torchrl {mine[1]}, {Path(fitrl.__file__).parent}): "
                                 f"install the same fitrl wheel on every node, or set {SHIP_CODE_ENV}=1 to ship "
                                 "this code with the job (docs/ray.md)")

    def _dead_workers(self) -> list[int]:
        """The workers that died: those on this node whose process is gone (known at once, whatever the load),
        else those whose actor Ray reports dead within 30 s."""
        here = self.ray.get_runtime_context().get_node_id()
        gone = [i for i, inf in enumerate(self.info) if inf.get("node_id") == here and process_gone(int(inf["pid"]))]
        if gone:
            return gone
        refs = [a.__ray_ready__.remote() for a in self.inner.remote_collectors]
        dead = []
        for i, r in enumerate(refs):
            try:
                self.ray.get(r, timeout=30)
            except self.ray.exceptions.RayActorError:
                dead.append(i)
            except self.ray.exceptions.GetTimeoutError:
                pass
        return dead

    def _lost(self, err: BaseException, index: int | None = None) -> RayWorkerLost:
        if index is None:
            aid = getattr(err, "actor_id", None)
            index = self._actor_ids.index(aid) if aid in self._actor_ids else None
        w = self.workers
        if index is not None:
            inf = self.info[index]
            slots = ",".join(w.task_names[t] for t in w.slot_tasks[index])
            who = (f"Ray collection worker {index} of {w.num_workers} (pid {inf['pid']} on node {inf['ip']}, "
                   f"slots {slots})")
        else:
            who = f"a Ray collection worker (of {w.num_workers})"
        text = " ".join(str(err).split())
        reason = text[:240] + ("…" if len(text) > 240 else "")
        hint = w.resume_hint() if w.resume_hint is not None else "start the collection again"
        return RayWorkerLost(f"{who} died: {reason}. {hint}")
