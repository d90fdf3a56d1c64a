"""The pipeline's evaluation stage: every available method on E1–E4, G1–G8, the fit sweep, and traces.

Reads the run folders the pipeline wrote (``mtrl``, ``mtrl/student``, ``dr``, ``mdrl-T1``, ``mdrl-T4``,
``strl-T*``) and writes ``eval/results.json`` (rows in the ``fitrl evaluate`` JSON layout) and
``eval/traces.npz`` (force and depth trajectories for Figs. 9–10). Methods whose runs are missing are
listed under ``"missing"``.

The suite is one part per method (:func:`evaluate_part`); ``fitrl run`` with ``jobs >= 2`` evaluates
the parts in separate processes (``run_suite(..., methods=[m])``) and :func:`merge_suite` combines
them into the same two files, cell for cell what one process writes.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from fitrl.envs.tasks import FitRange, Task, batch_groups, decompose_fit_range, fit_sweep
from fitrl.common.io import atomic_write, json_safe, write_json_atomic
from fitrl.envs.cells import cell_sim_config, cell_variation
from fitrl.episodes import sim_config_from_meta
from fitrl.episodes.policy_env import meta_cell
from fitrl.evaluation.evaluate import evaluate_method
from fitrl.models.saved_actor import read_meta

TRACE_TASKS = ("T2", "T3")  # Fig. 9: one trial per method under the same initial error


def _has_actor(d: Path) -> bool:
    return (d / "actor_meta.json").exists() and (d / "actor.pt").exists()


def available_runs(root: Path, has_actor: Callable[[Path], bool] = _has_actor
                   ) -> dict[str, list[tuple[str, Path | None, list[str] | None]]]:
    """method → [(label, run_dir, task names it is evaluated on (None: all))]; ``has_actor(folder)`` says
    whether a run folder holds a saved actor (default: ``actor_meta.json`` and ``actor.pt`` exist)."""
    runs: dict[str, list] = {"fbcc": [("fbcc", None, None)], "fvfc-cp": [("fvfc-cp", None, None)]}
    if has_actor(root / "mtrl"):
        runs["fvfc-mtrl"] = [("fvfc-mtrl", root / "mtrl", None)]
    if has_actor(root / "mtrl" / "student"):
        runs["fvfc-mtrl-pd"] = [("fvfc-mtrl-pd", root / "mtrl" / "student", None)]
    if has_actor(root / "dr"):
        runs["dr"] = [("dr", root / "dr", None)]
    mdrl = [("mdrl", root / f"mdrl-{t}", tl) for t, tl in (("T1", ["T1", "T2"]), ("T4", ["T3", "T4"]))
            if has_actor(root / f"mdrl-{t}")]
    if mdrl:
        runs["mdrl"] = mdrl
    strl = [("fvfc-strl", root / f"strl-{t}", [t]) for t in ("T1", "T2", "T3", "T4") if has_actor(root / f"strl-{t}")]
    if strl:
        runs["fvfc-strl"] = strl
    return runs


GROUP_METHODS = ("fvfc-mtrl-pd", "fvfc-cp", "fbcc", "dr")  # Table 6 rows in this order, then mdrl
SWEEP_METHODS = ("fvfc-mtrl-pd", "fvfc-cp", "dr")
LEARNED = ("fvfc-mtrl", "fvfc-mtrl-pd", "dr", "mdrl", "fvfc-strl")
SECTIONS = ("subtasks", "groups", "sweep")


@dataclass(frozen=True)
class PartCall:
    """One :func:`~fitrl.evaluation.evaluate.evaluate_method` call of a method's part: ``trials`` episodes
    of each of ``tasks``. ``use``: ``subtasks`` / ``groups`` / ``sweep`` (rows of that section),
    ``fig9`` / ``fig10`` (traces); ``keep_only``: the task names whose rows are kept (None: all);
    ``tag_run``: the rows name the run folder (``"run"``)."""

    use: str
    label: str
    run_dir: Path | None
    tasks: tuple[Task, ...]
    trials: int
    group_names: tuple[str, ...] | None = None
    keep_only: tuple[str, ...] | None = None
    tag_run: bool = False

    @property
    def episodes(self) -> int:
        return len(self.tasks) * self.trials


def part_calls(cfg, method: str, runs: Mapping[str, list]) -> list[PartCall]:
    """The evaluation calls of ``method``'s part, in order (``runs``: :func:`available_runs`): E1–E4
    (Tables 3–5) and Fig. 9's traces (trial 0 of T2, T3), G1–G8 (Table 6; MDRL paired, T4 for clearance,
    T1 for interference) and Fig. 10's traces (5 trials per group, the student), the fit sweep."""
    if method not in runs:
        return []
    subtasks = decompose_fit_range(FitRange())
    groups = batch_groups()
    trials = int(cfg.trials)
    calls: list[PartCall] = []
    for label, run_dir, names in runs[method]:
        # fvfc-mtrl is given the task id: its env must hold its training task list
        tasks = subtasks if names is None or method == "fvfc-mtrl" else [t for t in subtasks if t.name in names]
        calls.append(PartCall("subtasks", label, run_dir, tuple(tasks), trials,
                              keep_only=None if names is None else tuple(names), tag_run=True))
        tr_tasks = [t for t in tasks if t.name in TRACE_TASKS]
        if tr_tasks and method != "fvfc-mtrl":
            calls.append(PartCall("fig9", label, run_dir, tuple(tr_tasks), 1))
    if cfg.groups:
        if method in GROUP_METHODS:
            run_dir = runs[method][0][1]
            calls.append(PartCall("groups", method, run_dir, tuple(groups), trials,
                                  group_names=tuple(g.name for g in groups)))
        if method == "mdrl":
            by = {str(d.name): d for _, d, _ in runs["mdrl"]}
            for g in groups:
                d = by.get("mdrl-T4" if g.fit > 0 else "mdrl-T1")
                if d is not None:
                    calls.append(PartCall("groups", f"mdrl({d.name})", d, (g,), trials, group_names=(g.name,),
                                          tag_run=True))
        if method == "fvfc-mtrl-pd":
            calls.append(PartCall("fig10", method, runs[method][0][1], tuple(groups), 5))
    if int(cfg.sweep_points) >= 2 and method in SWEEP_METHODS:
        calls.append(PartCall("sweep", method, runs[method][0][1], tuple(fit_sweep(points=int(cfg.sweep_points))),
                              int(cfg.sweep_trials)))
    return calls


def planned_episodes(cfg, method: str, run_names: Sequence[str]) -> int:
    """The episodes :func:`evaluate_part` runs for ``method`` once the training runs ``run_names`` (run
    folder names under the root: ``mtrl``, ``dr``, ``mdrl-T1``, ...) have their actors; ``mtrl``
    brings the student (``mtrl/student``, the distillation's). ``fitrl run`` orders its evaluation
    jobs by it (:func:`fitrl.pipeline.jobs.pipeline_jobs`)."""
    have = {*run_names, *(["mtrl/student"] if "mtrl" in run_names else [])}
    root = Path("<root>")
    runs = available_runs(root, lambda d: d.relative_to(root).as_posix() in have)
    return sum(c.episodes for c in part_calls(cfg, method, runs))


def evaluate_part(root: str | Path, cfg, method: str, echo: Callable = print) -> dict:
    """Every cell of one method: ``{"subtasks", "groups", "sweep": rows, "traces": {key: array}}``.

    Empty when ``method`` has no run folder in ``root``. Each cell's episodes are seeded by (seed, the
    task's episode key, trial) only (:func:`fitrl.episodes.episode_keys`), so a method evaluated alone
    (another process, another order) gives the same numbers as inside the whole suite. The calls are
    :func:`part_calls`'.
    """
    root = Path(root)
    runs = available_runs(root)
    part: dict = {"subtasks": [], "groups": [], "sweep": [], "traces": {}}
    calls = part_calls(cfg, method, runs)
    if not calls:
        return part
    # every method runs in the cell the teachers were trained in (fitrl.envs.cells; the calibrated one without them)
    meta = read_meta(root / "mtrl") if _has_actor(root / "mtrl") else None
    cell = meta_cell(meta) if meta is not None else "realistic"
    kw = dict(seed=int(cfg.seed), variation=cell_variation(cell, str(cfg.variation)), vision=str(cfg.vision))
    if method not in LEARNED:
        # a constant baseline runs the episodes the teachers were trained on (their cell and env.episode)
        kw["config"] = sim_config_from_meta(meta) if meta is not None else cell_sim_config(cell)
        kw["cell"] = cell  # with that cell's tuned gains (fitrl.transforms.cell_gains)
    traces = part["traces"]
    for c in calls:
        echo(f"evaluate {c.label} on {[t.name for t in c.tasks]}")
        cells, recs = evaluate_method(method, list(c.tasks), c.trials, run_dir=str(c.run_dir) if c.run_dir else None,
                                      keep_traces=c.use in ("fig9", "fig10"),
                                      groups=list(c.group_names) if c.group_names else None, **kw)
        if c.use in SECTIONS:
            tag = {"run": str(c.run_dir) if c.run_dir else None} if c.tag_run else {}
            part[c.use] += [cell.row() | tag for cell in cells if c.keep_only is None or cell.task in c.keep_only]
        elif c.use == "fig9":
            for r in recs:
                traces[f"fig9/{r.task}/{method}/force"] = r.trace["force"]
                traces[f"fig9/{r.task}/{method}/depth"] = r.trace["depth"]
        else:  # fig10: 5 trials per group with traces
            for g in c.tasks:
                rs = [r for r in recs if r.task == g.name]
                traces[f"fig10/{g.name}/force"] = np.stack([r.trace["force"] for r in rs])
                traces[f"fig10/{g.name}/depth"] = np.stack([r.trace["depth"] for r in rs])
    return part


def merge_parts(root: str | Path, cfg, parts: Mapping[str, dict]) -> tuple[dict, dict[str, np.ndarray]]:
    """``eval/results.json``'s content and the traces from one part per available method, in the
    suite's order (subtasks by method, Table 6 rows as :data:`GROUP_METHODS` then mdrl, the sweep)."""
    runs = available_runs(Path(root))
    lost = [m for m in runs if m not in parts]
    if lost:
        raise ValueError(f"no evaluation part for method(s) {lost} (of {list(runs)}); evaluate them first")
    res: dict = {"subtasks": [], "groups": [], "sweep": [], "trials": int(cfg.trials), "seed": int(cfg.seed),
                 "variation": str(cfg.variation), "vision": str(cfg.vision),
                 "group_fits_mm": {g.name: g.fit * 1e3 for g in batch_groups()},
                 "missing": [m for m in LEARNED if m not in runs]}
    for m in runs:
        res["subtasks"] += parts[m]["subtasks"]
    for m in [*GROUP_METHODS, "mdrl"]:
        if m in runs:
            res["groups"] += parts[m]["groups"]
    for m in SWEEP_METHODS:
        if m in runs:
            res["sweep"] += parts[m]["sweep"]
    traces = {k: v for m in runs for k, v in parts[m]["traces"].items() if k.startswith("fig9/")}
    traces |= {k: v for m in runs for k, v in parts[m]["traces"].items() if not k.startswith("fig9/")}
    return res, traces


def part_files(root: str | Path, method: str) -> tuple[Path, Path]:
    """Where one method's part is kept: ``eval/parts/<method>.json`` (rows) and ``.npz`` (traces)."""
    d = Path(root) / "eval" / "parts"
    return d / f"{method}.json", d / f"{method}.npz"


def save_part(root: str | Path, method: str, part: dict) -> None:
    """Write a part (traces first, the JSON last: the JSON existing means the part is complete)."""
    rows_file, traces_file = part_files(root, method)
    rows_file.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(traces_file, lambda f: np.savez_compressed(f, **part["traces"]))
    write_json_atomic(rows_file, json_safe({k: part[k] for k in SECTIONS}))


def load_part(root: str | Path, method: str) -> dict:
    rows_file, traces_file = part_files(root, method)
    part = json.loads(rows_file.read_text())
    with np.load(traces_file) as z:
        part["traces"] = {k: z[k] for k in z.files}
    return part


def _write(root: Path, res: dict, traces: dict[str, np.ndarray]) -> None:
    out_dir = root / "eval"
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out_dir / "results.json", json_safe(res))
    np.savez_compressed(out_dir / "traces.npz", **traces)


def run_suite(root: str | Path, cfg, echo: Callable = print, methods: Sequence[str] | None = None) -> dict:
    """Evaluate every available method and write ``eval/results.json`` and ``eval/traces.npz``.

    With ``methods``, evaluate only those and save each as a part (``eval/parts/``) for
    :func:`merge_suite` to combine: the evaluation split over processes, same files, same numbers.
    Returns the results (``methods``: ``{method: part}``).
    """
    root = Path(root)
    if methods is not None:
        unknown = [m for m in methods if m not in ("fbcc", "fvfc-cp", *LEARNED)]
        if unknown:
            raise ValueError(f"unknown method(s) {unknown}; allowed: fbcc, fvfc-cp, {', '.join(LEARNED)}")
        parts = {m: evaluate_part(root, cfg, m, echo) for m in methods}
        for m, part in parts.items():
            save_part(root, m, part)
        return parts
    parts = {m: evaluate_part(root, cfg, m, echo) for m in available_runs(root)}
    res, traces = merge_parts(root, cfg, parts)
    _write(root, res, traces)
    return res


def merge_suite(root: str | Path, cfg) -> dict:
    """Combine the saved parts of every available method into ``eval/results.json`` and ``traces.npz``."""
    root = Path(root)
    runs = available_runs(root)
    missing = [str(part_files(root, m)[0]) for m in runs if not part_files(root, m)[0].exists()]
    if missing:
        raise ValueError(f"evaluation parts missing: {', '.join(missing)} (run_suite(..., methods=[...]) first)")
    res, traces = merge_parts(root, cfg, {m: load_part(root, m) for m in runs})
    _write(root, res, traces)
    return res
