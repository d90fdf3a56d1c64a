"""Calibrate the batch groups G3–G8 to the paper's Table 6 interference forces (issue 14).

Table 6 reports each interference group's "interference force", "the axial force F_z when the
insertion is successfully completed": G3 2.67 N, G4 0.92 N, G5 3.03 N, G6 5.18 N (beyond the trained
range), G7 2.57 N (hole without chamfer), G8 4.90 N (deformed peg). For each group this script finds
the one parameter that makes the simulated interference force match: the fit amount f of G3–G7 (G7 on
the no-chamfer hole with its edge break), the radial bulge of G8's peg at G8's fixed fit
(``fitrl.envs.tasks.G8_FIT``). The measurement is the one the evaluation reports
(:func:`fitrl.episodes.rollout.run_episodes`: mean raw F'_z while the true depth is in 1.5–4 mm) on a
straight aligned descent at the episode's insertion speed (|Δz_ref| = 50 µm per step, Table 2), ideal
simulator (no variation), the default episode (:class:`fitrl.envs.config.EpisodeConfig`: success depth,
start gap, failure limits as the env applies them, :mod:`fitrl.envs.limits`).

Search: the force is monotone in |f| (linear, ``linearity``) and in the bulge, so regula falsi
(Illinois) inside the parameter's range, to ``--tol`` relative error. A target outside what the model
gives over that range (``model_range``) is a ValueError naming the group, the target and the range.

Also written, as the evidence the docs quote:

* ``previous``: the groups as ``batch_groups`` had them before (drawn fits, G6 −0.045 mm, G8 5 µm
  bulge), measured the same way on the current model;
* ``rule_evidence``: the F_z failure rule of :mod:`fitrl.envs.limits` — G6's in-hole F_z at three push
  speeds, G6 under a strict axial bound, rim landings (0.3 mm offset), the rim press at 10 N (centre vs
  bottom-edge depth), a peg's round on a sharp hole edge, the failure step with and without the mean
  filter, and G3/G5/G6/G8 from random starts (realistic variation, FVFC-CP) under the rule and strict;
* ``episode_geometry``: straight aligned descents of T1–T4 (and the old 5 mm depth) to success, against
  ``EpisodeConfig.min_steps()`` (docs/episode_geometry.md).

    python -m benchmarks.tools.calibrate_groups                           # all groups + evidence, ~2 min on 2 cores
    python -m benchmarks.tools.calibrate_groups --groups G4,G6 --result -
    python -m benchmarks.tools.calibrate_groups --target G6=20             # ValueError: outside the model's range
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import TransformedEnv

from fitrl.episodes.rollout import rollout_steps, run_episodes
from fitrl.common.provenance import write_and_print
from fitrl.envs.config import EpisodeConfig, SimConfig
from fitrl.envs.limits import bottom_edge_depth
from fitrl.envs.peg_env import FAILURE_CODES, PegInHoleEnv
from fitrl.envs.tasks import FitRange, Task, batch_groups, decompose_fit_range
from fitrl.envs.variation import VariationConfig
from fitrl.evaluation.physics_check import linear_fit, run_physics_check
from fitrl.transforms.force import InsertionPointForce
from benchmarks import RESULTS

RESULT = RESULTS / "calibrate_groups.json"

#: Paper Table 6, "Fit type (interference force)" (N).
TABLE6_FORCE_N = {"G3": 2.67, "G4": 0.92, "G5": 3.03, "G6": 5.18, "G7": 2.57, "G8": 4.90}
TOLERANCE = 0.15  #: the issue's bound on |measured − paper| / paper
DESCENT = 5e-5  #: |Δz_ref| of Table 2 (m per control step): the episode's insertion speed
#: Parameter ranges searched (m). |f| from a barely-interference 2 µm to 0.1 mm (2.5× the batch's
#: ±0.04 mm: beyond it a part is a press fit, not one of this batch); G7's hole (no chamfer, a 30 µm
#: edge break) to 0.05 mm, the largest |f| measured to enter aligned under the failure rule (at
#: 0.055 mm the squeeze on the break passes 5 N while the peg's section is still at the rim, 26 steps);
#: G8's radial bulge up to 50 µm.
FIT_RANGE = (0.002e-3, 0.1e-3)
NO_CHAMFER_FIT_RANGE = (0.002e-3, 0.05e-3)
BULGE_RANGE = (0.0, 0.05e-3)
#: batch_groups before issue 14 (Eq. 1 draws, seed 2024; G6 −0.045 mm; G8 bulge 5 µm).
PREVIOUS = {"G3": (-0.019464e-3, {}), "G4": (-0.027856e-3, {}), "G5": (-0.014626e-3, {}), "G6": (-0.045e-3, {}),
            "G7": (-0.022154e-3, {"chamfer": 0.0}), "G8": (-0.027528e-3, {"deform": "bulge", "deform_size": 5e-6})}
LINEARITY_FITS_MM = (0.002, 0.005, 0.01, 0.02, 0.03, 0.04, 0.05, 0.07, 0.1)


def aligned(task: Task) -> Task:
    return replace(task, max_offset=0.0, max_tilt_deg=0.0)


def _push(n: int, step: float):
    action = torch.zeros(n, 6)
    action[:, 2] = -step

    def policy(td: TensorDictBase) -> TensorDictBase:
        td.set("action", action.clone())
        return td

    return policy


def measure(tasks: Sequence[Task], config: SimConfig | None = None, step: float = DESCENT) -> list[dict]:
    """One straight aligned descent per task (``step`` m per control step); the evaluation's numbers.

    Tasks of one geometry share a batch. Per task: ``interference_force_n`` (``run_episodes``: mean raw
    F'_z at 1.5–4 mm true depth; None if the descent never got there), ``success``, ``failure``
    (:data:`FAILURE_CODES` name), ``steps``, ``max_fz_n`` (mean-filtered F_P,z max) and ``raw_max_fz_n``.
    """
    config = config or SimConfig()
    tasks = [aligned(t) for t in tasks]
    out: list[dict | None] = [None] * len(tasks)
    by_geo: dict[tuple, list[int]] = {}
    for i, t in enumerate(tasks):
        by_geo.setdefault(t.geometry_key, []).append(i)
    for idx in by_geo.values():
        ts = [tasks[i] for i in idx]
        n = len(ts)
        base = PegInHoleEnv(ts, num_envs=n, config=config, variation=VariationConfig.none(), seed=0)
        env = TransformedEnv(base, InsertionPointForce.from_env(base))
        recs = run_episodes(env, _push(n, step), list(range(n)), list(range(n)), ts, list(range(n)))
        for i, r in zip(idx, recs):
            out[i] = {"task": r.task, "fit_mm": tasks[i].fit * 1e3, "geometry": dict(tasks[i].geometry),
                      "interference_force_n": r.interference_force, "success": r.success,
                      "failure": "none" if r.success else FAILURE_CODES[r.failure_code], "steps": r.steps,
                      "max_fz_n": r.max_force[2], "raw_max_fz_n": r.raw_max_force[2]}
    return out  # type: ignore[return-value]


# -- calibration ------------------------------------------------------------------------------------
def group_task(name: str, value: float, groups: dict[str, Task]) -> Task:
    """Group ``name`` with its calibrated parameter set to ``value`` (|f| in m, or G8's bulge in m)."""
    t = groups[name]
    if name == "G8":
        return replace(t, geometry={**t.geometry, "deform": "bulge", "deform_size": float(value)})
    return replace(t, fit=-float(value))


def parameter_range(name: str) -> tuple[float, float]:
    return {"G7": NO_CHAMFER_FIT_RANGE, "G8": BULGE_RANGE}.get(name, FIT_RANGE)


def _force(row: dict) -> float:
    f = row["interference_force_n"]
    return float("nan") if f is None or not row["success"] else float(f)


def calibrate(targets: dict[str, float] | None = None, tol: float = 0.01, max_iter: int = 10,
              config: SimConfig | None = None) -> dict:
    """Regula falsi per group on its parameter; all open groups measured together each iteration."""
    targets = dict(TABLE6_FORCE_N if targets is None else targets)
    groups = {t.name: t for t in batch_groups()}
    unknown = sorted(set(targets) - set(TABLE6_FORCE_N))
    if unknown:
        raise ValueError(f"groups={unknown}: expected interference groups among {', '.join(TABLE6_FORCE_N)}")
    for g, v in targets.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"target {g}={v!r} N: expected a force > 0 N")
    if not 0 < tol < TOLERANCE:
        raise ValueError(f"tol={tol!r}: expected a relative error in (0, {TOLERANCE})")
    names = sorted(targets)
    # the range: the force at both ends of each group's parameter range
    ends = measure([group_task(g, v, groups) for g in names for v in parameter_range(g)], config)
    state, model_range = {}, {}
    for k, g in enumerate(names):
        (lo, hi), (r_lo, r_hi) = parameter_range(g), ends[2 * k: 2 * k + 2]
        f_lo, f_hi = _force(r_lo), _force(r_hi)
        unit = "deform_size" if g == "G8" else "|f|"
        model_range[g] = {"parameter": unit, "low_mm": lo * 1e3, "high_mm": hi * 1e3, "force_low_n": f_lo,
                          "force_high_n": f_hi}
        if not (math.isfinite(f_lo) and math.isfinite(f_hi) and f_lo < targets[g] < f_hi):
            raise ValueError(
                f"target {g}={targets[g]:g} N: outside the model's interference-force range "
                f"[{f_lo:.3g}, {f_hi:.3g}] N ({unit} {lo * 1e3:g}–{hi * 1e3:g} mm, straight aligned descent "
                f"at {DESCENT * 1e6:g} µm/step; failures at the ends: {r_lo['failure']}, {r_hi['failure']})")
        state[g] = {"lo": (lo, f_lo), "hi": (hi, f_hi), "side": 0, "best": None, "iterations": 0}
    open_ = list(names)
    while open_:
        trial = {}
        for g in open_:
            s = state[g]
            (a, fa), (b, fb) = s["lo"], s["hi"]
            trial[g] = a + (targets[g] - fa) * (b - a) / (fb - fa)
        rows = measure([group_task(g, trial[g], groups) for g in open_], config)
        still = []
        for g, row in zip(open_, rows):
            s, p, f = state[g], trial[g], _force(row)
            s["iterations"] += 1
            if not math.isfinite(f):
                raise RuntimeError(f"{g}: the descent at parameter {p * 1e3:.5f} mm failed ({row['failure']})")
            err = (f - targets[g]) / targets[g]
            if s["best"] is None or abs(err) < abs(s["best"][2]):
                s["best"] = (p, row, err)
            if abs(err) <= tol or s["iterations"] >= max_iter:
                continue
            # Illinois: halve the stale end's offset so the bracket shrinks from both sides
            if f < targets[g]:
                s["lo"] = (p, f)
                if s["side"] == -1:
                    b, fb = s["hi"]
                    s["hi"] = (b, targets[g] + 0.5 * (fb - targets[g]))
                s["side"] = -1
            else:
                s["hi"] = (p, f)
                if s["side"] == 1:
                    a, fa = s["lo"]
                    s["lo"] = (a, targets[g] - 0.5 * (targets[g] - fa))
                s["side"] = 1
            still.append(g)
        open_ = still
    rows = []
    for g in names:
        p, row, err = state[g]["best"]
        task = group_task(g, p, groups)
        rows.append({
            "group": g, "target_n": targets[g], "parameter": "deform_size_mm" if g == "G8" else "fit_mm",
            "value_mm": p * 1e3 if g == "G8" else -p * 1e3, "fit_mm": task.fit * 1e3, "geometry": dict(task.geometry),
            "measured_n": _force(row), "rel_error": err, "within_tolerance": abs(err) <= TOLERANCE,
            "iterations": state[g]["iterations"], "descent": row,
        })
    return {"groups": rows, "model_range": model_range}


def previous_groups(config: SimConfig | None = None) -> list[dict]:
    tasks = [Task(g, f, None, 0.0, 0.0, geo) for g, (f, geo) in PREVIOUS.items()]
    return [{"group": t.name, "fit_mm": t.fit * 1e3, "geometry": dict(t.geometry), "target_n": TABLE6_FORCE_N[t.name],
             "measured_n": _force(r), "rel_error": (_force(r) - TABLE6_FORCE_N[t.name]) / TABLE6_FORCE_N[t.name],
             "descent": r} for t, r in zip(tasks, measure(tasks, config))]


def linearity(config: SimConfig | None = None) -> dict:
    """Interference force against |f| on the default hole (the physics tests' linear model)."""
    rows = measure([Task(f"f-{f:g}", -f * 1e-3, max_offset=0.0, max_tilt_deg=0.0) for f in LINEARITY_FITS_MM], config)
    x = np.array(LINEARITY_FITS_MM)
    y = np.array([_force(r) for r in rows])
    ok = np.isfinite(y)
    slope, r2 = linear_fit(x[ok], y[ok])
    icpt = float(np.mean(y[ok] - slope * x[ok]))
    return {"abs_fit_mm": x.tolist(), "force_n": y.tolist(), "slope_n_per_mm": slope, "intercept_n": icpt, "r2": r2}


# -- evidence for the F_z rule (fitrl.envs.limits) ---------------------------------------------------
def _press(fits_mm: Sequence[float], offset_mm: float, press_to_n: float) -> list[dict]:
    """Straight descents at an offset with the axial bound lifted to 50 N: centre and bottom-edge depth
    when F'_z first reaches ``press_to_n`` (the rim landing a 5 N bound would stop)."""
    cfg = SimConfig(episode=EpisodeConfig(force_limit=(20.0, 20.0, 50.0, 2.0, 2.0, 2.0)))
    tasks = [Task(f"f{f:+g}", f * 1e-3, max_offset=0.0, max_tilt_deg=0.0) for f in fits_mm]
    n = len(tasks)
    env = PegInHoleEnv(tasks, num_envs=n, config=cfg, variation=VariationConfig.none(), seed=0)
    init = torch.zeros(n, 6)
    init[:, 0] = offset_mm * 1e-3
    td = env.reset(TensorDict({"initial_error": init}, batch_size=[n]))
    radius = 0.5 * cfg.geometry.diameter
    hit: list[dict | None] = [None] * n
    for s in rollout_steps(env, _push(n, DESCENT), td, max_steps=80):
        nxt = s.td["next"]
        fz = nxt["sensor", "wrench_comp"][:, 2].numpy()
        pose = nxt["privileged", "peg_pose"].numpy().astype(np.float64)
        edge = bottom_edge_depth(pose, radius)
        for i in range(n):
            if hit[i] is None and s.live[i] and fz[i] >= press_to_n:
                hit[i] = {"fit_mm": fits_mm[i], "offset_mm": offset_mm, "fz_n": float(fz[i]), "step": s.t + 1,
                          "centre_depth_mm": float(-pose[i, 2] * 1e3), "bottom_edge_depth_mm": float(edge[i] * 1e3)}
        if all(h is not None for h in hit):
            break
    return [h or {"fit_mm": f, "offset_mm": offset_mm, "fz_n": None} for h, f in zip(hit, fits_mm)]


def _failure_step(fit_mm: float, offset_mm: float, window: int) -> dict:
    cfg = SimConfig(episode=EpisodeConfig(force_filter_window=window))
    c = run_physics_check([fit_mm], offset_mm=offset_mm, config=cfg)["cases"][0]
    return {"window": window, "outcome": c["outcome"], "max_axial_force_n": c["max_axial_force_n"],
            "depth_mm": c["depth_mm"]}


def realistic_rule_contrast(trials: int, seed: int = 7) -> dict:
    """G3, G5, G6, G8 from the episode's random starts (±0.3 mm, ±0.5°) under the realistic variation,
    driven by FVFC-CP with a stiff axial channel (``DEFAULT_K_HAT`` with k_F,z = 1e-6 m/N: it stalls only
    at 50 N, so G6's 5.2 N cannot stop it), under the rule and under a strict axial bound."""
    from fitrl.episodes.rollout import evaluate_tasks, zero_policy
    from fitrl.transforms.agent_env import make_agent_env
    from fitrl.transforms.controller import DEFAULT_K_HAT, FVFCController

    k_hat = DEFAULT_K_HAT.clone()
    k_hat[2] = 1e-6
    groups = {t.name: t for t in batch_groups()}
    tasks = [groups[g] for g in ("G3", "G5", "G6", "G8")]
    ep = EpisodeConfig()
    out = {"controller": {"kind": "FVFC-CP", "k_hat": [float(x) for x in k_hat]}, "trials": trials, "seed": seed}
    for label, cfg in (("rule", SimConfig()),
                       ("strict", SimConfig(episode=replace(ep, rim_depth=0.999 * ep.success_depth)))):
        def make_env(ts, n, slots, cfg=cfg):
            return make_agent_env(ts, n, controller=FVFCController(k_hat=k_hat), variation=VariationConfig.realistic(),
                                  config=cfg, task_encoding=False, slot_tasks=slots, seed=seed)

        cells, _ = evaluate_tasks(make_env, lambda env: zero_policy(env.action_spec.shape[-1]), "fvfc-cp", tasks,
                                  trials, seed)
        out[label] = [{"group": c.task, "success_rate": c.success_rate, "failures": c.extra["failures"],
                       "mean_steps": c.mean_steps, "mean_max_fz_n": c.max_force_n[2]} for c in cells]
    return out


def rule_evidence(g6_fit: float, realistic_trials: int = 24) -> dict:
    g6 = Task("G6", g6_fit, max_offset=0.0, max_tilt_deg=0.0)
    speed = []
    for step in (25e-6, 50e-6, 100e-6):
        r = measure([g6], step=step)[0]
        speed.append({"step_um": step * 1e6, "interference_force_n": r["interference_force_n"], "success": r["success"],
                      "failure": r["failure"], "steps": r["steps"]})
    ep = EpisodeConfig()
    strict_cfg = SimConfig(episode=replace(ep, rim_depth=0.999 * ep.success_depth))
    strict, rule = measure([g6], strict_cfg)[0], measure([g6])[0]
    g6_mm = g6_fit * 1e3
    rim = run_physics_check([0.02, -0.02, g6_mm], offset_mm=0.3)["cases"]
    rim_no_chamfer = run_physics_check([0.02, -0.02, g6_mm], offset_mm=0.3,
                                       config=SimConfig(geometry=replace(SimConfig().geometry, chamfer=0.0)))["cases"]
    keep = ("fit_mm", "offset_mm", "outcome", "max_axial_force_n", "depth_mm")
    # the peg's rounded edge riding a sharp (unbroken) hole edge: the rim, though the bottom face is inside
    sharp = run_physics_check([-0.02], config=SimConfig(geometry=replace(
        SimConfig().geometry, chamfer=0.0, hole_edge_break=0.0)))["cases"][0]
    return {
        "rim_depth_mm": ep.rim_depth * 1e3, "g6_fit_mm": g6_mm,
        "speed": speed,
        "g6_strict_axial_bound": {k: strict[k] for k in ("success", "failure", "steps", "max_fz_n", "raw_max_fz_n")},
        "g6_rule": {k: rule[k] for k in ("success", "failure", "steps", "max_fz_n", "raw_max_fz_n",
                                         "interference_force_n")},
        "rim": [{k: c[k] for k in keep} for c in rim],
        "rim_no_chamfer": [{k: c[k] for k in keep} for c in rim_no_chamfer],
        "rim_press_5n": _press([0.02, -0.02, g6_mm], 0.3, 5.0),
        "rim_press_10n": _press([0.02, -0.02, g6_mm], 0.3, 10.0),
        "filter": [_failure_step(-0.02, 0.3, w) for w in (1, ep.force_filter_window)],
        "sharp_hole_edge": {k: sharp[k] for k in keep},
        "realistic": realistic_rule_contrast(realistic_trials) if realistic_trials > 0 else None,
    }


# -- episode geometry (docs/episode_geometry.md) -----------------------------------------------------
#: The paper's fastest mean control steps over successful trials (FVFC-MTRL-PD): Table 5 (T4), Table 4 (T2).
PAPER_FASTEST_STEPS = {"T4": 80.1, "T2": 81.0}
PAPER_PD_T4_MAX_FZ = 0.202  #: N, Table 5 (FVFC-MTRL-PD, clearance T4)
K_FZ_MAX = 3e-5  #: m/N, Table 2's upper bound on k_F,z
PAPER_BEST_REWARD = 23.0  #: Table 3, FVFC-MTRL on E-(4) at 100 % success
CANDIDATE_DEPTHS_MM = tuple(round(3.0 + 0.1 * k, 1) for k in range(13)) + (5.0,)


def episode_geometry() -> dict:
    """Straight aligned descents of T1–T4 (50 µm per step, k_F,z = 0: the fastest any controller of
    Table 2 can go) for candidate success depths H at the default start gap.

    A travel (start gap + H) is consistent with the paper when no mean step count of Tables 4–5 is
    below this minimum for its subtask: the T4 descent (clearance: no contact) in ≤ 80.1 steps and the
    T2 descent (interference: the cup compresses by F_z/k_axial, so it needs a few steps more) in
    ≤ 81.0. The reconstruction is the largest consistent travel; the lower bound is the travel PD's
    80.1 T4 steps cover if every step were slowed by k_F,z·F_z at Table 2's largest k_F,z and PD's
    largest clearance F_z (0.202 N).
    """
    ep = EpisodeConfig()
    subtasks = decompose_fit_range(FitRange())
    cands = []
    for h in CANDIDATE_DEPTHS_MM:
        e = replace(ep, success_depth=h * 1e-3)
        rows = measure(subtasks, SimConfig(episode=e))
        steps = {t.name: r["steps"] for t, r in zip(subtasks, rows)}
        ok = all(r["success"] for r in rows) and all(steps[k] <= v for k, v in PAPER_FASTEST_STEPS.items())
        cands.append({"success_depth_mm": h, "travel_mm": e.travel * 1e3, "min_steps": e.min_steps(DESCENT),
                      "steps": steps, "all_success": all(r["success"] for r in rows), "consistent": ok,
                      "clearance_reward_max": ep.success_reward + ep.k_insert_per_mm * h
                      - ep.step_penalty * steps["T4"]})
    good = [c for c in cands if c["consistent"]]
    best = max(good, key=lambda c: c["travel_mm"]) if good else None
    low = PAPER_FASTEST_STEPS["T4"] * (DESCENT - K_FZ_MAX * PAPER_PD_T4_MAX_FZ) * 1e3
    return {
        "paper": {"fastest_mean_steps": PAPER_FASTEST_STEPS, "pd_t4_max_fz_n": PAPER_PD_T4_MAX_FZ,
                  "k_fz_max_m_per_n": K_FZ_MAX, "best_reward": PAPER_BEST_REWARD, "t_max": ep.max_steps},
        "descent_um_per_step": DESCENT * 1e6, "start_gap_mm": ep.start_gap * 1e3,
        "travel_upper_bound_t4_mm": PAPER_FASTEST_STEPS["T4"] * DESCENT * 1e3,
        "travel_lower_bound_mm": low,
        "candidates": cands,
        "reconstructed": None if best is None else {"success_depth_mm": best["success_depth_mm"],
                                                    "travel_mm": best["travel_mm"], "min_steps": best["min_steps"],
                                                    "steps": best["steps"]},
        "default": {"success_depth_mm": ep.success_depth * 1e3, "start_gap_mm": ep.start_gap * 1e3,
                    "travel_mm": ep.travel * 1e3, "min_steps": ep.min_steps(DESCENT)},
        "default_matches": best is not None and abs(best["success_depth_mm"] - ep.success_depth * 1e3) < 1e-9,
    }


def run(groups: Sequence[str] | None = None, targets: dict[str, float] | None = None, tol: float = 0.01,
        evidence: bool = True, realistic_trials: int = 24) -> dict:
    t0 = time.perf_counter()
    tg = dict(TABLE6_FORCE_N)
    if groups is not None:
        unknown = sorted(set(groups) - set(TABLE6_FORCE_N))
        if unknown:
            raise ValueError(f"--groups {','.join(unknown)}: expected names among {', '.join(TABLE6_FORCE_N)}")
        tg = {g: tg[g] for g in groups}
    tg.update(targets or {})
    cal = calibrate(tg, tol=tol)
    committed = {t.name: t for t in batch_groups()}
    for row in cal["groups"]:
        t = committed[row["group"]]
        row["batch_groups"] = {"fit_mm": t.fit * 1e3, "geometry": dict(t.geometry)}
    out = {"paper_table6_n": TABLE6_FORCE_N, "tolerance": TOLERANCE, "search_tol": tol,
           "descent_um_per_step": DESCENT * 1e6, "band_mm": [1.5, 4.0], **cal,
           "previous": previous_groups(), "linearity": linearity()}
    # what batch_groups() now gives, measured (the values the evaluation runs)
    now = measure([committed[g] for g in TABLE6_FORCE_N])
    out["batch_groups_now"] = [{"group": r["task"], "fit_mm": r["fit_mm"], "geometry": r["geometry"],
                                "measured_n": _force(r), "target_n": TABLE6_FORCE_N[r["task"]],
                                "rel_error": (_force(r) - TABLE6_FORCE_N[r["task"]]) / TABLE6_FORCE_N[r["task"]],
                                "success": r["success"], "steps": r["steps"]} for r in now]
    if evidence:
        out["rule_evidence"] = rule_evidence(committed["G6"].fit, realistic_trials)
        out["episode_geometry"] = episode_geometry()
    out["wall_s"] = time.perf_counter() - t0
    return out


def _targets(items: Sequence[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, _, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise SystemExit(f"--target {item!r}: expected GROUP=NEWTONS, e.g. G6=5.18") from None
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--groups", default=None, help="comma-separated subset of G3..G8 (default: all)")
    p.add_argument("--target", action="append", default=[], help="override a target force, GROUP=NEWTONS")
    p.add_argument("--tol", type=float, default=0.01, help="relative error the search stops at")
    p.add_argument("--no-evidence", action="store_true", help="skip the rule and episode-geometry evidence")
    p.add_argument("--realistic-trials", type=int, default=24,
                   help="episodes per group of the realistic rule-vs-strict contrast (0: skip)")
    p.add_argument("--result", default=str(RESULT), help="output JSON ('-': print only)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    groups = [g.strip() for g in args.groups.split(",")] if args.groups else None
    try:
        if args.realistic_trials < 0:
            raise ValueError(f"--realistic-trials={args.realistic_trials}: expected an integer >= 0")
        out = run(groups, _targets(args.target), args.tol, evidence=not args.no_evidence,
                  realistic_trials=args.realistic_trials)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    write_and_print(args.result, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
