"""The robustness report (beyond the paper): success against fit amount, hole chamfer and start offset.

The paper scores four training holes (E1–E4) and eight batch groups (G1–G8). A user who inserts a real
batch wants to know where a policy stops working. :func:`run_robustness` evaluates each method on

* a **2-D map fit × chamfer**: ``fits_mm`` (default 9 fits over [−0.05, +0.05] mm, beyond the
  trained [−0.04, +0.04]) × the hole edges of ``chamfers`` (default: no chamfer with a sharp edge, no
  chamfer with the default 30 µm edge break (paper G7's edge), 45° chamfers of 0.025, 0.05 and
  0.1 mm, the training holes' size); its row at the training chamfer is the success-vs-fit curve and
  its mean over the fits the success-vs-chamfer curve;
* a **start-offset curve**: the start error range (±0.3 mm in x, y, ±0.5° in each angle) scaled by
  ``offset_scales`` (default 0.5×–1.5×) at ``offset_fits_mm`` (default the subtask midpoints) on the
  training hole.

Every cell is an ordinary evaluation cell (:func:`fitrl.evaluation.evaluate.evaluate_method`, the same
seeded episodes for every method), so its rows are ``fitrl evaluate``'s. Task-encoded methods
(fvfc-mtrl, fvfc-strl) are refused: the cells have no subtask id; evaluate their student
(fvfc-mtrl-pd). With FVFC-CP (k̂, no learning) in the methods, ``below_base`` lists each learned
method's cells under k̂'s success (the robust recipe's "never below k̂" check, issue 32).

JSON contract (``fitrl robustness --json`` and ``robustness.json``): ``{"grid": {"fits_mm",
"chamfers": [{"label", "chamfer_mm", "edge_break_um"}], "offset_scales", "offset_fits_mm"}, "trials",
"seed", "variation", "vision", "methods": {method: {"map": [[success per fit] per chamfer], "fit",
"chamfer", "offset": [[success per scale] per offset fit], "offset_mean", "rows": [...]}},
"below_base": {method: [{"cell", "success", "base"}]}}``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from fitrl.envs.config import MAX_ABS_FIT, GeometryConfig, SimConfig
from fitrl.envs.tasks import Task
from fitrl.envs.tolerances import EVALUATION_CHAMFERS_MM  # the training draws' excluded chamfers: kept in step
from fitrl.envs.variation import VariationConfig
from fitrl.transforms.methods import method_spec

__all__ = ["ROBUST_METHODS", "ChamferLevel", "RobustnessGrid", "default_chamfers", "grid_tasks", "pipeline_runs",
           "robustness_of_runs", "run_robustness"]

#: the methods the report is built for (any non-task-encoded method is accepted)
ROBUST_METHODS = ("fvfc-mtrl-pd", "dr", "fvfc-cp")
TRAINING_CHAMFER_MM = GeometryConfig().chamfer * 1e3


@dataclass(frozen=True)
class ChamferLevel:
    """One hole edge of the map: a 45° chamfer of ``chamfer_mm`` (0: none), and without a chamfer the
    hole's edge break ``edge_break_um`` (None: the geometry's default, 30 µm)."""

    chamfer_mm: float
    edge_break_um: float | None = None

    @property
    def label(self) -> str:
        if self.chamfer_mm > 0:
            return f"chamfer {self.chamfer_mm:g} mm"
        eb = GeometryConfig().hole_edge_break * 1e6 if self.edge_break_um is None else self.edge_break_um
        return f"no chamfer, edge break {eb:g} µm" if eb > 0 else "no chamfer, sharp edge"

    def geometry(self) -> dict:
        g: dict[str, Any] = {"chamfer": round(self.chamfer_mm * 1e-3, 12)}
        if self.chamfer_mm == 0 and self.edge_break_um is not None:
            g["hole_edge_break"] = round(self.edge_break_um * 1e-6, 12)
        return g


def default_chamfers(chamfers_mm: Sequence[float] = (*EVALUATION_CHAMFERS_MM, TRAINING_CHAMFER_MM)) -> list[ChamferLevel]:
    """The map's hole edges: each chamfer size, a 0 as two levels (sharp edge, default edge break)."""
    out: list[ChamferLevel] = []
    for c in chamfers_mm:
        out += [ChamferLevel(0.0, 0.0), ChamferLevel(0.0)] if c == 0 else [ChamferLevel(float(c))]
    return out


@dataclass(frozen=True)
class RobustnessGrid:
    """The cells of the report (module doc); every value is checked by :meth:`check`."""

    fits_mm: tuple[float, ...] = tuple(float(x) for x in np.round(np.linspace(-0.05, 0.05, 9), 6))
    chamfers: tuple[ChamferLevel, ...] = field(default_factory=lambda: tuple(default_chamfers()))
    offset_scales: tuple[float, ...] = (0.5, 0.75, 1.0, 1.25, 1.5)
    offset_fits_mm: tuple[float, ...] = (-0.03, -0.01, 0.01, 0.03)

    def check(self) -> RobustnessGrid:
        lim = MAX_ABS_FIT * 1e3
        top = min(1.0, GeometryConfig().wall_thickness * 1e3)
        for name, fits in (("fits_mm", self.fits_mm), ("offset_fits_mm", self.offset_fits_mm)):
            if not fits:
                raise ValueError(f"{name}: expected at least one fit amount (mm)")
            for f in fits:
                if not -lim <= f <= lim:  # False for NaN
                    raise ValueError(f"{name}: {f!r} mm outside the contact model's validated range [-{lim:g}, {lim:g}] mm")
            if len({round(f, 3) for f in fits}) != len(fits):
                raise ValueError(f"{name}={list(fits)}: each fit amount once (to 1 µm)")
        if not self.chamfers:
            raise ValueError("chamfers: expected at least one hole edge")
        for c in self.chamfers:
            if not 0.0 <= c.chamfer_mm <= top:
                raise ValueError(f"chamfer_mm={c.chamfer_mm!r}: expected a number in [0, {top:g}] mm")
            if c.edge_break_um is not None and not 0.0 <= c.edge_break_um <= 200.0:
                raise ValueError(f"edge_break_um={c.edge_break_um!r}: expected a number in [0, 200] µm")
        if len(set(self.chamfers)) != len(self.chamfers):
            raise ValueError(f"chamfers: each hole edge once, got {[c.label for c in self.chamfers]}")
        for s in self.offset_scales:
            if not 0.0 <= s <= 5.0:  # Task: offset <= 2 mm, tilt <= 5°; 5 x the paper's 0.3 mm / 0.5° fits
                raise ValueError(f"offset_scales: {s!r} outside [0, 5] (x the paper's ±0.3 mm / ±0.5° start errors)")
        if len(set(self.offset_scales)) != len(self.offset_scales):
            raise ValueError(f"offset_scales={list(self.offset_scales)}: each scale once")
        return self


def grid_tasks(grid: RobustnessGrid) -> tuple[list[Task], list[Task]]:
    """The map's tasks (chamfer-major: one row of fits per hole edge) and the offset curve's tasks
    (offset-fit-major: one row of scales per fit)."""
    grid.check()
    cells = [Task(f"f{f:+.4f}|c{j}", float(round(f * 1e-3, 9)), None, geometry=c.geometry())
             for j, c in enumerate(grid.chamfers) for f in grid.fits_mm]
    offsets = [Task(f"f{f:+.4f}|x{s:g}", float(round(f * 1e-3, 9)), None, max_offset=0.3e-3 * s,
                    max_tilt_deg=0.5 * s) for f in grid.offset_fits_mm for s in grid.offset_scales]
    return cells, offsets


def _summary(grid: RobustnessGrid, rows: dict[str, dict], cells: list[Task], offsets: list[Task]) -> dict:
    nf, ns = len(grid.fits_mm), len(grid.offset_scales)
    succ = [rows[t.name]["success_rate"] for t in cells]
    m = [succ[j * nf:(j + 1) * nf] for j in range(len(grid.chamfers))]
    osucc = [rows[t.name]["success_rate"] for t in offsets]
    o = [osucc[i * ns:(i + 1) * ns] for i in range(len(grid.offset_fits_mm))]
    train = [j for j, c in enumerate(grid.chamfers) if abs(c.chamfer_mm - TRAINING_CHAMFER_MM) < 1e-9]
    return {"map": m, "fit": m[train[0]] if train else None,
            "chamfer": [float(np.mean(r)) for r in m], "offset": o,
            "offset_mean": [float(np.mean([o[i][k] for i in range(len(o))])) for k in range(ns)],
            "rows": [rows[t.name] for t in cells + offsets]}


EvaluateFn = Callable[..., tuple[list, list]]


def run_robustness(methods: Sequence[str], runs: dict[str, str], trials: int, seed: int,
                   variation: VariationConfig, *, grid: RobustnessGrid | None = None, vision: str = "analytic",
                   config: SimConfig | None = None, variation_name: str = "",
                   echo: Callable[[str], object] = lambda s: None, evaluate: EvaluateFn | None = None,
                   cell: str | None = None) -> dict:
    """The report's dict (module doc's JSON contract) for ``methods``; ``runs``: method → run folder of each
    learned one; ``cell`` / ``config``: the constant methods' cell, its tuned gains and episodes (a learned
    method runs in its own)."""
    from fitrl.evaluation.evaluate import evaluate_method

    evaluate = evaluate or evaluate_method
    grid = (grid or RobustnessGrid()).check()
    if trials <= 0:
        raise ValueError(f"trials={trials!r}: expected an integer >= 1")
    for m in methods:
        spec = method_spec(m)
        if spec.task_encoding:
            raise ValueError(f"method {m!r} is task-encoded: the robustness cells have no subtask id; evaluate its "
                             "student (fvfc-mtrl-pd)")
        if spec.learned and not runs.get(m):
            raise ValueError(f"method {m!r} is learned: give its run folder")
    cells, offsets = grid_tasks(grid)
    out: dict = {"grid": {"fits_mm": list(grid.fits_mm),
                          "chamfers": [{"label": c.label, "chamfer_mm": c.chamfer_mm,
                                        "edge_break_um": (GeometryConfig().hole_edge_break * 1e6
                                                          if c.edge_break_um is None else c.edge_break_um)
                                        if c.chamfer_mm == 0 else None} for c in grid.chamfers],
                          "offset_scales": list(grid.offset_scales), "offset_fits_mm": list(grid.offset_fits_mm)},
                 "trials": int(trials), "seed": int(seed), "variation": variation_name, "vision": vision,
                 "methods": {}, "below_base": {}}
    for m in methods:
        echo(f"robustness: {m} on {len(cells) + len(offsets)} cells x {trials} trials")
        learned = method_spec(m).learned
        res, _ = evaluate(m, cells + offsets, trials, seed, variation, vision=vision, run_dir=runs.get(m),
                          config=None if learned else config, cell=None if learned else cell)
        rows = {c.task: c.row() for c in res}
        out["methods"][m] = _summary(grid, rows, cells, offsets)
    base = out["methods"].get("fvfc-cp")
    if base is not None:
        names = [t.name for t in cells + offsets]
        for m, s in out["methods"].items():
            if m == "fvfc-cp" or not method_spec(m).learned:
                continue
            out["below_base"][m] = [{"cell": n, "success": r["success_rate"], "base": b["success_rate"]}
                                    for n, r, b in zip(names, s["rows"], base["rows"])
                                    if r["success_rate"] < b["success_rate"]]
    return out


def pipeline_runs(root: str | Path) -> dict[str, str]:
    """The learned runs of a ``fitrl run`` folder the report reads: its student and DR (where present)."""
    root, runs = Path(root), {}
    if (root / "mtrl" / "student" / "actor_meta.json").exists():
        runs["fvfc-mtrl-pd"] = str(root / "mtrl" / "student")
    if (root / "dr" / "actor_meta.json").exists():
        runs["dr"] = str(root / "dr")
    return runs


def robustness_of_runs(runs: dict[str, str], trials: int, seed: int, *, variation: str = "realistic",
                       vision: str = "analytic", cell: str | None = None, grid: RobustnessGrid | None = None,
                       echo: Callable[[str], object] = lambda s: None) -> dict:
    """:func:`run_robustness` for the student and DR of ``runs`` (those present) and FVFC-CP, in ``cell``
    (default: the student's, else ``realistic``); the dict gains ``"cell"``."""
    from fitrl.envs.cells import cell_sim_config, cell_variation

    for m, r in runs.items():
        if not (Path(r) / "actor_meta.json").exists():
            raise ValueError(f"{r}: no actor_meta.json (a {m} run folder: fitrl train / fitrl distill output)")
    if cell is None:
        from fitrl.episodes.policy_env import meta_cell
        from fitrl.models.saved_actor import read_meta

        cell = meta_cell(read_meta(runs["fvfc-mtrl-pd"])) if "fvfc-mtrl-pd" in runs else "realistic"
    methods = [m for m in ("fvfc-mtrl-pd", "dr") if m in runs] + ["fvfc-cp"]
    res = run_robustness(methods, runs, trials, seed, cell_variation(cell, variation), grid=grid, vision=vision,
                         config=cell_sim_config(cell), variation_name=variation, echo=echo, cell=cell)
    res["cell"] = cell
    return res
