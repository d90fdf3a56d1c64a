"""Checkpoint selection on a validation set of synthetic groups (``eval.validation``, ``eval.select=validation``).

The paper selects nothing: it reports the trained policy on E1–E4 and G1–G8. fitrl's in-training evaluator
keeps the best actor by its success on the training subtasks (``eval.select``), which rewards seeds that fit
the four training holes and says nothing about a hole the training never saw. ``eval.validation`` adds a
list of synthetic cells (beyond the paper), each a mapping::

    {fit_mm: -0.045, chamfer_mm: 0.05, deform_um: null, edge_break_um: null}

(``fit_mm`` required; ``chamfer_mm``: the hole's 45° chamfer, null = the cell's; ``deform_um``: a
mid-height peg bulge, null = none; ``edge_break_um``: the hole's edge break where ``chamfer_mm`` is 0,
null = the cell's). They are evaluated beside the training tasks at every training evaluation (same
seed, their own episode seeds, ``eval.validation_trials`` of them per cell, null = ``eval.trials``) and logged
under ``validation``; ``eval.select=validation``
ranks actors by the mean success over the tasks and the validation cells together, then the weakest
validation cell, then the mean reward over both; ``eval.select=validation_worst`` ranks the weakest validation
cell first, then that mean, then the reward (a maximin key: one cell beyond the training holes that fails is not
averaged away by the cells that pass).

A validation cell may not be one of the evaluation's cells: one equal (fit to 0.5 µm, chamfer to 1 µm,
bulge to 0.5 µm) to a batch group G1–G8 (:func:`fitrl.envs.tasks.batch_groups`) or to a point of the
pipeline's default fit sweep (:func:`fitrl.envs.tasks.fit_sweep`, default geometry) is refused, one line
naming it: selecting on the cells the report scores would make the report a training number.

A task-encoded actor (MTSAC) is given the id of the training subtask whose fit interval holds the cell's
fit (the nearest interval's for a fit outside them all), as a user who knows the batch's nominal fit would.

Examples:
    >>> [t.name for t in validation_tasks([{"fit_mm": -0.045, "chamfer_mm": 0.05}, {"fit_mm": 0.025}])]
    ['V1', 'V2']
    >>> validation_tasks([{"fit_mm": -0.03124}], default_chamfer=1e-4)
    Traceback (most recent call last):
    ...
    ValueError: eval.validation[0]={'fit_mm': -0.03124}: equal to evaluation group G3 (fit -0.03124 mm, chamfer 0.1 mm, no bulge); choose a cell that is not G1-G8 nor a fit-sweep point
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Mapping, Sequence

import numpy as np

from fitrl.envs.config import MAX_ABS_FIT, GeometryConfig
from fitrl.envs.tasks import Task, batch_groups, fit_sweep

__all__ = ["VALIDATION_KEYS", "encoded_index", "selection_key_validation", "selection_key_validation_worst",
           "validation_tasks"]

VALIDATION_KEYS = ("fit_mm", "chamfer_mm", "deform_um", "edge_break_um")
_TOL_FIT, _TOL_CHAMFER, _TOL_DEFORM = 0.5e-6, 1e-6, 0.5e-6


def _number(where: str, key: str, value: Any, lo: float, hi: float, *, open_lo: bool = False) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)
    if not ok or value > hi or value < lo or (open_lo and value == lo):
        bracket = "(" if open_lo else "["
        raise ValueError(f"{where}.{key}={value!r}: expected a number in {bracket}{lo:g}, {hi:g}]")
    return float(value)


def _signature(task: Task, default_chamfer: float) -> tuple[float, float, float]:
    """(fit m, chamfer m, bulge m) of ``task``: the cells' identity for the refusal."""
    g = task.geometry
    deform = float(g.get("deform_size", 0.0)) if g.get("deform", "none") != "none" else 0.0
    return task.fit, float(g.get("chamfer", default_chamfer)), deform


def _describe(sig: tuple[float, float, float]) -> str:
    f, c, d = sig
    return f"fit {f * 1e3:g} mm, chamfer {c * 1e3:g} mm, " + (f"bulge {d * 1e6:g} µm" if d else "no bulge")


def validation_tasks(cells: Sequence[Mapping[str, Any]], default_chamfer: float | None = None) -> list[Task]:
    """The :class:`~fitrl.envs.tasks.Task` of each ``eval.validation`` cell (``V1`` …, the paper's ±0.3 mm /
    ±0.5° start errors); a bad or forbidden cell is a ``ValueError`` naming it (module doc).

    ``default_chamfer``: the cell's hole chamfer (m) where a cell gives none (default: GeometryConfig's).
    """
    chamfer0 = GeometryConfig().chamfer if default_chamfer is None else float(default_chamfer)
    top_chamfer = min(1.0, GeometryConfig().wall_thickness * 1e3)
    forbidden = [(f"evaluation group {t.name}", _signature(t, chamfer0)) for t in batch_groups()]
    forbidden += [(f"fit-sweep point {t.name}", _signature(t, chamfer0)) for t in fit_sweep()]
    out: list[Task] = []
    for i, cell in enumerate(cells):
        where = f"eval.validation[{i}]"
        if not isinstance(cell, Mapping):
            raise ValueError(f"{where}={cell!r}: expected a mapping with fit_mm (and optionally chamfer_mm, "
                             "deform_um, edge_break_um)")
        cell = dict(cell)
        unknown = [k for k in cell if k not in VALIDATION_KEYS]
        if unknown or "fit_mm" not in cell:
            raise ValueError(f"{where}={cell!r}: keys {', '.join(VALIDATION_KEYS)} (fit_mm required), got "
                             f"{', '.join(map(str, cell)) or 'none'}")
        lim = MAX_ABS_FIT * 1e3
        fit = _number(where, "fit_mm", cell["fit_mm"], -lim, lim) * 1e-3
        geometry: dict[str, Any] = {}
        if cell.get("chamfer_mm") is not None:
            geometry["chamfer"] = round(_number(where, "chamfer_mm", cell["chamfer_mm"], 0.0, top_chamfer) * 1e-3, 12)
        if cell.get("deform_um") is not None:
            size = _number(where, "deform_um", cell["deform_um"], 0.0, 100.0, open_lo=True)
            geometry |= {"deform": "bulge", "deform_size": round(size * 1e-6, 12)}
        if cell.get("edge_break_um") is not None:
            if geometry.get("chamfer", chamfer0) != 0.0:
                raise ValueError(f"{where}.edge_break_um={cell['edge_break_um']!r}: the hole's edge break is its "
                                 "edge only without a chamfer: give chamfer_mm: 0 too")
            geometry["hole_edge_break"] = round(_number(where, "edge_break_um", cell["edge_break_um"], 0.0, 200.0) * 1e-6, 12)
        task = Task(f"V{i + 1}", float(round(fit, 9)), None, geometry=geometry)
        sig = _signature(task, chamfer0)
        edge_differs = "hole_edge_break" in geometry and geometry["hole_edge_break"] != GeometryConfig().hole_edge_break
        for name, other in forbidden:
            same = (abs(sig[0] - other[0]) < _TOL_FIT and abs(sig[1] - other[1]) < _TOL_CHAMFER
                    and abs(sig[2] - other[2]) < _TOL_DEFORM)
            if same and not edge_differs:
                raise ValueError(f"{where}={cell!r}: equal to {name} ({_describe(other)}); choose "
                                 "a cell that is not G1-G8 nor a fit-sweep point")
        for prev in out:
            if _signature(prev, chamfer0) == sig and prev.geometry == task.geometry:
                raise ValueError(f"{where}={cell!r}: the same cell as {prev.name}")
        out.append(task)
    return out


def encoded_index(task: Task, train: Sequence[Task]) -> int:
    """The training subtask a task-encoded actor is told for ``task``: the one whose interval holds its fit,
    else the nearest interval's (a subtask without an interval: its fit's distance)."""

    def dist(t: Task) -> float:
        if t.interval is None:
            return abs(task.fit - t.fit)
        lo, hi = t.interval
        return 0.0 if lo <= task.fit <= hi else min(abs(task.fit - lo), abs(task.fit - hi))

    return int(np.argmin([dist(t) for t in train]))


def encoded_tasks(task: Task, train: Sequence[Task]) -> tuple[list[Task], int]:
    """``train`` with the entry :func:`encoded_index` picks replaced by ``task`` under that subtask's name
    (a task-encoded env indexes its one-hot by the training task list), and that index."""
    k = encoded_index(task, train)
    tasks = list(train)
    tasks[k] = replace(task, name=train[k].name)
    return tasks, k


def selection_key_validation(res: Mapping[str, Any]) -> tuple[float, float, float]:
    """``eval.select=validation``: (mean success over the tasks and validation cells together, the weakest
    validation cell's success, the mean reward over both).

    Examples:
        >>> r = {"tasks": {"T1": {"success": 1.0, "reward": 9.0}},
        ...      "validation": {"V1": {"success": 0.5, "reward": 3.0}}}
        >>> selection_key_validation(r)
        (0.75, 0.5, 6.0)
    """
    val = res.get("validation") or {}
    if not val:
        raise ValueError("eval.select='validation' / 'validation_worst' needs eval.validation cells (none were evaluated)")
    rows = list(res["tasks"].values()) + list(val.values())
    return (float(np.mean([r["success"] for r in rows])), float(min(r["success"] for r in val.values())),
            float(np.mean([r["reward"] for r in rows])))


def selection_key_validation_worst(res: Mapping[str, Any]) -> tuple[float, float, float]:
    """``eval.select=validation_worst``: (the weakest validation cell's success, the mean success over the tasks
    and validation cells together, the mean reward over both): :func:`selection_key_validation` with its first
    two terms swapped.

    Examples:
        >>> r = {"tasks": {"T1": {"success": 1.0, "reward": 9.0}},
        ...      "validation": {"V1": {"success": 0.5, "reward": 3.0}, "V2": {"success": 0.7, "reward": 5.0}}}
        >>> selection_key_validation_worst(r)
        (0.5, 0.7333333333333334, 5.666666666666667)
    """
    mean, worst, reward = selection_key_validation(res)
    return (worst, mean, reward)
