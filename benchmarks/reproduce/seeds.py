"""Train K seeds of a config and evaluate each on fresh episodes: how reliable is the learning?

For every seed ``k`` it runs ``fitrl train --config CONFIG seed=k`` (resumed if a checkpoint is there,
skipped if finished), optionally distils the teacher into a buffer-only student (``--distill``, the
paper's stage III: no DAgger), then evaluates the chosen checkpoint on ``--trials`` fresh episodes
per subtask with an evaluation seed no training run used. Seeds run in parallel processes
(``--jobs``, one torch and one MuJoCo thread each, :mod:`fitrl.common.jobs`), here or, with
``--backend ray``, as one Ray task (1 CPU) each on a cluster (``--ray-address``; the runs folder
must be on a path every node sees; :mod:`fitrl.common.ray_jobs`).

Writes ``benchmarks/results/seeds_<config>.json``: per seed the success rate per subtask (teacher and,
with ``--distill``, student), then per subtask the mean and the min over seeds, and how many seeds
meet ``--target``; with the command, commit, date and cores; ``jobs``: each job this call ran, its wall-clock, CPU
seconds, peak RSS and (Ray) node.

``--sweep-points P`` also evaluates the student on P fit amounts evenly spread over the trained range
[−0.04, +0.04] mm (``--trials`` episodes each). ``--dr`` trains domain randomisation per seed with the
settings ``fitrl run`` gives it (``configs/run/default.yaml``: ``baselines.dr``, MTRL's env-step
budget) and evaluates it on the same cells, with PD − DR margins per seed and their spread.

``--mdrl`` trains MDRL per seed as ``fitrl run`` does (``baselines.mdrl``: one policy on T1, one on T4,
in ``mdrl-seedK/mdrl-T1``, ``mdrl-seedK/mdrl-T4``) and evaluates it as the pipeline does
(:func:`fitrl.evaluation.suite.evaluate_part`: the T1 policy on T1–T2 and the interference groups, the T4
policy on T3–T4 and the clearance groups), on the same cells and evaluation seed (Table 3's MDRL row).

``--baselines`` also evaluates the constant baselines FVFC-CP and FBCC (no training: once, on the
same cells). ``forces`` (always written) compares the methods' force maxima per seed (paper Tables
4–5): per method the mean over the T1–T4 cells of the per-episode maxima (successful episodes,
the evaluation's filtered metric) of |F_x|, |F_y| (``lateral_n``), |F_z| (``axial_n``) and |M_x|,
|M_y|, |M_z| (``moment_nm``); which seeds have the student (FVFC-MTRL-PD) lowest of all methods
there; and PD − DR per seed with its spread. ``forces.tables_4_5`` has the paper's Tables 4–5 per cell (T2, T4):
per method and seed each axis's maximum (F_x … M_z, the same metric) and the mean steps, their mean over seeds,
and per cell the seeds on which the student is the lowest of all methods in each column the compliance targets
name (:data:`COMPLIANCE_COLUMNS`: F_x, F_y, F_z on T4; F_x, F_y and the moments on T2).

``--dagger-rounds N`` distils with N DAgger rounds after the buffer-only fit (the student acts on every subtask,
``--dagger-episodes`` episodes each, its teacher labels the states it visits: the paper's "additional data collection
using the distillation policy", §3.4) into ``seedK/student-daggerN`` and its own evaluation files
(``eval-student-daggerN-K.json``), so it sits beside the buffer-only student of an earlier call on the same trainings.

``--which final`` evaluates (and, with ``--distill``, distils from) the last actor instead of the best
training evaluation's, into files of its own (``eval-final-K.json``, ``seedK/student-buffer-final``), so
both choices sit side by side in one runs folder. ``--which kept:MODE`` does the same with the step
``eval.select=MODE`` would have kept in each seed's run (:mod:`fitrl.training.kept`; the run's ``best`` or
``final`` actor where it is that step's, else ``actors/step_N.pt``, so train with ``eval.keep_actors=true``):
one training compared under several selection keys. Each evaluation JSON names the weights it read
(``weights``), and so does ``seeds.<k>.weights``.

An evaluation whose JSON is already there with the same trials, evaluation seed, checkpoint and cells
is reused, so adding seeds re-evaluates only the new ones.

    python -m benchmarks.reproduce.seeds --config default --seeds 5 --jobs 2          # ~1 h per 2 seeds on 2 cores
    python -m benchmarks.reproduce.seeds --config default --seeds 3 --distill --groups   # + the student on G1-G8
    python -m benchmarks.reproduce.seeds --config default --seeds 5 --distill --groups --sweep-points 9 --dr
    python -m benchmarks.reproduce.seeds --config default --seeds 3 --distill --groups --mdrl --baselines
    python -m benchmarks.reproduce.seeds --config quick --seeds 2 --trials 10 --result -   # a plumbing check
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
from pathlib import Path

from fitrl.common.jobs import Job, run_jobs
from fitrl.common.ray_jobs import check_backend, check_ray_address, import_ray, open_launcher
from fitrl.common.provenance import write_and_print
from fitrl.common.validate import check_int, check_number
from fitrl.evaluation.force_metrics import FORCE_METRICS, TABLE_AXES, force_means, table_row
from benchmarks import ROOT

MODULE = "benchmarks.reproduce.seeds"  # this script; its eval jobs rerun it as python -m MODULE

EVAL_SEED = 777  # never a training seed here: training uses seed k and its derived streams


SWEEP_RANGE_MM = (-0.04, 0.04)  # the trained fit range (FitRange): the sweep points lie inside it


def seeds_which(which: str) -> str:
    """``--which``: ``best``, ``final`` or ``kept:MODE`` (one step per seed, so not ``step:N``); an argparse
    ``type``."""
    from fitrl.training.kept import check_which_arg

    if check_which_arg(which).startswith("step:"):
        raise argparse.ArgumentTypeError(f"which={which!r}: each seed keeps its own steps; give best, final or "
                                         "kept:MODE")
    return which


def eval_params(trials: int, seed: int, which: str, groups: bool, sweep_points: int) -> dict:
    """What an evaluation JSON must record to be reused for these settings."""
    return {"trials": int(trials), "eval_seed": int(seed), "which": which, "groups": bool(groups),
            "sweep_points": int(sweep_points)}


def reusable(out: Path, params: dict, run_dir: Path) -> bool:
    """True if ``out`` holds an evaluation of ``run_dir``'s current actor with ``params``."""
    from fitrl.common.io import read_json_object

    if not out.exists() or not (run_dir / "actor_meta.json").exists():
        return False
    try:
        res = read_json_object(out, "it is evaluated again")
    except ValueError:
        return False  # damaged: evaluate again (the file is rewritten atomically)
    if out.stat().st_mtime < (run_dir / "actor_meta.json").stat().st_mtime:
        return False  # the actor changed after this evaluation
    before_cells = {"groups": False, "sweep_points": 0}  # what a JSON written before these keys evaluated
    return all(res.get(k, before_cells.get(k)) == v for k, v in params.items())


def evaluate_one(run_dir: Path, method: str, trials: int, seed: int, which: str, out: Path,
                 groups: bool = False, sweep_points: int = 0) -> dict:
    """Evaluate one run folder's actor on its evaluation tasks (with ``groups``, also on G1–G8 of
    Table 6: ``groups_success``; with ``sweep_points``, on that many fit amounts over the trained range:
    ``sweep_success``); write ``out`` (JSON) and return it. A constant ``method`` (``--baselines``) runs on the
    folder's cells in the folder's cell and episode geometry (its ``actor_meta.json``), as the actor does."""
    from fitrl.common.io import write_json_atomic
    from fitrl.envs.cells import cell_variation
    from fitrl.envs.tasks import fit_sweep
    from fitrl.evaluation.evaluate import evaluate_method
    from fitrl.episodes import policy_tasks
    from fitrl.episodes.policy_env import meta_cell, sim_config_from_meta
    from fitrl.models.saved_actor import read_meta
    from fitrl.training.kept import resolve_which

    meta = read_meta(run_dir)
    weights = resolve_which(run_dir, which)  # kept:MODE: that key's step (best, final or step:N); else which
    tasks = policy_tasks(meta, "train" if meta.get("task_encoding") else "eval")
    variation, config = cell_variation(meta_cell(meta)), sim_config_from_meta(meta)
    evaluate = functools.partial(evaluate_method, run_dir=str(run_dir), which=weights, config=config)
    cells, _ = evaluate(method, tasks, trials, seed, variation)
    res = {"run": str(run_dir), "method": method, **eval_params(trials, seed, which, groups, sweep_points),
           "weights": weights,
           "success": {c.task: c.success_rate for c in cells}, "rows": [c.row() for c in cells]}
    if groups:
        from fitrl.envs.tasks import batch_groups

        gs = batch_groups()
        gcells, _ = evaluate(method, gs, trials, seed, variation, groups=[g.name for g in gs])
        res["groups_success"] = {c.task: c.success_rate for c in gcells}
        res["rows"] += [c.row() for c in gcells]
    if sweep_points:
        lo, hi = SWEEP_RANGE_MM
        scells, _ = evaluate(method, fit_sweep(lo * 1e-3, hi * 1e-3, sweep_points), trials, seed, variation)
        res["sweep_success"] = {c.task: c.success_rate for c in scells}
        res["rows"] += [c.row() for c in scells]
    write_json_atomic(out, res)
    return res


def margins(pd: dict[int, dict[str, float]], dr: dict[int, dict[str, float]]) -> dict:
    """PD − DR per seed (mean over the cells, and the smallest cell difference) and the spread over
    seeds of the mean margin (mean, min, max)."""
    per = {}
    for k in sorted(pd):
        diff = [pd[k][c] - dr[k][c] for c in sorted(pd[k])]
        per[str(k)] = {"mean": sum(diff) / len(diff), "min": min(diff)}
    means = [v["mean"] for v in per.values()]
    return {"per_seed": per, "mean": sum(means) / len(means), "min": min(means), "max": max(means),
            "seeds_pd_better": sorted(int(k) for k, v in per.items() if v["mean"] > 0)}


def summarise(per_seed: dict[int, dict[str, float]], target: float) -> dict:
    """Mean and min per subtask over seeds, and the seeds that meet ``target`` on every subtask."""
    tasks = sorted({t for s in per_seed.values() for t in s})
    mean = {t: sum(s[t] for s in per_seed.values()) / len(per_seed) for t in tasks}
    low = {t: min(s[t] for s in per_seed.values()) for t in tasks}
    meeting = sorted(k for k, s in per_seed.items() if all(s[t] >= target for t in tasks))
    return {"mean": mean, "min": low, "seeds_meeting_target": meeting,
            "n_meeting_target": len(meeting), "n_seeds": len(per_seed)}


CONSTANT_BASELINES = ("fvfc-cp", "fbcc")  # no training: evaluated once per call with --baselines


def force_comparison(per_seed: dict[int, dict[str, dict[str, float | None]]], pd: str = "fvfc-mtrl-pd",
                     dr: str = "dr") -> dict:
    """Which seeds have ``pd`` lowest of all methods on each force metric, and PD − DR per seed with
    its spread (``pd_minus_dr``, when DR was evaluated)."""
    lowest, diff = {}, {}
    for name in FORCE_METRICS:
        lowest[name] = sorted(k for k, ms in per_seed.items() if ms[pd][name] is not None and all(
            v[name] is None or ms[pd][name] <= v[name] for m, v in ms.items() if m != pd))
        if all(dr in ms and ms[dr][name] is not None and ms[pd][name] is not None for ms in per_seed.values()):
            d = {str(k): ms[pd][name] - ms[dr][name] for k, ms in sorted(per_seed.items())}
            diff[name] = {"per_seed": d, "mean": sum(d.values()) / len(d), "min": min(d.values()),
                          "max": max(d.values())}
    return {"seeds_pd_lowest": lowest, "pd_minus_dr": diff or None}


#: the issue's compliance targets (paper Tables 4–5): the student lowest of all methods on these columns per cell
COMPLIANCE_COLUMNS = {"T4": ("F_x", "F_y", "F_z"), "T2": ("F_x", "F_y", "M_x", "M_y", "M_z")}


def table_comparison(tables: dict[int, dict[str, dict[str, dict[str, float | None]]]], pd: str = "fvfc-mtrl-pd"
                     ) -> dict:
    """Tables 4–5 per cell over seeds: ``tables[seed][method][cell][column]`` → the mean over seeds per method,
    cell and column (None where a seed has no value), and per cell and :data:`COMPLIANCE_COLUMNS` column the
    seeds on which ``pd`` is the lowest of all methods (``pd_lowest``)."""
    seeds = sorted(tables)
    methods = sorted({m for t in tables.values() for m in t})
    cells = sorted({c for t in tables.values() for m in t.values() for c in m})

    def mean_of(m: str, c: str, col: str) -> float | None:
        vals = [tables[k][m][c][col] for k in seeds if m in tables[k]]
        return None if not vals or None in vals else sum(vals) / len(vals)

    def pd_lowest_on(k: int, c: str, col: str) -> bool:
        own = tables[k][pd][c][col] if pd in tables[k] else None
        return own is not None and all(v[c][col] is None or own <= v[c][col] for m, v in tables[k].items() if m != pd)

    mean = {m: {c: {col: mean_of(m, c, col) for col in TABLE_AXES} for c in cells} for m in methods}
    if not any(pd in t for t in tables.values()):
        return {"mean": mean, "pd_lowest": None}
    lowest = {c: {col: [k for k in seeds if pd_lowest_on(k, c, col)] for col in columns}
              for c, columns in COMPLIANCE_COLUMNS.items() if c in cells}
    return {"mean": mean, "pd_lowest": lowest}


def _py(*args: str) -> tuple[str, ...]:
    return (sys.executable, *args)


def dr_training(config: str, overrides: list[str], seed: int) -> list[str]:
    """``fitrl train`` overrides of seed ``seed``'s DR run: exactly what ``fitrl run`` gives DR
    (``baselines.dr`` of ``configs/run/default.yaml``, MTRL's env-step budget; fixed subtask fits)."""
    from fitrl.pipeline.config import load_run_config, training_runs

    cfg = load_run_config("default", [f"seed={seed}", f"train.config={config}", f"train.overrides={list(overrides)!r}",
                                      "baselines.dr.enabled=true"])
    return training_runs(cfg)["dr"]


def mdrl_training(config: str, overrides: list[str], seed: int) -> dict[str, list[str]]:
    """``fitrl train`` overrides of seed ``seed``'s MDRL runs, by folder (``mdrl-T1``, ``mdrl-T4``): exactly
    what ``fitrl run`` gives MDRL (``baselines.mdrl`` of ``configs/run/default.yaml``)."""
    from fitrl.pipeline.config import load_run_config, training_runs

    cfg = load_run_config("default", [f"seed={seed}", f"train.config={config}", f"train.overrides={list(overrides)!r}",
                                      "baselines.mdrl.enabled=true"])
    return {name: o for name, o in training_runs(cfg).items() if name.startswith("mdrl-")}


def evaluate_mdrl(root: Path, trials: int, seed: int, out: Path, groups: bool = False) -> dict:
    """Evaluate the MDRL runs under ``root`` (``mdrl-T1``, ``mdrl-T4``) as ``fitrl run`` does
    (:func:`fitrl.evaluation.suite.evaluate_part`, the paper's pairing); write ``out`` like
    :func:`evaluate_one` (``success`` per subtask, ``groups_success``, ``rows``) and return it."""
    from fitrl.common.io import write_json_atomic
    from fitrl.evaluation.suite import evaluate_part
    from fitrl.pipeline.config import load_run_config

    ecfg = load_run_config("default", [f"evaluate.trials={trials}", f"evaluate.seed={seed}",
                                       f"evaluate.groups={str(bool(groups)).lower()}",
                                       "evaluate.sweep_points=0"]).evaluate
    part = evaluate_part(root, ecfg, "mdrl", echo=lambda m: print(m, file=sys.stderr))
    if not part["subtasks"]:
        raise ValueError(f"{root}: no MDRL run folder with an actor (mdrl-T1, mdrl-T4)")
    res = {"run": str(root), "method": "mdrl", **eval_params(trials, seed, "best", groups, 0),
           "success": {r["task"]: r["success_rate"] for r in part["subtasks"]},
           "rows": part["subtasks"] + part["groups"]}
    if groups:
        res["groups_success"] = {r["group"]: r["success_rate"] for r in part["groups"]}
    write_json_atomic(out, res)
    return res


def training_record(run: Path) -> dict:
    """What a finished training run says about itself: env steps, wall seconds, the step and training
    score of its best actor (``actor_meta.json``) and the key it was kept by (``best_key``,
    :func:`fitrl.training.trainer.selection_key`), and every training evaluation's success per task and, with
    ``eval.validation``, per validation cell (``logs/eval.jsonl``: the swings between checkpoints), and the step
    each select mode would have kept from those evaluations (``kept_by``, :func:`fitrl.training.trainer.kept_step`;
    the validation modes only with validation cells)."""
    from fitrl.models.saved_actor import read_meta
    from fitrl.training.kept import kept_steps, read_evals

    summary = json.loads((run / "summary.json").read_text())
    best = read_meta(run)["weights"]["best"]
    evals = read_evals(run)

    def record(e: dict) -> dict:
        out = {"step": e["step"], "updates": e["updates"], "success": {t: v["success"] for t, v in e["tasks"].items()}}
        if e.get("validation"):
            out["validation"] = {v: r["success"] for v, r in e["validation"].items()}
        return out

    return {"steps": summary.get("steps"), "train_seconds": summary.get("wall_s"),
            "best_step": best.get("step"), "best_mean_success": best.get("mean_success"),
            "best_key": (summary.get("best") or {}).get("key"), "train_evals": [record(e) for e in evals],
            "kept_by": kept_steps(run, evals)}


def _train_job(name: str, run: Path, config: str, overrides: list[str], log: Path) -> Job | None:
    """Train (or resume) ``run``; None if it finished in an earlier call."""
    if (run / "summary.json").exists() and (run / "actor.pt").exists():
        return None
    if (run / "checkpoints" / "last.pt").exists():
        return Job(name, _py("-m", "fitrl", "train", "--resume", str(run)), log=log)
    return Job(name, _py("-m", "fitrl", "train", "--config", config, "--run-dir", str(run), *overrides), log=log)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="default", help="training config (configs/NAME.yaml or a path)")
    p.add_argument("--seeds", type=int, default=5, help="K: seeds 0..K-1 (or --seed-list)")
    p.add_argument("--seed-list", default=None, help="comma-separated seeds instead of 0..K-1")
    p.add_argument("--trials", type=int, default=100, help="fresh episodes per subtask")
    p.add_argument("--eval-seed", type=int, default=EVAL_SEED)
    p.add_argument("--which", default="best", type=seeds_which,
                   help="best | final | kept:MODE (the step eval.select=MODE keeps, read from each run's evaluations)")
    p.add_argument("--distill", action="store_true", help="also distil a buffer-only student and evaluate it")
    p.add_argument("--dagger-rounds", type=int, default=0,
                   help="with --distill: DAgger rounds after the buffer-only fit (0: the paper's buffer-only student)")
    p.add_argument("--dagger-episodes", type=int, default=25, help="student episodes per subtask per DAgger round")
    p.add_argument("--groups", action="store_true", help="with --distill: evaluate the student on G1-G8 too")
    p.add_argument("--sweep-points", type=int, default=0,
                   help="with --distill: evaluate the student on this many fits over [-0.04, +0.04] mm (0: none)")
    p.add_argument("--dr", action="store_true",
                   help="with --distill: also train domain randomisation per seed (fitrl run's DR settings) and "
                        "evaluate it on the student's cells")
    p.add_argument("--mdrl", action="store_true",
                   help="with --distill: also train MDRL per seed (fitrl run's MDRL runs, T1 and T4) and evaluate "
                        "it as fitrl run does, on the student's cells")
    p.add_argument("--baselines", action="store_true",
                   help="with --distill: also evaluate the constant baselines FVFC-CP and FBCC on the same cells")
    p.add_argument("--target", type=float, default=0.95, help="success rate per subtask counted as met")
    p.add_argument("--jobs", type=int, default=2, help="seeds trained at once")
    p.add_argument("--backend", default="local",
                   help="local: the jobs as processes here; ray: one Ray task (1 CPU) per job (docs/ray.md)")
    p.add_argument("--ray-address", default=None,
                   help="with --backend ray: none given starts a local cluster; auto: $RAY_ADDRESS; or the head's "
                        "host:port (the runs folder must be on a path every node sees)")
    p.add_argument("--runs-dir", default=str(ROOT / "runs" / "seeds"))
    p.add_argument("--result", default=None, help="output JSON (default benchmarks/results/seeds_<config>.json; -: print only)")
    p.add_argument("--eval-one", nargs=5, metavar=("RUN", "METHOD", "TRIALS", "SEED", "OUT"), help=argparse.SUPPRESS)
    p.add_argument("--eval-mdrl", nargs=4, metavar=("ROOT", "TRIALS", "SEED", "OUT"), help=argparse.SUPPRESS)
    p.add_argument("--eval-groups", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--eval-sweep", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("overrides", nargs="*", metavar="key=value", help="training config overrides for every seed")
    args = p.parse_args(argv)
    if args.eval_one:  # a job of this script: one evaluation in its own process
        run, method, trials, seed, out = args.eval_one
        evaluate_one(Path(run), method, int(trials), int(seed), args.which, Path(out), groups=args.eval_groups,
                     sweep_points=args.eval_sweep)
        return 0
    if args.eval_mdrl:  # a job of this script: MDRL's evaluation in its own process
        root, trials, seed, out = args.eval_mdrl
        evaluate_mdrl(Path(root), int(trials), int(seed), Path(out), groups=args.eval_groups)
        return 0
    try:
        if args.seed_list:
            seeds = [int(s) for s in args.seed_list.split(",") if s.strip()]
            if not seeds:
                raise ValueError(f"--seed-list={args.seed_list!r}: expected comma-separated seeds")
            for s in seeds:
                check_int("--seed-list entry", s, lo=0)
        else:
            seeds = list(range(check_int("--seeds", args.seeds, lo=1)))
        check_int("--trials", args.trials, lo=1)
        check_int("--jobs", args.jobs, lo=1)
        check_backend("--backend", args.backend)
        check_ray_address("--ray-address", args.ray_address)
        if args.backend == "ray":
            import_ray("--backend='ray'")
        check_number("--target", args.target, lo=0.0, hi=1.0)
        if args.groups and not args.distill:
            raise ValueError("--groups evaluates the student on G1-G8: give --distill too")
        if args.sweep_points:
            check_int("--sweep-points", args.sweep_points, lo=2)
            if not args.distill:
                raise ValueError("--sweep-points evaluates the student on the fit sweep: give --distill too")
        if args.baselines and not args.distill:
            raise ValueError("--baselines compares the constant baselines with the student: give --distill too")
        if args.dr and not args.distill:
            raise ValueError("--dr compares domain randomisation with the student: give --distill too")
        if args.dagger_rounds < 0 or args.dagger_episodes < 1:
            raise ValueError(f"--dagger-rounds {args.dagger_rounds} / --dagger-episodes {args.dagger_episodes}: "
                             "give rounds >= 0 and episodes >= 1")
        if args.dagger_rounds and not args.distill:
            raise ValueError(f"--dagger-rounds {args.dagger_rounds} refines the distilled student: give --distill too")
        if args.mdrl and not args.distill:
            raise ValueError("--mdrl compares MDRL with the student: give --distill too")
        if args.mdrl and args.which != "best":
            raise ValueError(f"--mdrl with --which={args.which!r}: MDRL is evaluated as fitrl run does, on its best "
                             "actors (--which best)")
        from fitrl.training.config import load_config, validate_config

        validate_config(load_config(args.config, list(args.overrides)))  # a typo fails before any work
        dr_overrides = {k: dr_training(args.config, list(args.overrides), k) for k in seeds} if args.dr else {}
        mdrl_overrides = {k: mdrl_training(args.config, list(args.overrides), k) for k in seeds} if args.mdrl else {}
    except (ValueError, ImportError) as e:
        print(f"seeds.py: error: {e}", file=sys.stderr)
        return 2
    name = Path(args.config).stem
    root = Path(args.runs_dir) / name
    tag = "" if args.which == "best" else f"-{args.which.replace(':', '-')}"  # final, kept:MODE: files beside best's
    stag = f"-dagger{args.dagger_rounds}" if args.dagger_rounds else ""  # a DAgger student: its own folder and files
    student_dir = f"student{stag or '-buffer'}{tag}"
    jobs: list[Job] = []

    def add_eval(name: str, run: Path, method: str, which: str, out: Path, deps: tuple[str, ...],
                 groups: bool = False, sweep: int = 0) -> None:
        params = eval_params(args.trials, args.eval_seed, which, groups, sweep)
        if not deps and reusable(out, params, run):
            return  # evaluated in an earlier call with the same settings
        jobs.append(Job(name, _py("-m", MODULE, "--which", which, *(["--eval-groups"] if groups else []),
                                  "--eval-sweep", str(sweep), "--eval-one", str(run), method, str(args.trials),
                                  str(args.eval_seed), str(out)), deps=deps, log=root / f"{name}.log"))

    for k in seeds:
        run = root / f"seed{k}"
        train = _train_job(f"train-{k}", run, args.config, [*args.overrides, f"seed={k}"], root / f"train-{k}.log")
        jobs += [train] if train else []
        deps = (train.name,) if train else ()
        add_eval(f"eval{tag}-{k}", run, "fvfc-mtrl", args.which, root / f"eval{tag}-{k}.json", deps)
        if args.distill and (run / student_dir / "actor_meta.json").exists() and not deps:
            deps_student: tuple[str, ...] = ()  # distilled in an earlier call
        elif args.distill:
            deps_student = (f"distill{stag}{tag}-{k}",)
            jobs.append(Job(f"distill{stag}{tag}-{k}", _py("-m", "fitrl", "distill", str(run), "--out",
                                                           str((run / student_dir).resolve()), "--teacher", args.which,
                                                           "--dagger-rounds", str(args.dagger_rounds),
                                                           "--dagger-episodes", str(args.dagger_episodes),
                                                           "--seed", str(k), "--json"),
                            deps=deps, log=root / f"distill{stag}{tag}-{k}.log"))
        if args.distill:
            add_eval(f"eval-student{stag}{tag}-{k}", run / student_dir, "fvfc-mtrl-pd", "best",
                     root / f"eval-student{stag}{tag}-{k}.json", deps_student, args.groups, args.sweep_points)
        if args.dr:
            dr_run = root / f"dr-seed{k}"
            dr = _train_job(f"train-dr-{k}", dr_run, args.config, dr_overrides[k], root / f"train-dr-{k}.log")
            jobs += [dr] if dr else []
            add_eval(f"eval-dr{tag}-{k}", dr_run, "dr", args.which, root / f"eval-dr{tag}-{k}.json",
                     (dr.name,) if dr else (), args.groups, args.sweep_points)
        if args.mdrl:
            mdrl_root = root / f"mdrl-seed{k}"
            mdrl_jobs = [_train_job(f"train-{name}-{k}", mdrl_root / name, args.config, o, root / f"train-{name}-{k}.log")
                         for name, o in mdrl_overrides[k].items()]
            jobs += [j for j in mdrl_jobs if j]
            out, params = root / f"eval-mdrl-{k}.json", eval_params(args.trials, args.eval_seed, "best", args.groups, 0)
            mdrl_deps = tuple(j.name for j in mdrl_jobs if j)
            if mdrl_deps or not all(reusable(out, params, mdrl_root / name) for name in mdrl_overrides[k]):
                jobs.append(Job(f"eval-mdrl-{k}", _py("-m", MODULE, *(["--eval-groups"] if args.groups else []),
                                                      "--eval-mdrl", str(mdrl_root), str(args.trials),
                                                      str(args.eval_seed), str(out)),
                                deps=mdrl_deps, log=root / f"eval-mdrl-{k}.log"))
    if args.baselines:  # constant gains: one evaluation each, on the first seed's student cells
        first = root / f"seed{seeds[0]}" / student_dir
        distill_first = f"distill{stag}{tag}-{seeds[0]}"
        dep = (distill_first,) if any(j.name == distill_first for j in jobs) else ()
        for m in CONSTANT_BASELINES:
            add_eval(f"eval-{m}", first, m, "best", root / f"eval-{m}.json", dep, args.groups)
    # the trainings first (the longest jobs, each at the head of its seed's chain): a later seed's training no
    # longer waits behind the earlier seeds' evaluations and distillations
    jobs.sort(key=lambda j: not j.name.startswith("train-"))
    root.mkdir(parents=True, exist_ok=True)
    with open_launcher(args.backend, args.ray_address, backend_name="--backend",
                       address_name="--ray-address") as launcher:  # None: local subprocesses
        ran = run_jobs(jobs, max_parallel=args.jobs, echo=lambda m: print(m, file=sys.stderr), launcher=launcher,
                       parallel_name="--jobs")
    read = lambda f: json.loads((root / f).read_text())  # noqa: E731
    teacher = {k: read(f"eval{tag}-{k}.json")["success"] for k in seeds}
    result = {"config": args.config, "overrides": list(args.overrides), "trials_per_task": args.trials,
              "eval_seed": args.eval_seed, "which": args.which, "dagger_rounds": args.dagger_rounds,
              "target": args.target,
              "seeds": {str(k): {"teacher": teacher[k]} for k in seeds}, "teacher": summarise(teacher, args.target)}
    for k in seeds:
        result["seeds"][str(k)].update(training_record(root / f"seed{k}"))
        result["seeds"][str(k)]["weights"] = read(f"eval{tag}-{k}.json").get("weights", args.which)  # what was read

    def add_part(part: str, per_seed: dict[int, dict[str, float]]) -> None:
        """Each seed's cells under ``seeds.<k>.<part>`` and their summary under ``<part>``."""
        for k in seeds:
            result["seeds"][str(k)][part] = per_seed[k]
        result[part] = summarise(per_seed, args.target)

    if args.distill:
        st = {k: read(f"eval-student{stag}{tag}-{k}.json") for k in seeds}
        for k in seeds:  # why the student's episodes failed, per cell (force_limit, timeout, ...)
            result["seeds"][str(k)]["student_failures"] = {r["task"]: r["failures"] for r in st[k]["rows"]
                                                           if "failures" in r}
        add_part("student", {k: st[k]["success"] for k in seeds})
        if args.groups:
            add_part("student_groups", {k: st[k]["groups_success"] for k in seeds})
        if args.sweep_points:
            add_part("student_sweep", {k: st[k]["sweep_success"] for k in seeds})
    if args.dr:
        dr = {k: read(f"eval-dr{tag}-{k}.json") for k in seeds}
        result["dr_training"] = {str(k): dr_overrides[k] for k in seeds}  # fitrl train overrides per seed
        for part, key in (("dr", "success"), ("dr_groups", "groups_success"), ("dr_sweep", "sweep_success")):
            if all(key in dr[k] for k in seeds):
                add_part(part, {k: dr[k][key] for k in seeds})
        result["pd_minus_dr"] = {
            name: margins({k: st[k][key] for k in seeds}, {k: dr[k][key] for k in seeds})
            for name, key, on in (("groups", "groups_success", args.groups),
                                  ("sweep", "sweep_success", args.sweep_points)) if on}
    if args.mdrl:
        mdrl = {k: read(f"eval-mdrl-{k}.json") for k in seeds}
        result["mdrl_training"] = {str(k): mdrl_overrides[k] for k in seeds}  # fitrl train overrides per run
        add_part("mdrl", {k: mdrl[k]["success"] for k in seeds})
        if args.groups:
            add_part("mdrl_groups", {k: mdrl[k]["groups_success"] for k in seeds})
        for k in seeds:
            result["seeds"][str(k)]["mdrl_runs"] = {name: training_record(root / f"mdrl-seed{k}" / name)
                                                    for name in mdrl_overrides[k]}
    # force maxima per method and seed over T1-T4 (paper Tables 4-5)
    cells = sorted(teacher[seeds[0]])
    evals = {k: {"fvfc-mtrl": read(f"eval{tag}-{k}.json")} for k in seeds}
    for k in seeds:
        if args.distill:
            evals[k]["fvfc-mtrl-pd"] = st[k]
        if args.dr:
            evals[k]["dr"] = dr[k]
        if args.mdrl:
            evals[k]["mdrl"] = mdrl[k]
    const = {m: read(f"eval-{m}.json") for m in CONSTANT_BASELINES} if args.baselines else {}
    if args.baselines:
        result["baselines"] = {m: const[m]["success"] for m in CONSTANT_BASELINES}
        if args.groups:
            result["baselines_groups"] = {m: const[m]["groups_success"] for m in CONSTANT_BASELINES}
    forces = {k: {m: force_means(e["rows"], cells) for m, e in {**evals[k], **const}.items()} for k in seeds}
    result["forces"] = {"cells": cells, "metric": "mean over the cells of the per-episode maxima (successful "
                        "episodes, filtered F/T); lateral_n: |F_x|, |F_y|; axial_n: |F_z|; moment_nm: |M_x|, |M_y|, |M_z|",
                        "per_seed": {str(k): v for k, v in forces.items()},
                        **(force_comparison(forces) if args.distill else {})}
    # the paper's Tables 4-5 per cell (T2, T4): each column per method and seed, its mean, where PD is lowest
    table_cells = [c for c in ("T2", "T4") if c in cells]
    tables = {k: {m: {c: table_row(e["rows"], c) for c in table_cells} for m, e in {**evals[k], **const}.items()}
              for k in seeds}
    result["forces"]["tables_4_5"] = {"cells": table_cells, "columns": list(TABLE_AXES),
                                      "per_seed": {str(k): v for k, v in tables.items()}, **table_comparison(tables)}
    # the jobs this call ran (a job finished in an earlier call is not here): wall-clock, CPU seconds, peak RSS
    # and, with --backend ray, the id of the node it ran on
    result["backend"] = args.backend
    result["jobs"] = {n: {"seconds": r.seconds, "cpu_s": r.cpu_s, "peak_rss_mib": r.peak_rss_mib, "node": r.node}
                      for n, r in ran.items()}
    out = args.result or str(ROOT / "benchmarks" / "results" / f"seeds_{name}.json")
    write_and_print(out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
