"""The force metric of the paper's Tables 4–5 as the seed tables report it: one number per axis group.

Each evaluation row (``fitrl evaluate --json``, :class:`fitrl.episodes.CellResult`) holds per
axis the mean, over its successful episodes, of the per-episode maximum of the mean-filtered wrench at
O_P (``max_force_n``, ``max_moment_nm``). :func:`force_means` averages those over the named cells and
over the axes of each group of :data:`FORCE_METRICS`: lateral |F_x|, |F_y|; axial |F_z|; moments |M_x|,
|M_y|, |M_z|.

Examples:
    >>> row = {"task": "T1", "max_force_n": [0.3, 0.5, 2.0], "max_moment_nm": [0.006, 0.009, 0.003]}
    >>> {k: round(v, 4) for k, v in force_means([row], ["T1"]).items()}
    {'lateral_n': 0.4, 'axial_n': 2.0, 'moment_nm': 0.006}
"""

from __future__ import annotations

from typing import Mapping, Sequence

#: name -> (row key, axes averaged)
FORCE_METRICS: dict[str, tuple[str, tuple[int, ...]]] = {
    "lateral_n": ("max_force_n", (0, 1)), "axial_n": ("max_force_n", (2,)), "moment_nm": ("max_moment_nm", (0, 1, 2))}


def force_means(rows: Sequence[Mapping], cells: Sequence[str]) -> dict[str, float | None]:
    """Mean over ``cells`` of each :data:`FORCE_METRICS` entry (its axes averaged) of one evaluation's rows;
    None where a cell had no successful episode (no maxima). Raises if a cell has no row."""
    by_task = {r["task"]: r for r in rows}
    missing = [c for c in cells if c not in by_task]
    if missing:
        raise ValueError(f"evaluation has no rows for cells {missing}")
    out: dict[str, float | None] = {}
    for name, (key, axes) in FORCE_METRICS.items():
        vals = [by_task[c][key][a] for c in cells for a in axes]
        out[name] = None if any(v is None for v in vals) else sum(vals) / len(vals)
    return out


#: the paper's Tables 4–5 columns: name -> (row key, axis); ``steps`` is the row's ``mean_steps``
TABLE_AXES: dict[str, tuple[str, int | None]] = {
    "F_x": ("max_force_n", 0), "F_y": ("max_force_n", 1), "F_z": ("max_force_n", 2),
    "M_x": ("max_moment_nm", 0), "M_y": ("max_moment_nm", 1), "M_z": ("max_moment_nm", 2), "steps": ("mean_steps", None)}


def table_row(rows: Sequence[Mapping], cell: str) -> dict[str, float | None]:
    """One cell's Tables 4–5 entries (:data:`TABLE_AXES`: the mean over its successful episodes of each axis's
    per-episode maximum, and the mean steps); None where the cell had no successful episode.

    Examples:
        >>> row = {"task": "T4", "max_force_n": [0.3, 0.5, 2.0], "max_moment_nm": [0.006, 0.009, 0.003],
        ...        "mean_steps": 88.0}
        >>> table_row([row], "T4")["F_z"], table_row([row], "T4")["steps"]
        (2.0, 88.0)
    """
    by_task = {r["task"]: r for r in rows}
    if cell not in by_task:
        raise ValueError(f"evaluation has no row for cell {cell!r}")
    r = by_task[cell]
    return {name: (r.get(key) if axis is None else r[key][axis]) for name, (key, axis) in TABLE_AXES.items()}
