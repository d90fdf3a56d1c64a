"""``fitrl run``: the whole method end to end, each stage resumable (``make run``).

Stages (folder ``runs_dir/<name>/``):

1. ``physics``   — contact-model validation (``physics.json``).
2. ``train``     — FVFC-driven MTSAC on the subtasks in parallel envs (``mtrl/``); a killed run resumes
   from its last checkpoint.
3. ``baselines`` — the learned baselines the config enables: domain randomisation (``dr/``, same env
   steps as MTRL by default), MDRL on T1 and T4 (``mdrl-T1/``, ``mdrl-T4/``), STRL per task.
4. ``distill``   — multi-teacher distillation into the task-agnostic student (``mtrl/student/``).
5. ``evaluate``  — every available method on E1–E4, the student and MDRL on G1–G8, the student's fit
   sweep, force traces for Figs. 9–10 (``eval/``).
6. ``report``    — ``report/report.md`` with Tables 3–6 and the figures.

``stages.json`` records the finished stages with their wall-clock; a restart skips them.

``jobs: N`` (run config) with N >= 2 cuts the stages into jobs (:func:`pipeline_jobs`: one per
training run, the distillation, one evaluation part per method, the merge, the report) and runs up to N
at once as ``python -m fitrl run-job`` processes (one torch and one MuJoCo thread each; logs in
``jobs/<job>.log``, each finished job's record in ``jobs/<job>.json``) through
:func:`fitrl.common.jobs.run_jobs`; the last two (merge of the evaluation parts, report), alone at
the end, run in this process. The baselines no longer wait for MTRL (DR's env-step budget is
MTRL's configured ``total_steps``); a restart skips finished jobs and resumes trainings from their
checkpoints. ``jobs: 1`` runs the stages one after the other in this process.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from omegaconf import DictConfig, OmegaConf

from fitrl.common.io import write_json_atomic, write_text_atomic
from fitrl.training.config import ConfigError, config_diff, config_dir

STAGES = ("physics", "train", "baselines", "distill", "evaluate", "report")
#: Run-config keys that may change when a run folder is started again (they do not change results).
RUN_CONTROL_KEYS = ("jobs",)


# ---- config ---------------------------------------------------------------------------------
def load_run_config(name: str = "default", overrides=()) -> DictConfig:
    """``configs/run/default.yaml``, then ``configs/run/<name>.yaml``, then ``key=value`` overrides."""
    base_file = config_dir() / "run" / "default.yaml"
    cfg = OmegaConf.load(base_file)
    OmegaConf.set_struct(cfg, True)
    try:
        if name != "default":
            f = Path(name) if Path(name).suffix in (".yaml", ".yml") else config_dir() / "run" / f"{name}.yaml"
            if not f.exists():
                avail = sorted(p.stem for p in (config_dir() / "run").glob("*.yaml"))
                raise ConfigError(f"unknown run config {name!r}: no {f}; available: {', '.join(avail)}")
            cfg = OmegaConf.merge(cfg, OmegaConf.load(f))
        bad = [o for o in overrides if "=" not in o]
        if bad:
            raise ConfigError(f"overrides must be key=value, got {bad}")
        cfg = OmegaConf.merge(cfg, OmegaConf.from_dotlist(list(overrides)))
    except ConfigError:
        raise
    except Exception as e:  # omegaconf key errors in struct mode
        raise ConfigError(f"bad run config: {e}; see configs/run/default.yaml") from None
    return cfg


# ---- stage bookkeeping ----------------------------------------------------------------------
class StageLog:
    def __init__(self, root: Path) -> None:
        self.file = root / "stages.json"
        self.data = json.loads(self.file.read_text()) if self.file.exists() else {}

    def done(self, stage: str) -> bool:
        return bool(self.data.get(stage, {}).get("done"))

    def finish(self, stage: str, seconds: float, peak_rss_mib: float, info: dict, jobs: dict | None = None) -> None:
        self.data[stage] = {"done": True, "seconds": round(seconds, 1), "peak_rss_mib": peak_rss_mib, "info": info}
        if jobs is not None:  # a parallel run: each job's wall-clock, CPU seconds and peak RSS
            self.data[stage]["jobs"] = jobs
        write_json_atomic(self.file, self.data)


def _peak_rss_mib() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return round(max(own, kids) / 1024.0, 1)


def _train_or_resume(run_dir: Path, config: str, overrides: list[str], echo: Callable) -> dict:
    """Train in ``run_dir``; resume if a checkpoint is there; a folder killed before its first
    checkpoint is moved aside (never deleted) and the run starts again."""
    from fitrl.cli.train import run_train

    summary = run_dir / "summary.json"
    if summary.exists() and (run_dir / "actor.pt").exists():
        return json.loads(summary.read_text())
    if (run_dir / "checkpoints" / "last.pt").exists():
        echo(f"resuming {run_dir}")
        return run_train(resume=str(run_dir), echo=echo)
    if run_dir.exists():
        stale = run_dir.with_name(f"{run_dir.name}.stale-{int(time.time())}")
        os.replace(run_dir, stale)
        echo(f"{run_dir} had no checkpoint: moved to {stale}, starting again")
    return run_train(list(overrides), config=config, run_dir=str(run_dir), echo=echo)


# ---- the stages ---------------------------------------------------------------------------------
def stage_physics(root: Path, cfg: DictConfig, echo) -> dict:
    from fitrl.evaluation.physics_check import format_table, run_physics_check

    res = run_physics_check(list(cfg.physics.fits_mm))
    res["offset_0.3mm"] = run_physics_check([0.02, -0.02], offset_mm=0.3)["cases"]
    write_json_atomic(root / "physics.json", res)
    echo(format_table(res))
    return {"r2": res["fit"]["r2"], "slope_n_per_mm": res["fit"]["slope_n_per_mm"]}


def mtrl_budget(cfg: DictConfig) -> int:
    """MTRL's env-step budget: ``total_steps`` of its training config (known before it runs)."""
    from fitrl.training.config import load_config

    return int(load_config(cfg.train.config, list(cfg.train.overrides) + [f"seed={cfg.seed}"]).total_steps)


def training_runs(cfg: DictConfig, mtrl_steps: int | None = None) -> dict[str, list[str]]:
    """Every training run of the pipeline: folder name -> ``fitrl train`` overrides (over ``train.config``).

    ``mtrl`` first; DR gets MTRL's env-step budget (``mtrl_steps``; by default :func:`mtrl_budget`, so
    the baselines need not wait for MTRL) and ``fit.subtask_fits=fixed``: a ``train.overrides`` choice of
    subtask fits is the subtask runs' alone, DR draws its fits over the whole range.
    """
    base = list(cfg.train.overrides) + [f"seed={cfg.seed}"]
    runs = {"mtrl": base}
    b = cfg.baselines
    same = [f"total_steps={mtrl_budget(cfg) if mtrl_steps is None else mtrl_steps}"]
    if b.dr.enabled:
        runs["dr"] = base + ["algo=dr", "fit.subtask_fits=fixed"] + same + list(b.dr.overrides)
    if b.mdrl.enabled:
        for t in b.mdrl.tasks:
            runs[f"mdrl-{t}"] = base + ["algo=mdrl", f"task={t}"] + list(b.mdrl.overrides)
    if b.strl.enabled:
        for t in b.strl.tasks:
            runs[f"strl-{t}"] = base + ["algo=sac", f"task={t}"] + list(b.strl.overrides)
    return runs


def validate_run_config(cfg: DictConfig) -> None:
    """Check every stage's settings before the first stage starts (a typo never blocks a run folder)."""
    from fitrl.common.validate import check_int, check_number
    from fitrl.envs.config import check_fit_amount
    from fitrl.training.config import load_config, validate_config

    if not isinstance(cfg.name, str) or not cfg.name or "/" in cfg.name:
        raise ConfigError(f"name={cfg.name!r}: expected a folder name without '/'")
    check_int("seed", cfg.seed, lo=0, error=ConfigError)
    check_int("jobs", cfg.jobs, lo=1, error=ConfigError)  # more than the usable cores: clamped, with a message
    for f in cfg.physics.fits_mm:
        try:
            check_fit_amount(float(f) * 1e-3)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"physics.fits_mm: {e}") from None
    for run, overrides in training_runs(cfg).items():
        try:
            validate_config(load_config(cfg.train.config, overrides))
        except ValueError as e:
            raise ConfigError(f"stage {'train' if run == 'mtrl' else 'baselines'} ({run}): {e}") from None
    d = cfg.distill
    check_int("distill.epochs", d.epochs, lo=1, error=ConfigError)
    check_int("distill.batch_size", d.batch_size, lo=1, error=ConfigError)
    check_number("distill.lr", d.lr, lo=0.0, open_lo=True, error=ConfigError)
    check_int("distill.patience", d.patience, lo=1, error=ConfigError)
    check_int("distill.dagger_rounds", d.dagger_rounds, lo=0, error=ConfigError)
    check_int("distill.dagger_episodes", d.dagger_episodes, lo=1, error=ConfigError)
    if d.max_samples is not None:
        check_int("distill.max_samples", d.max_samples, lo=1, error=ConfigError)
    e = cfg.evaluate
    check_int("evaluate.trials", e.trials, lo=1, error=ConfigError)
    check_int("evaluate.seed", e.seed, lo=0, error=ConfigError)
    check_int("evaluate.sweep_points", e.sweep_points, lo=0, error=ConfigError)
    check_int("evaluate.sweep_trials", e.sweep_trials, lo=1, error=ConfigError)
    if e.vision not in ("analytic", "rendered", "ground_truth"):
        raise ConfigError(f"evaluate.vision={e.vision!r}: expected analytic, rendered or ground_truth")
    try:
        from fitrl.envs.variation import variation_from_name

        variation_from_name(e.variation)
    except ValueError as x:
        raise ConfigError(f"evaluate.variation: {x}") from None


def train_run(root: Path, cfg: DictConfig, run: str, echo) -> dict:
    """One training run of :func:`training_runs` (resumed or skipped when it has progress)."""
    runs = training_runs(cfg)
    if run not in runs:
        raise ValueError(f"no training run {run!r} in this run config; runs: {', '.join(runs)}")
    s = _train_or_resume(root / run, cfg.train.config, runs[run], echo)
    return {"env_steps": s.get("steps"), "final_eval": s.get("final_eval", {}).get("mean_success")}


def stage_train(root: Path, cfg: DictConfig, echo) -> dict:
    return train_run(root, cfg, "mtrl", echo)


def stage_baselines(root: Path, cfg: DictConfig, echo) -> dict:
    return {run: train_run(root, cfg, run, echo)["final_eval"] for run in training_runs(cfg) if run != "mtrl"}


def stage_distill(root: Path, cfg: DictConfig, echo) -> dict:
    from fitrl.distillation.run import distill

    student = root / "mtrl" / "student"
    if (student / "distill.json").exists():
        return {k: v for k, v in json.loads((student / "distill.json").read_text()).items() if k != "histories"}
    if student.exists():  # killed mid-distillation: nothing there is final, keep it aside
        os.replace(student, student.with_name(f"student.stale-{int(time.time())}"))
    d = cfg.distill
    s = distill(root / "mtrl", epochs=d.epochs, batch_size=d.batch_size, lr=d.lr, patience=d.patience,
                seed=cfg.seed, dagger_rounds=d.dagger_rounds, dagger_episodes=d.dagger_episodes,
                max_samples=d.max_samples)
    echo(f"distilled {s['samples']} states, best held-out KL {s['best_val_kl']}")
    return {k: v for k, v in s.items() if k != "histories"}


def stage_evaluate(root: Path, cfg: DictConfig, echo) -> dict:
    from fitrl.evaluation.suite import run_suite

    res = run_suite(root, cfg.evaluate, echo=echo)
    return {"methods": sorted({r["method"] for r in res["subtasks"]})}


def stage_report(root: Path, cfg: DictConfig, echo) -> dict:
    from fitrl.report.build import write_report

    path = write_report(root)
    return {"report": str(path)}


STAGE_FUNCS = {"physics": stage_physics, "train": stage_train, "baselines": stage_baselines,
               "distill": stage_distill, "evaluate": stage_evaluate, "report": stage_report}


# ---- the stages as jobs (jobs >= 2) ------------------------------------------------------------
@dataclass(frozen=True)
class PipelineJob:
    """One job of the pipeline: its stage (the ``stages.json`` entry it counts towards) and its inputs."""

    name: str
    stage: str
    deps: tuple[str, ...] = ()


ORDERS = ("critical_path", "stages")


def pipeline_jobs(cfg: DictConfig, order: str = "critical_path") -> list[PipelineJob]:
    """The job graph of ``fitrl run`` in priority order (the runner starts ready jobs in list order).

    ``critical_path`` (the default; benchmarks/perf/run_schedules.py measures the orders): MTRL, its
    distillation and the student's evaluation first, the other trainings beside them, then the short
    independent jobs (physics, the constant baselines' evaluation) where a core is free.
    ``stages``: the sequential stage order.
    """
    if order not in ORDERS:
        raise ValueError(f"order={order!r}: expected one of {', '.join(ORDERS)}")
    runs = list(training_runs(cfg))
    train = {r: PipelineJob(f"train-{r}", "train" if r == "mtrl" else "baselines") for r in runs}
    needs = {"fvfc-mtrl": ("train-mtrl",), "fvfc-mtrl-pd": ("distill",)}  # fbcc, fvfc-cp: nothing
    for method, folder in (("dr", "dr"), ("mdrl", "mdrl-"), ("fvfc-strl", "strl-")):
        got = tuple(f"train-{r}" for r in runs if r == folder or (folder.endswith("-") and r.startswith(folder)))
        if got:
            needs[method] = got
    methods = ["fbcc", "fvfc-cp", "fvfc-mtrl", "fvfc-mtrl-pd", *[m for m in ("dr", "mdrl", "fvfc-strl") if m in needs]]
    evals = {m: PipelineJob(f"eval-{m}", "evaluate", needs.get(m, ())) for m in methods}
    physics = PipelineJob("physics", "physics")
    distill = PipelineJob("distill", "distill", ("train-mtrl",))
    if order == "stages":
        body = [physics, *train.values(), distill, *evals.values()]
    else:
        first = [train["mtrl"], distill, evals["fvfc-mtrl-pd"], evals["fvfc-mtrl"]]
        body = first + [j for j in train.values() if j not in first]
        body += [j for j in evals.values() if j.deps and j not in first] + [physics]
        body += [j for j in evals.values() if not j.deps]
    merge = PipelineJob("eval-merge", "evaluate", tuple(j.name for j in evals.values()))
    report = PipelineJob("report", "report", tuple(j.name for j in [*body, merge]))  # reads every stage's output
    return [*body, merge, report]


def job_record_file(root: Path, name: str) -> Path:
    return root / "jobs" / f"{name}.json"


def run_job(root: Path, cfg: DictConfig, name: str, echo=print) -> dict:
    """Do one job of :func:`pipeline_jobs` in this process and write its record (``jobs/<name>.json``:
    info, wall-clock and CPU seconds of the job, this process's peak RSS); returns the info. Finished
    work is skipped or resumed. (:func:`run_parallel` replaces the timing of a job run as its own
    process by the whole process's, imports included.)"""
    from fitrl.evaluation.suite import merge_suite, run_suite

    known = {j.name: j for j in pipeline_jobs(cfg)}
    if name not in known:
        raise ValueError(f"no job {name!r} in this run config; jobs: {', '.join(known)}")
    started, t0, cpu0 = time.time(), time.perf_counter(), _cpu_s()
    if name.startswith("train-"):
        info = train_run(root, cfg, name.removeprefix("train-"), echo)
    elif name == "eval-merge":
        res = merge_suite(root, cfg.evaluate)
        info = {"methods": sorted({r["method"] for r in res["subtasks"]})}
    elif name.startswith("eval-"):
        part = run_suite(root, cfg.evaluate, echo=echo, methods=[name.removeprefix("eval-")])
        info = {"rows": sum(len(p[k]) for p in part.values() for k in ("subtasks", "groups", "sweep"))}
    else:
        info = STAGE_FUNCS[known[name].stage](root, cfg, echo) or {}
    write_json_atomic(job_record_file(root, name), {
        "name": name, "stage": known[name].stage, "info": info, "started": started, "finished": time.time(),
        "seconds": round(time.perf_counter() - t0, 1), "cpu_s": round(_cpu_s() - cpu0, 1),
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)})
    return info


def _cpu_s() -> float:
    """User + system CPU seconds of this process and its finished children."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _stage_info(stage: str, records: dict[str, dict]) -> dict:
    """A stage's ``stages.json`` info from its jobs' records (the same keys as a sequential run's)."""
    if stage == "baselines":
        return {n.removeprefix("train-"): r["info"].get("final_eval") for n, r in records.items()}
    if stage == "evaluate":
        return records["eval-merge"]["info"]
    (only,) = records.values()
    return only["info"]


def _record_stages(root: Path, plan: list[PipelineJob], log: StageLog) -> None:
    """Write the ``stages.json`` entry of every stage whose jobs have all finished, in stage order.

    ``seconds``: from its first job's start to its last job's end; ``peak_rss_mib``: its largest job's;
    ``jobs``: each job's wall-clock, CPU seconds and peak RSS."""
    for stage in STAGES:
        if log.done(stage):
            continue
        names = [j.name for j in plan if j.stage == stage]
        if not all(job_record_file(root, n).exists() for n in names):
            return
        recs = {n: json.loads(job_record_file(root, n).read_text()) for n in names}
        span = max(r["finished"] for r in recs.values()) - min(r["started"] for r in recs.values())
        log.finish(stage, span, max(r["peak_rss_mib"] for r in recs.values()), _stage_info(stage, recs),
                   jobs={n: {k: r[k] for k in ("seconds", "cpu_s", "peak_rss_mib")} for n, r in recs.items()})


#: the last jobs, one after the other with nothing beside them: run in this process (no process start)
TAIL = ("eval-merge", "report")


def run_parallel(root: Path, cfg: DictConfig, log: StageLog, echo=print, order: str = "critical_path") -> None:
    """The pipeline as jobs, up to ``cfg.jobs`` at once (each ``python -m fitrl run-job ROOT NAME``),
    then :data:`TAIL` in this process."""
    from fitrl.common.jobs import Job, clamp_parallel, run_jobs

    plan = pipeline_jobs(cfg, order)
    done = [j.name for j in plan if log.done(j.stage) or job_record_file(root, j.name).exists()]
    _record_stages(root, plan, log)  # stages whose jobs all ended before a kill
    env = {**os.environ, "TQDM_MININTERVAL": "2"}  # a log file needs no 10 bar updates a second
    jobs = [Job(j.name, (sys.executable, "-m", "fitrl", "run-job", str(root), j.name, "--sim-threads", "1"),
                j.deps, root / "jobs" / f"{j.name}.log") for j in plan if j.name not in done and j.name not in TAIL]

    def finished(r) -> None:
        if r.status != "done":
            return
        # the whole process's wall-clock, CPU time and peak RSS (imports included) over the job's own
        f = job_record_file(root, r.name)
        rec = json.loads(f.read_text())
        rec.update(seconds=round(r.seconds, 1), started=rec["finished"] - r.seconds)
        if r.cpu_s is not None:
            rec.update(cpu_s=round(r.cpu_s, 1), peak_rss_mib=r.peak_rss_mib)
        write_json_atomic(f, rec)
        _record_stages(root, plan, log)

    at_once = clamp_parallel(int(cfg.jobs), echo, name="jobs")  # more than the cores: says so
    run_jobs(jobs, at_once, done=done, env=env, threads_per_job=1, echo=echo, on_finish=finished)
    for name in TAIL:  # run_jobs raised if anything failed: every other job is done
        if name not in done:
            echo(f"start  {name}  (in this process)")
            run_job(root, cfg, name, echo)
            _record_stages(root, plan, log)


def _results_part(c: DictConfig) -> dict:
    d = OmegaConf.to_container(c)
    return {k: v for k, v in d.items() if k not in RUN_CONTROL_KEYS}


def run_pipeline(name: str = "default", overrides=(), echo=print, order: str = "critical_path") -> dict:
    """``fitrl run``: every stage not yet done, sequentially (``jobs: 1``) or as parallel jobs
    (``order``: the job priority, see :func:`pipeline_jobs`)."""
    cfg = load_run_config(name, overrides)
    validate_run_config(cfg)  # before anything is written
    if order not in ORDERS:
        raise ValueError(f"order={order!r}: expected one of {', '.join(ORDERS)}")
    root = Path(cfg.runs_dir) / cfg.name
    saved = root / "run_config.yaml"
    if saved.exists():
        prev = _results_part(OmegaConf.load(saved))
        if prev != _results_part(cfg):
            diff = config_diff(prev, _results_part(cfg), skip_run_control=False)
            raise ConfigError(f"{root} was started with another run config ({saved}: {'; '.join(diff)}); "
                              "use another name=, or delete the folder to start over")
        if OmegaConf.to_container(OmegaConf.load(saved)) != OmegaConf.to_container(cfg):
            write_text_atomic(saved, OmegaConf.to_yaml(cfg))  # run control (jobs) changed: what run-job reads
    else:
        root.mkdir(parents=True, exist_ok=True)
        write_text_atomic(saved, OmegaConf.to_yaml(cfg))
    log = StageLog(root)
    if int(cfg.jobs) > 1:
        run_parallel(root, cfg, log, echo, order)
        return {"root": str(root), "stages": log.data}
    from tqdm import tqdm

    bar = tqdm(STAGES, desc="fitrl run", unit="stage", file=sys.stderr)
    for stage in bar:
        bar.set_postfix_str(stage)
        if log.done(stage):
            continue
        t0 = time.time()
        info = STAGE_FUNCS[stage](root, cfg, lambda m: tqdm.write(str(m), file=sys.stderr))
        log.finish(stage, time.time() - t0, _peak_rss_mib(), info or {})
    return {"root": str(root), "stages": log.data}


def print_summary(result: dict) -> None:
    from fitrl.report.build import summary_table

    root = Path(result["root"])
    print(summary_table(root))
    print()
    print(f"{'stage':<10} {'seconds':>8} {'peak RSS MiB':>13}")
    for s in STAGES:
        d = result["stages"].get(s, {})
        print(f"{s:<10} {d.get('seconds', float('nan')):>8.1f} {d.get('peak_rss_mib', float('nan')):>13.1f}")
    print(f"\nreport:  {root / 'report' / 'report.md'}")
    print(f"figures: {root / 'report'}/*.png")
    wandb = sorted(root.glob("**/wandb/offline-run-*"))
    if wandb:
        print(f"wandb:   {wandb[0].parent} ({len(wandb)} offline runs; upload with `wandb sync`)")


def _run(args: argparse.Namespace) -> int:
    from fitrl.common.jobs import JobsFailed

    try:
        res = run_pipeline(args.config, args.overrides, echo=lambda m: print(m, file=sys.stderr, flush=True))
    except JobsFailed as e:  # the jobs that could run have finished; a restart resumes the rest
        print(f"fitrl run: error: {e}", file=sys.stderr)
        return 1
    print_summary(res)
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="the whole method end to end (resumable): train, distill, evaluate, report")
    p.add_argument("overrides", nargs="*", metavar="key=value")
    p.add_argument("--config", default="default", help="configs/run/NAME.yaml merged over configs/run/default.yaml")
    p.set_defaults(func=_run)
