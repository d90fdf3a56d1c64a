"""Buffer-only distillation (the paper's stage III) beside DAgger, from the same teachers.

For each ``--dagger-rounds`` value R it distils the MTRL teachers of ``TEACHER_RUN`` (a ``fitrl train``
folder, e.g. ``runs/default/mtrl``) into ``OUT_ROOT/dagger<R>`` (``fitrl distill --dagger-rounds R``,
the same distillation seed for every R; an existing student there is reused), then evaluates each
student on T1–T4 and G1–G8 (Table 6) with ``--trials`` fresh episodes per cell and an evaluation seed
no training run used. The variants run as parallel processes (``--jobs``, one torch and one MuJoCo
thread each).

Writes ``benchmarks/results/distill_variants.json``: per variant the success per subtask and group,
its mean over T1–T4 and over G1–G8, the distillation summary (samples, epochs, DAgger episodes), with
the command, commit, date and cores.

    python -m benchmarks.reproduce.distill_variants runs/default/mtrl                 # R = 0 and 1, 100 episodes per cell
    python -m benchmarks.reproduce.distill_variants runs/quick/mtrl --trials 5 --result -
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from fitrl.common.jobs import Job, run_jobs
from fitrl.common.provenance import write_and_print
from fitrl.common.validate import check_int
from benchmarks import ROOT

MODULE = "benchmarks.reproduce.distill_variants"  # this script; its jobs rerun it as python -m MODULE

EVAL_SEED = 777  # as benchmarks/reproduce/seeds.py: never a training or distillation seed here


def evaluate_student(student: Path, trials: int, seed: int, out: Path) -> dict:
    """The student (``fvfc-mtrl-pd``) on T1–T4 and G1–G8; writes ``out`` (JSON) and returns it."""
    from fitrl.common.io import write_json_atomic
    from fitrl.envs.tasks import FitRange, batch_groups, decompose_fit_range
    from fitrl.envs.variation import VariationConfig
    from fitrl.evaluation.evaluate import evaluate_method

    var = VariationConfig.realistic()
    sub, _ = evaluate_method("fvfc-mtrl-pd", decompose_fit_range(FitRange()), trials, seed, var, run_dir=str(student))
    gs = batch_groups()
    grp, _ = evaluate_method("fvfc-mtrl-pd", gs, trials, seed, var, run_dir=str(student), groups=[g.name for g in gs])
    res = {"student": str(student), "trials": trials, "eval_seed": seed,
           "subtasks": {c.task: c.success_rate for c in sub}, "groups": {c.task: c.success_rate for c in grp},
           "rows": [c.row() for c in sub + grp]}
    write_json_atomic(out, res)
    return res


def _rounds(text: str) -> list[int]:
    vals = [x.strip() for x in text.split(",") if x.strip()]
    if not vals:
        raise ValueError(f"--dagger-rounds={text!r}: expected comma-separated integers >= 0, e.g. 0,1")
    out = []
    for v in vals:
        try:
            out.append(check_int("--dagger-rounds entry", int(v), lo=0))
        except ValueError as e:
            raise ValueError(f"--dagger-rounds={text!r}: {v!r} is not an integer >= 0") from e
    if len(set(out)) != len(out):
        raise ValueError(f"--dagger-rounds={text!r}: each value once")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("teacher_run", nargs="?", help="the MTRL training folder (fitrl train output; make run: RUN/mtrl)")
    p.add_argument("--dagger-rounds", default="0,1", help="variants, comma-separated (0: buffer-only)")
    p.add_argument("--dagger-episodes", type=int, default=25, help="student episodes per subtask per DAgger round")
    p.add_argument("--distill-seed", type=int, default=0)
    p.add_argument("--trials", type=int, default=100, help="fresh episodes per subtask / group")
    p.add_argument("--eval-seed", type=int, default=EVAL_SEED)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out-root", default=None, help="where the students go (default TEACHER_RUN/distill-variants)")
    p.add_argument("--result", default=str(ROOT / "benchmarks" / "results" / "distill_variants.json"),
                   help="output JSON (-: print only)")
    p.add_argument("--eval-one", nargs=2, metavar=("STUDENT", "OUT"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.eval_one:  # a job of this script
        evaluate_student(Path(args.eval_one[0]), args.trials, args.eval_seed, Path(args.eval_one[1]))
        return 0
    try:
        rounds = _rounds(args.dagger_rounds)
        check_int("--trials", args.trials, lo=1)
        check_int("--jobs", args.jobs, lo=1)
        check_int("--dagger-episodes", args.dagger_episodes, lo=1)
        if args.teacher_run is None:
            raise ValueError("give TEACHER_RUN, the MTRL training folder (make run: RUN/mtrl)")
        teacher = Path(args.teacher_run)
        if not (teacher / "actor_meta.json").exists():
            raise ValueError(f"{teacher}: not a fitrl train folder (no actor_meta.json)")
    except ValueError as e:
        print(f"distill_variants.py: error: {e}", file=sys.stderr)
        return 2
    out_root = Path(args.out_root) if args.out_root else teacher / "distill-variants"
    out_root.mkdir(parents=True, exist_ok=True)
    jobs: list[Job] = []
    for r in rounds:
        student = out_root / f"dagger{r}"
        deps: tuple[str, ...] = ()
        if not (student / "actor_meta.json").exists():
            jobs.append(Job(f"distill-{r}", (sys.executable, "-m", "fitrl", "distill", str(teacher), "--out", str(student.resolve()),
                                             "--dagger-rounds", str(r), "--dagger-episodes", str(args.dagger_episodes),
                                             "--seed", str(args.distill_seed), "--json"),
                            log=out_root / f"distill-{r}.log"))
            deps = (f"distill-{r}",)
        jobs.append(Job(f"eval-{r}", (sys.executable, "-m", MODULE, "--trials", str(args.trials), "--eval-seed",
                                      str(args.eval_seed), "--eval-one", str(student), str(out_root / f"eval-{r}.json")),
                        deps=deps, log=out_root / f"eval-{r}.log"))
    run_jobs(jobs, max_parallel=args.jobs, echo=lambda m: print(m, file=sys.stderr))
    variants = {}
    for r in rounds:
        ev = json.loads((out_root / f"eval-{r}.json").read_text())
        summ = out_root / f"dagger{r}" / "distill.json"
        info = json.loads(summ.read_text()) if summ.exists() else {}
        variants[f"dagger{r}"] = {
            "dagger_rounds": r, "subtasks": ev["subtasks"], "groups": ev["groups"],
            "mean_subtasks": sum(ev["subtasks"].values()) / len(ev["subtasks"]),
            "mean_groups": sum(ev["groups"].values()) / len(ev["groups"]),
            "distill": {k: v for k, v in info.items() if k != "histories"}}
    result = {"teacher_run": str(teacher), "trials_per_cell": args.trials, "eval_seed": args.eval_seed,
              "distill_seed": args.distill_seed, "dagger_episodes": args.dagger_episodes, "variants": variants}
    write_and_print(args.result, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
