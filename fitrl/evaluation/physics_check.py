"""``fitrl physics``: validate the contact model with straight descents (one batch, one case per env).

Per case: mean axial force F'_z between 1.5 and 4 mm depth, max lateral force ‖(F_x, F_y)‖, max
|moment| component (sensor frame), depth reached, outcome; for the interference cases, a linear fit of
axial force against |f| (slope N/mm, R²). Added keys: the peak axial force of the whole descent (the
entry peak a controller must stay under: docs/simulator.md, "Hole and peg construction") and the edge
geometry the case ran with (the hole chamfer and the peg/hole edge breaks, ``GeometryConfig``). JSON contract::

    {"cases": [{"fit_mm", "offset_mm", "tilt_deg", "axial_force_n", "max_lateral_force_n",
                "max_moment_nm", "depth_mm", "outcome", "max_axial_force_n", "chamfer_mm",
                "peg_edge_break_mm", "hole_edge_break_mm"}, ...], "fit": {"slope_n_per_mm", "r2"}}

A start is refused before any simulation when its peg bottom lies outside the episode's vision
limits (|V_P| of Table 2: 60 px = 0.6 mm at 100 px/mm, 5°): such an episode fails at its first step
and gives no contact measurement (:func:`check_start`).

Examples:
    >>> out = run_physics_check([0.02], offset_mm=0.0)
    >>> out["cases"][0]["outcome"]
    'success'
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Sequence

import numpy as np
import torch
from tensordict import TensorDict

from fitrl.common.io import json_safe
from fitrl.envs.config import SimConfig
from fitrl.envs.kinematics import peg_bottom_pose
from fitrl.envs.peg_env import FAILURE_CODES, PegInHoleEnv
from fitrl.envs.tasks import Task
from fitrl.envs.variation import VariationConfig
from fitrl.episodes import rollout_steps

OUTCOMES = ("success", "stalled", "force_limit", "vision_limit", "timeout", "physics_fault")
STALL_WINDOW = 20  # steps
STALL_PROGRESS = 10e-6  # m over the window


def run_descent(
    fits_mm: Sequence[float],
    offset_mm: float = 0.0,
    tilt_deg: float = 0.0,
    step_m: float = -5e-5,
    config: SimConfig | None = None,
    variation: VariationConfig | None = None,
    seed: int = 0,
) -> dict:
    """Drive a straight descent for each fit amount (mm); returns per-step traces ``[T, N, ...]``."""
    fits = [float(f) * 1e-3 for f in fits_mm]
    tasks = [Task(f"f{f * 1e3:+.4f}", f, max_offset=0.0, max_tilt_deg=0.0) for f in fits]
    n = len(tasks)
    env = PegInHoleEnv(tasks, num_envs=n, config=config, variation=variation or VariationConfig.none(), seed=seed)
    init = torch.zeros(n, 6)
    init[:, 0] = offset_mm * 1e-3
    init[:, 4] = math.radians(tilt_deg)
    td = env.reset(TensorDict({"initial_error": init}, batch_size=[n]))
    action = torch.zeros(n, 6)
    action[:, 2] = step_m
    wrench, depth, codes = [], [], torch.zeros(n, dtype=torch.int64)
    for s in rollout_steps(env, lambda td: td.set("action", action), td):
        nxt, done, ended = s.td["next"], torch.from_numpy(~s.live), torch.from_numpy(s.ended)
        w = nxt["sensor", "wrench_comp"].clone()
        w[done] = float("nan")
        d = nxt["privileged", "depth"].squeeze(-1).clone()
        d[done] = float("nan")
        wrench.append(w)
        depth.append(d)
        codes[ended] = nxt["info", "failure_code"].squeeze(-1)[ended]
        codes[ended & nxt["info", "success"].squeeze(-1)] = -1
    return {"fits": fits, "wrench": torch.stack(wrench).numpy(), "depth": torch.stack(depth).numpy(),
            "codes": codes.numpy(), "env": env}


def _outcome(code: int, depth_trace: np.ndarray) -> str:
    if code == -1:
        return "success"
    name = FAILURE_CODES[int(code)]
    if name == "timeout":
        d = depth_trace[~np.isnan(depth_trace)]
        if len(d) > STALL_WINDOW and d[-1] - d[-STALL_WINDOW - 1] < STALL_PROGRESS:
            return "stalled"
    return name if name != "none" else "timeout"


def linear_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares slope of y on x and its R²."""
    if len(x) < 2:
        return float("nan"), float("nan")
    a, b = np.polyfit(x, y, 1)
    pred = a * x + b
    ss_res, ss_tot = float(np.sum((y - pred) ** 2)), float(np.sum((y - np.mean(y)) ** 2))
    return float(a), (1.0 - ss_res / ss_tot) if ss_tot > 0 else float("nan")


def descent_config(chamfer_mm: float | None = None, edge_break_mm: float | None = None,
                   peg_edge_break_mm: float | None = None, hole_edge_break_mm: float | None = None,
                   base: SimConfig | None = None) -> SimConfig:
    """``base`` (default :class:`SimConfig`) with the hole chamfer and edge breaks given in mm.

    ``edge_break_mm`` sets both breaks; ``peg_edge_break_mm`` / ``hole_edge_break_mm`` override one.
    ``GeometryConfig`` validates the values (ValueError naming the value and the allowed range).
    """
    base = base or SimConfig()
    g = {}
    if chamfer_mm is not None:
        g["chamfer"] = float(chamfer_mm) * 1e-3
    for key, value in (("peg_edge_break", edge_break_mm), ("hole_edge_break", edge_break_mm),
                       ("peg_edge_break", peg_edge_break_mm), ("hole_edge_break", hole_edge_break_mm)):
        if value is not None:
            g[key] = float(value) * 1e-3
    return replace(base, geometry=replace(base.geometry, **g)) if g else base


def start_limits(config: SimConfig | None = None) -> tuple[float, float]:
    """(largest |lateral offset| of the peg bottom in mm, largest |tilt| in degrees) a descent may start from.

    Both are the episode's vision limits (Table 2 |V_P| bounds at the camera scale): beyond them the
    episode fails at its first step, so the descent measures nothing.
    """
    cfg = config or SimConfig()
    lim = cfg.episode.vision_limit
    return float(lim[0]) / cfg.camera.scale_px_per_mm, float(lim[3])


def check_start(offset_mm: float, tilt_deg: float, config: SimConfig | None = None,
                names: tuple[str, str] = ("offset_mm", "tilt_deg")) -> None:
    """Refuse a start outside :func:`start_limits` (ValueError naming the value and the range)."""
    max_off, max_tilt = start_limits(config)
    for name, value, limit, unit in ((names[0], offset_mm, max_off, "mm"), (names[1], tilt_deg, max_tilt, "deg")):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and abs(value) < limit):
            raise ValueError(f"{name}={value!r}: expected a number in (-{limit:g}, {limit:g}) {unit} "
                             "(the episode's vision limit: beyond it the descent fails before any contact)")
    cfg = config or SimConfig()
    q = np.array([[offset_mm * 1e-3, 0.0, 0.0, 0.0, math.radians(tilt_deg), 0.0]])
    x = float(peg_bottom_pose(q, cfg.geometry.peg_height, cfg.geometry.peg_height)[0, 0]) * 1e3
    if not abs(x) < max_off:
        raise ValueError(f"{names[0]}={offset_mm!r} with {names[1]}={tilt_deg!r} puts the peg bottom {x:.4g} mm "
                         f"off the hole axis: expected (-{max_off:g}, {max_off:g}) mm (the episode's vision limit)")


def run_physics_check(fits_mm: Sequence[float], offset_mm: float = 0.0, tilt_deg: float = 0.0,
                      config: SimConfig | None = None) -> dict:
    if len(fits_mm) == 0:
        raise ValueError("fits_mm=[]: expected at least one fit amount")
    cfg = config or SimConfig()
    check_start(offset_mm, tilt_deg, cfg)
    r = run_descent(fits_mm, offset_mm, tilt_deg, config=cfg)
    g = cfg.geometry
    cases = []
    for i, f in enumerate(r["fits"]):
        w, d = r["wrench"][:, i], r["depth"][:, i]
        band = (d > 1.5e-3) & (d < 4e-3)
        axial = float(np.nanmean(w[band, 2])) if band.any() else float("nan")
        lat = float(np.nanmax(np.hypot(w[:, 0], w[:, 1])))
        mom = float(np.nanmax(np.abs(w[:, 3:6])))
        cases.append({
            "fit_mm": f * 1e3, "offset_mm": float(offset_mm), "tilt_deg": float(tilt_deg),
            "axial_force_n": axial, "max_lateral_force_n": lat, "max_moment_nm": mom,
            "depth_mm": float(np.nanmax(d) * 1e3), "outcome": _outcome(int(r["codes"][i]), d),
            "max_axial_force_n": float(np.nanmax(w[:, 2])), "chamfer_mm": g.chamfer * 1e3,
            "peg_edge_break_mm": g.peg_edge_break * 1e3, "hole_edge_break_mm": g.hole_edge_break * 1e3,
        })
    for c, f_mm in zip(cases, fits_mm):
        c["fit_mm"] = float(f_mm)
    inter = [c for c in cases if c["fit_mm"] < 0 and np.isfinite(c["axial_force_n"])]
    slope, r2 = linear_fit(np.array([-c["fit_mm"] for c in inter]), np.array([c["axial_force_n"] for c in inter]))
    return json_safe({"cases": cases, "fit": {"slope_n_per_mm": slope, "r2": r2}})


def format_table(result: dict) -> str:
    head = (f"{'fit mm':>8} {'offset':>7} {'tilt':>5} {'F_axial N':>10} {'F_ax peak':>10} {'F_lat max':>10} "
            f"{'M max Nm':>9} {'depth mm':>9}  outcome")
    rows = []
    if result["cases"] and "chamfer_mm" in result["cases"][0]:
        c0 = result["cases"][0]
        hole = (f"chamfer {c0['chamfer_mm']:.3f} mm" if c0["chamfer_mm"] > 0
                else f"no chamfer, edge break {c0['hole_edge_break_mm']:.3f} mm")
        rows.append(f"hole: {hole};  peg bottom edge break {c0['peg_edge_break_mm']:.3f} mm")
    rows += [head, "-" * len(head)]
    for c in result["cases"]:
        ax = float("nan") if c["axial_force_n"] is None else c["axial_force_n"]
        peak = float("nan") if c.get("max_axial_force_n") is None else c["max_axial_force_n"]
        rows.append(f"{c['fit_mm']:>8.4f} {c['offset_mm']:>7.3f} {c['tilt_deg']:>5.2f} {ax:>10.3f} {peak:>10.3f} "
                    f"{c['max_lateral_force_n']:>10.4f} {c['max_moment_nm']:>9.4f} {c['depth_mm']:>9.3f}  "
                    f"{c['outcome']}")
    fit = result["fit"]
    if fit["slope_n_per_mm"] is not None:
        rows.append(f"interference: axial force = {fit['slope_n_per_mm']:.1f} N/mm · |f| + c,  R² = {fit['r2']:.4f}")
    return "\n".join(rows)
