"""Evaluation on Ray: cells (a method on a task list) spread over Ray workers, the numbers of local.

A cell is one :func:`fitrl.evaluation.evaluate.evaluate_method` call, and each worker makes exactly
that call: the same tasks in the same order (the task index ``j`` the multi-task actor's one-hot and
the episode seeds ``episode_seed(seed, j, k)`` are built on), the same trials, env batches and
policy. So the rows (:class:`~fitrl.episodes.CellResult`) and episode records are those of
the local evaluation for the same seeds, whichever worker or node ran them (``tests/test_ray.py``
checks equality on both a constant-gain and a learned method). Cells run in parallel; one cell is
not split (a split would change the env batches a learned actor sees, not the seeds).

A learned method's run folder need not exist on the workers: its ``actor_meta.json`` and weights are
read here and written to a scratch folder on the worker that runs the cell.

Example::

    cells = [EvalCell("fvfc-cp", tasks, 50, 0, variation), EvalCell("fbcc", tasks, 50, 0, variation)]
    for results, records in evaluate_cells(cells, backend="ray", workers=2):
        rows += [c.row() for c in results]
"""

from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Sequence

from fitrl.collectors.ray_collection import RayWorkerLost, connect, import_ray
from fitrl.common.validate import check_choice, check_int
from fitrl.envs.batch_sim import SIM_THREADS_ENV
from fitrl.envs.tasks import Task
from fitrl.envs.variation import VariationConfig
from fitrl.episodes import CellResult, EpisodeRecord
from fitrl.evaluation.evaluate import check_run_method, evaluate_method
from fitrl.models.saved_actor import META_FILE, load_actor, weights_file
from fitrl.training.kept import resolve_which
from fitrl.transforms.methods import method_spec

__all__ = ["EVAL_BACKENDS", "EvalCell", "evaluate_cells"]

EVAL_BACKENDS = ("local", "ray")
_SIM_THREADS = 1  # a worker holds one CPU: its MuJoCo batch and torch use one thread
_RETRIES = 2  # reruns of a cell whose worker process died


@dataclass(frozen=True)
class EvalCell:
    """The arguments of one :func:`~fitrl.evaluation.evaluate.evaluate_method` call (see there)."""

    method: str
    tasks: tuple[Task, ...]
    trials: int
    seed: int
    variation: VariationConfig
    vision: str = "analytic"
    run_dir: str | None = None
    which: str = "best"
    k_hat: tuple[float, ...] | None = None
    keep_traces: bool = False
    max_envs: int = 200
    groups: tuple[str, ...] | None = None
    cell: str | None = None  # a constant method's cell (its gains and episodes); None: realistic

    def run(self) -> tuple[list[CellResult], list[EpisodeRecord]]:
        """Evaluate here (what a worker does)."""
        return evaluate_method(self.method, list(self.tasks), self.trials, self.seed, self.variation,
                               vision=self.vision, run_dir=self.run_dir, which=self.which,
                               k_hat=None if self.k_hat is None else list(self.k_hat),
                               keep_traces=self.keep_traces, max_envs=self.max_envs,
                               groups=None if self.groups is None else list(self.groups), cell=self.cell)

    @property
    def label(self) -> str:
        return f"{self.method} on {','.join(t.name for t in self.tasks)}"


def evaluate_cells(cells: Sequence[EvalCell], *, backend: str = "ray", workers: int | None = None,
                   address: str | None = None, echo: Callable[[str], None] | None = None
                   ) -> list[tuple[list[CellResult], list[EpisodeRecord]]]:
    """``[cell.run() for cell in cells]``, with ``backend="ray"`` on up to ``workers`` Ray workers.

    Args:
        cells: what to evaluate; results come back in this order.
        backend: ``local`` (here, one cell after another) or ``ray``.
        workers: cells run at once (1 CPU each); ``None``: one per cell, at most the cluster's CPUs.
        address: ``None`` starts a local cluster (``workers`` CPUs); ``"auto"`` or ``"host:port"`` joins
            one (``$RAY_ADDRESS`` for ``auto``). A process that already runs Ray keeps its cluster.
        echo: progress lines (``None``: quiet).

    Raises:
        ValueError: bad arguments, a learned method without its run, a cluster too small.
        ConnectionError: no cluster at ``address``; a worker that died (names its cell).
    """
    check_choice("backend", backend, EVAL_BACKENDS)
    cells = [_resolved(c) for c in cells]  # kept:MODE read here, where the run's evaluation log is
    if workers is not None:
        check_int("workers", workers, lo=1)
    if backend == "local" or not cells:
        return [_echoed(c, echo).run() for c in cells]
    try:
        import_ray("backend='ray'")
    except ImportError as e:  # a usage error here: the CLI prints it as one line
        raise ValueError(str(e)) from None
    files = [_run_files(c) for c in cells]  # a missing or foreign run fails here, before Ray starts
    return _on_ray(cells, files, workers, address, echo)


def _resolved(cell: EvalCell) -> EvalCell:
    """``cell`` with ``which="kept:MODE"`` replaced by the weights that hold that step's actor
    (:func:`fitrl.training.kept.resolve_which`)."""
    if cell.run_dir is None or not method_spec(cell.method).learned:
        return cell
    return replace(cell, which=resolve_which(cell.run_dir, cell.which))


def _echoed(cell: EvalCell, echo) -> EvalCell:
    if echo is not None:
        echo(f"evaluate {cell.label}")
    return cell


def _run_files(cell: EvalCell) -> dict[str, bytes] | None:
    """A learned method's actor files (checked as the local evaluation would), to ship to the worker."""
    if not method_spec(cell.method).learned:
        return None
    if cell.run_dir is None:
        raise ValueError(f"method {cell.method!r} is learned: give its run folder (--run RUN_DIR)")
    _, meta = load_actor(cell.run_dir, cell.which)
    check_run_method(cell.method, meta, cell.run_dir)
    d = Path(cell.run_dir)
    return {name: (d / name).read_bytes() for name in (META_FILE, weights_file(cell.which))}


def _remote_cell(cell: EvalCell, files: dict[str, bytes] | None):
    """Runs on a worker: the cell, from a scratch copy of its run's actor files when it has some."""
    import torch

    torch.set_num_threads(_SIM_THREADS)
    os.environ[SIM_THREADS_ENV] = str(_SIM_THREADS)  # this task's process holds one CPU
    if files is None:
        return cell.run()
    with tempfile.TemporaryDirectory(prefix="fitrl-eval-") as tmp:
        for name, blob in files.items():
            (Path(tmp) / name).parent.mkdir(parents=True, exist_ok=True)
            (Path(tmp) / name).write_bytes(blob)
        return replace(cell, run_dir=tmp).run()


def _on_ray(cells: list[EvalCell], files: list, workers: int | None, address: str | None, echo):
    """Up to ``workers`` cells at once as Ray tasks of 1 CPU; a task whose worker dies is run again
    (up to :data:`_RETRIES` times: a cell is deterministic, so a rerun gives the same numbers)."""
    want = workers
    if want is None and address is None:
        want = max(1, min(len(cells), os.cpu_count() or 1))
    session = connect(address, want or 1, name="address (RAY_ADDRESS)", workers_name="workers")
    try:
        import ray

        if want is None:  # a joined cluster: one cell per CPU it has
            want = max(1, min(len(cells), int(session.cpus)))
        remote = ray.remote(num_cpus=1, max_retries=_RETRIES)(_remote_cell)
        pending: dict[Any, int] = {}
        out: list = [None] * len(cells)
        t0, nxt = time.perf_counter(), 0
        while nxt < len(cells) or pending:
            while nxt < len(cells) and len(pending) < want:
                _echoed(cells[nxt], echo)
                pending[remote.remote(cells[nxt], files[nxt])] = nxt
                nxt += 1
            done, _ = ray.wait(list(pending), num_returns=1)
            i = pending.pop(done[0])
            try:
                out[i] = ray.get(done[0])
            except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                    ray.exceptions.LocalRayletDiedError) as e:
                raise RayWorkerLost(f"the Ray workers evaluating {cells[i].label} died {_RETRIES + 1} times "
                                    f"({' '.join(str(e).split())[:200]}); evaluate it again (cells are "
                                    "independent: the others are unaffected)") from e
            if echo is not None:
                echo(f"done {cells[i].label} ({time.perf_counter() - t0:.1f} s)")
        return out
    finally:
        session.close()
