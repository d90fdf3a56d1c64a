"""Train K seeds of a config and evaluate each on fresh episodes: how reliable is the learning?

For every seed ``k`` it runs ``fitrl train --config CONFIG seed=k`` (resumed if a checkpoint is there,
skipped if finished), optionally distils the teacher into a buffer-only student (``--distill``, the
paper's stage III: no DAgger), then evaluates the chosen checkpoint on ``--trials`` fresh episodes
per subtask with an evaluation seed no training run used. Seeds run in parallel processes
(``--jobs``, one torch and one MuJoCo thread each, :mod:`fitrl.common.jobs`).

Writes ``benchmarks/results/seeds_<config>.json``: per seed the success rate per subtask (teacher and,
with ``--distill``, student), then per subtask the mean and the min over seeds, and how many seeds
meet ``--target``; with the command, commit, date and cores.

    python benchmarks/seeds.py --config default --seeds 5 --jobs 2          # ~1 h per 2 seeds on 2 cores
    python benchmarks/seeds.py --config default --seeds 3 --distill --groups   # + the student on G1-G8
    python benchmarks/seeds.py --config quick --seeds 2 --trials 10 --result -   # a plumbing check
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from fitrl.common.jobs import Job, run_jobs
from fitrl.common.provenance import write_and_print
from fitrl.common.validate import check_int, check_number

ROOT = Path(__file__).resolve().parents[1]
EVAL_SEED = 777  # never a training seed here: training uses seed k and its derived streams


def evaluate_one(run_dir: Path, method: str, trials: int, seed: int, which: str, out: Path,
                 groups: bool = False) -> dict:
    """Evaluate one run folder's actor on its evaluation tasks (and, with ``groups``, on G1–G8 of
    Table 6: ``groups_success``); write ``out`` (JSON) and return it."""
    from fitrl.common.io import write_json_atomic
    from fitrl.envs.variation import VariationConfig
    from fitrl.evaluation.evaluate import evaluate_method
    from fitrl.models.saved_actor import policy_tasks, read_meta

    meta = read_meta(run_dir)
    tasks = policy_tasks(meta, "train" if meta.get("task_encoding") else "eval")
    cells, _ = evaluate_method(method, tasks, trials, seed, VariationConfig.realistic(), run_dir=str(run_dir),
                               which=which)
    res = {"run": str(run_dir), "method": method, "which": which, "trials": trials, "eval_seed": seed,
           "success": {c.task: c.success_rate for c in cells}, "rows": [c.row() for c in cells]}
    if groups:
        from fitrl.envs.tasks import batch_groups

        gs = batch_groups()
        gcells, _ = evaluate_method(method, gs, trials, seed, VariationConfig.realistic(), run_dir=str(run_dir),
                                    which=which, groups=[g.name for g in gs])
        res["groups_success"] = {c.task: c.success_rate for c in gcells}
        res["rows"] += [c.row() for c in gcells]
    write_json_atomic(out, res)
    return res


def summarise(per_seed: dict[int, dict[str, float]], target: float) -> dict:
    """Mean and min per subtask over seeds, and the seeds that meet ``target`` on every subtask."""
    tasks = sorted({t for s in per_seed.values() for t in s})
    mean = {t: sum(s[t] for s in per_seed.values()) / len(per_seed) for t in tasks}
    low = {t: min(s[t] for s in per_seed.values()) for t in tasks}
    meeting = sorted(k for k, s in per_seed.items() if all(s[t] >= target for t in tasks))
    return {"mean": mean, "min": low, "seeds_meeting_target": meeting,
            "n_meeting_target": len(meeting), "n_seeds": len(per_seed)}


def _py(*args: str) -> tuple[str, ...]:
    return (sys.executable, *args)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="default", help="training config (configs/NAME.yaml or a path)")
    p.add_argument("--seeds", type=int, default=5, help="K: seeds 0..K-1 (or --seed-list)")
    p.add_argument("--seed-list", default=None, help="comma-separated seeds instead of 0..K-1")
    p.add_argument("--trials", type=int, default=100, help="fresh episodes per subtask")
    p.add_argument("--eval-seed", type=int, default=EVAL_SEED)
    p.add_argument("--which", default="best", choices=["best", "final"])
    p.add_argument("--distill", action="store_true", help="also distil a buffer-only student and evaluate it")
    p.add_argument("--groups", action="store_true", help="with --distill: evaluate the student on G1-G8 too")
    p.add_argument("--target", type=float, default=0.95, help="success rate per subtask counted as met")
    p.add_argument("--jobs", type=int, default=2, help="seeds trained at once")
    p.add_argument("--runs-dir", default=str(ROOT / "runs" / "seeds"))
    p.add_argument("--result", default=None, help="output JSON (default benchmarks/results/seeds_<config>.json; -: print only)")
    p.add_argument("--eval-one", nargs=5, metavar=("RUN", "METHOD", "TRIALS", "SEED", "OUT"), help=argparse.SUPPRESS)
    p.add_argument("--eval-groups", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("overrides", nargs="*", metavar="key=value", help="training config overrides for every seed")
    args = p.parse_args(argv)
    if args.eval_one:  # a job of this script: one evaluation in its own process
        run, method, trials, seed, out = args.eval_one
        evaluate_one(Path(run), method, int(trials), int(seed), args.which, Path(out), groups=args.eval_groups)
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
        check_number("--target", args.target, lo=0.0, hi=1.0)
        if args.groups and not args.distill:
            raise ValueError("--groups evaluates the student on G1-G8: give --distill too")
        from fitrl.training.config import load_config, validate_config

        validate_config(load_config(args.config, list(args.overrides)))  # a typo fails before any work
    except ValueError as e:
        print(f"seeds.py: error: {e}", file=sys.stderr)
        return 2
    name = Path(args.config).stem
    root = Path(args.runs_dir) / name
    jobs: list[Job] = []
    for k in seeds:
        run = root / f"seed{k}"
        if (run / "summary.json").exists() and (run / "actor.pt").exists():
            pass  # finished in an earlier call
        elif (run / "checkpoints" / "last.pt").exists():
            jobs.append(Job(f"train-{k}", _py("-m", "fitrl", "train", "--resume", str(run)), log=root / f"train-{k}.log"))
        else:
            jobs.append(Job(f"train-{k}", _py("-m", "fitrl", "train", "--config", args.config, "--run-dir", str(run),
                                              *args.overrides, f"seed={k}"), log=root / f"train-{k}.log"))
        deps = tuple(j.name for j in jobs if j.name == f"train-{k}")
        jobs.append(Job(f"eval-{k}", _py(__file__, "--which", args.which, "--eval-one", str(run), "fvfc-mtrl",
                                         str(args.trials), str(args.eval_seed), str(root / f"eval-{k}.json")),
                        deps=deps, log=root / f"eval-{k}.log"))
        if args.distill and (run / "student-buffer" / "actor_meta.json").exists():
            deps_student: tuple[str, ...] = ()  # distilled in an earlier call
        elif args.distill:
            deps_student = (f"distill-{k}",)
            jobs.append(Job(f"distill-{k}", _py("-m", "fitrl", "distill", str(run), "--out", str((run / "student-buffer").resolve()),
                                                "--dagger-rounds", "0", "--seed", str(k), "--json"),
                            deps=deps, log=root / f"distill-{k}.log"))
        if args.distill:
            jobs.append(Job(f"eval-student-{k}", _py(__file__, "--which", "best", *(["--eval-groups"] if args.groups else []),
                                                     "--eval-one",
                                                     str(run / "student-buffer"), "fvfc-mtrl-pd", str(args.trials),
                                                     str(args.eval_seed), str(root / f"eval-student-{k}.json")),
                            deps=deps_student, log=root / f"eval-student-{k}.log"))
    root.mkdir(parents=True, exist_ok=True)
    run_jobs(jobs, max_parallel=args.jobs, echo=lambda m: print(m, file=sys.stderr))
    teacher = {k: json.loads((root / f"eval-{k}.json").read_text())["success"] for k in seeds}
    result = {"config": args.config, "overrides": list(args.overrides), "trials_per_task": args.trials,
              "eval_seed": args.eval_seed, "which": args.which, "target": args.target,
              "seeds": {str(k): {"teacher": teacher[k]} for k in seeds}, "teacher": summarise(teacher, args.target)}
    for k in seeds:
        summary = json.loads((root / f"seed{k}" / "summary.json").read_text())
        result["seeds"][str(k)]["steps"] = summary.get("steps")
        result["seeds"][str(k)]["train_seconds"] = summary.get("wall_s")
    if args.distill:
        student = {k: json.loads((root / f"eval-student-{k}.json").read_text())["success"] for k in seeds}
        for k in seeds:
            result["seeds"][str(k)]["student"] = student[k]
        result["student"] = summarise(student, args.target)
        if args.groups:
            groups = {k: json.loads((root / f"eval-student-{k}.json").read_text())["groups_success"] for k in seeds}
            for k in seeds:
                result["seeds"][str(k)]["student_groups"] = groups[k]
            result["student_groups"] = summarise(groups, args.target)
    out = args.result or str(ROOT / "benchmarks" / "results" / f"seeds_{name}.json")
    write_and_print(out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
