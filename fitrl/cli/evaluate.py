"""``fitrl evaluate``: any method on subtasks, batch groups or given fit amounts; a table or, with ``--json``, JSON rows.

``--fits`` evaluates the batch a user actually has: one cell per fit amount (mm), optionally on a hole
with another chamfer (``--chamfer-mm 0``: no chamfer, paper G7) or a bulged peg (``--deform-um``, G8)::

    fitrl evaluate --method fvfc-mtrl-pd --run runs/default/student --fits -0.037,0.013 --json
    fitrl evaluate --method fvfc-cp --fits -0.02 --chamfer-mm 0 --trials 20
"""

from __future__ import annotations

import argparse
import json

from fitrl.cli.physics import NEGATIVE_VALUES, check_chamfer_mm, floats
from fitrl.common.io import json_safe
from fitrl.envs.config import MAX_ABS_FIT
from fitrl.envs.tasks import FitRange, Task, batch_groups, decompose_fit_range
from fitrl.envs.cells import CELL_NAMES, cell_sim_config, cell_variation
from fitrl.evaluation.evaluate import evaluate_method, format_rows, select_tasks
from fitrl.training.kept import check_which_arg
from fitrl.transforms.methods import LEARNED_METHODS, METHODS, method_spec


def _run(args: argparse.Namespace) -> int:
    methods = [m.strip() for m in args.method.split(",") if m.strip()]
    if not methods:
        raise ValueError(f"--method={args.method!r}: name at least one method of: {', '.join(METHODS)}")
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"--method: unknown method {m!r}; allowed: {', '.join(METHODS)}")
    if args.trials <= 0:
        raise ValueError(f"--trials must be > 0, got {args.trials}")
    learned = [m for m in methods if method_spec(m).learned]
    if args.run is not None and not learned:
        raise ValueError(f"--run {args.run} is read by learned methods only ({', '.join(LEARNED_METHODS)}); "
                         f"{', '.join(methods)} use constant gains: drop --run")
    if args.run is None and learned:
        raise ValueError(f"--method {', '.join(learned)} is learned: give its run folder with --run RUN_DIR")
    chosen = [f for f, v in (("--tasks", args.tasks), ("--groups", args.groups), ("--fits", args.fits)) if v]
    if len(chosen) > 1:
        raise ValueError(f"{' and '.join(chosen)}: give one of them")
    if (args.chamfer_mm is not None or args.deform_um is not None) and not args.fits:
        raise ValueError("--chamfer-mm / --deform-um shape the --fits cells: give --fits too")
    if args.fits:
        encoded = [m for m in methods if method_spec(m).task_encoding]
        if encoded:
            raise ValueError(f"--fits: {', '.join(encoded)} is given a subtask id (task-encoded); evaluate it on "
                             "--tasks T1..T4, or evaluate its task-agnostic student (fvfc-mtrl-pd)")
        tasks = fit_tasks(args.fits, args.chamfer_mm, args.deform_um)
        groups = None
    elif args.groups:
        all_groups = batch_groups()
        tasks = select_tasks([t.strip() for t in args.groups.split(",")], all_groups)
        groups = [t.name for t in tasks]
    else:
        names = [t.strip() for t in (args.tasks or "T1,T2,T3,T4").split(",") if t.strip()]
        if not names:
            raise ValueError(f"--tasks={args.tasks!r}: name at least one subtask (T1..T4)")
        tasks = select_tasks(names, decompose_fit_range(FitRange()))
        groups = None
    cell = args.cell or "realistic"
    if args.cell is None and learned:  # a learned method runs in the cell its run was trained in
        from fitrl.episodes.policy_env import meta_cell
        from fitrl.models.saved_actor import read_meta

        cell = meta_cell(read_meta(args.run))
    variation = cell_variation(cell, args.variation)
    config = cell_sim_config(cell)  # the constant methods' episodes (a learned actor runs in its own)
    rows: list[dict] = []
    if args.workers is not None and args.backend != "ray":  # ---- --backend / --workers (begin) ----
        raise ValueError(f"--workers {args.workers} is read by --backend ray only")
    if args.backend == "ray":
        rows = _ray_rows(args, methods, tasks, variation, groups, cell)
    else:  # ---- --backend / --workers (end) ----
        for m in methods:
            cells, _ = evaluate_method(m, tasks, args.trials, args.seed, variation, vision=args.vision,
                                       run_dir=args.run, which=args.which, groups=groups,
                                       config=None if method_spec(m).learned else config, cell=cell)
            rows += [c.row() for c in cells]
    out = json_safe({"rows": rows})
    print(json.dumps(out, indent=2) if args.json else format_rows(out["rows"]))
    return 0


def fit_tasks(fits_mm: list[float], chamfer_mm: float | None = None, deform_um: float | None = None) -> list[Task]:
    """One evaluation task per fit amount (mm), with the paper's ±0.3 mm / ±0.5° start errors.

    ``chamfer_mm`` sets the hole's 45° chamfer (0: none, paper G7; default 0.1 mm); ``deform_um`` bulges
    the peg by that many µm (paper G8). Out-of-range values raise a ``ValueError`` naming them.

    Examples:
        >>> [t.name for t in fit_tasks([-0.037, 0.013])]
        ['f-0.037', 'f+0.013']
    """
    limit = MAX_ABS_FIT * 1e3
    for f in fits_mm:
        if not -limit <= f <= limit:  # False for NaN
            raise ValueError(f"--fits: {f!r} mm outside the contact model's validated range [-{limit:g}, {limit:g}] mm")
    geometry: dict = {}
    if check_chamfer_mm(chamfer_mm) is not None:
        geometry["chamfer"] = float(chamfer_mm) * 1e-3
    if deform_um is not None:
        if not 0.0 < deform_um <= 100.0:
            raise ValueError(f"--deform-um={deform_um!r}: expected a bulge in (0, 100] µm")
        geometry |= {"deform": "bulge", "deform_size": float(deform_um) * 1e-6}
    names = [f"f{f:+.3f}" for f in fits_mm]
    if len(set(names)) != len(names):
        raise ValueError(f"--fits {fits_mm}: each fit amount once (to 1 µm)")
    return [Task(n, float(f) * 1e-3, None, geometry=dict(geometry)) for n, f in zip(names, fits_mm)]


def _ray_rows(args: argparse.Namespace, methods, tasks, variation, groups, cell: str) -> list[dict]:
    """``--backend ray``: one cell per method on Ray workers; ``$RAY_ADDRESS`` joins that cluster, else a
    local one of ``--workers`` CPUs (fitrl.evaluation.ray_eval: the rows local evaluation gives)."""
    import os

    from fitrl.evaluation.ray_eval import EvalCell, evaluate_cells

    cells = [EvalCell(m, tuple(tasks), args.trials, args.seed, variation, vision=args.vision, run_dir=args.run,
                      which=args.which, groups=None if groups is None else tuple(groups), cell=cell) for m in methods]
    results = evaluate_cells(cells, backend="ray", workers=args.workers, address=os.environ.get("RAY_ADDRESS") or None)
    return [c.row() for cells_of_method, _ in results for c in cells_of_method]


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="evaluate methods on subtasks (success, reward, max forces, steps)")
    p.add_argument("--method", default="fvfc-cp,fbcc", help=f"comma-separated, of: {', '.join(METHODS)}")
    p.add_argument("--tasks", default=None, help="subtasks E1-E4 (named T1..T4; default all four)")
    p.add_argument("--groups", default=None, help="batch groups instead of subtasks, e.g. G1,G2,...,G8")
    p._negative_number_matcher = NEGATIVE_VALUES  # --fits -0.037,0.013 is a value, not an option
    p.add_argument("--fits", type=floats, default=None,
                   help="fit amounts f = d_hole - d_peg in mm instead of subtasks, e.g. -0.037,0.013 (one cell each)")
    p.add_argument("--chamfer-mm", type=float, default=None, help="with --fits: the hole's chamfer in mm (0: none, G7)")
    p.add_argument("--deform-um", type=float, default=None, help="with --fits: a peg bulge of this size in µm (G8)")
    p.add_argument("--run", default=None, help="run folder of a learned method (fitrl train / distill output)")
    p.add_argument("--which", default="best", type=check_which_arg,
                   help="actor of a learned method: best | final | step:N (a run trained with eval.keep_actors=true) | "
                        "kept:MODE (the step eval.select=MODE would have kept, fitrl.training.kept)")
    p.add_argument("--trials", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variation", default="realistic", help="none | realistic | one factor name")
    p.add_argument("--cell", default=None, choices=list(CELL_NAMES),
                   help="the simulated cell (fitrl.envs.cells); default: realistic, a learned run's own cell")
    p.add_argument("--vision", default="analytic", choices=["analytic", "rendered", "ground_truth"])
    p.add_argument("--json", action="store_true")
    p.add_argument("--backend", default="local", choices=["local", "ray"],
                   help="ray: one cell per method on Ray workers ($RAY_ADDRESS joins a cluster; pip install 'fitrl[ray]')")
    p.add_argument("--workers", type=int, default=None, help="--backend ray: cells at once (default: one per method)")
    p.set_defaults(func=_run)

