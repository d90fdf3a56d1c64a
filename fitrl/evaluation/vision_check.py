"""``fitrl vision-check``: the rendered vision path against the analytic one at random peg poses.

Puts the peg at random poses (uniform ±0.3 mm in x, y, ±0.5° in α, β, γ, peg-bottom height from
1 mm above the hole mouth to 1.5 mm inside it) in a cell whose hole has a random fit amount in
[−0.04, +0.04] mm, renders both cameras, extracts V_P (:mod:`fitrl.envs.vision`) and compares it
with the analytic projection of the same pose. Poses inside the hole are not physically reachable
at the larger offsets (the peg would intersect the wall). That does not matter here: below the
mouth the wall hides the peg, and only the silhouette above the mouth is measured.

Reported (JSON): ``detection_rate`` (rendered detections / camera views where the analytic path
is valid), ``median_px``, ``p95_px`` (|Δe_x|, |Δe_y| pooled), ``median_deg``, ``p95_deg`` (|Δe_α|,
|Δe_β| pooled), Δ = rendered − analytic. It also reports the same split into above-mouth and
occluded poses, the analytic path against the env's ground truth, and timings.

Examples:
    >>> r = run_vision_check(poses=2, seed=0)
    >>> r["detection_rate"] >= 0.8
    True
"""

from __future__ import annotations

import os
import time

import cv2
import mujoco
import numpy as np

from fitrl.envs.config import SimConfig
from fitrl.envs.model_builder import build_cell, set_fit_amount
from fitrl.envs.vision import AnalyticVision, RenderedVision, annotate, camera_pair, camera_references, set_peg_pose


def sample_poses(n: int, rng: np.random.Generator, max_offset: float = 0.3e-3, max_tilt_deg: float = 0.5,
                 z_range: tuple[float, float] = (-1.5e-3, 1.0e-3)) -> np.ndarray:
    """Random peg-bottom poses ``[n, 6]`` (m, rad)."""
    xy = rng.uniform(-max_offset, max_offset, (n, 2))
    z = rng.uniform(z_range[0], z_range[1], (n, 1))
    ang = np.radians(rng.uniform(-max_tilt_deg, max_tilt_deg, (n, 3)))
    return np.concatenate([xy, z, ang], axis=1)


def _stats(x: np.ndarray) -> tuple[float, float, float]:
    if len(x) == 0:
        return float("nan"), float("nan"), float("nan")
    return float(np.median(x)), float(np.percentile(x, 95)), float(np.max(x))


def run_vision_check(poses: int = 40, seed: int = 0, out_dir: str | None = None,
                     config: SimConfig | None = None, fit_range: tuple[float, float] = (-0.04e-3, 0.04e-3)) -> dict:
    """Rendered vs analytic V_P at ``poses`` random poses; see the module doc for the keys."""
    if int(poses) < 1:
        raise ValueError(f"--poses must be >= 1, got {poses}")
    cfg = config or SimConfig()
    cell = build_cell(cfg)
    model = cell.model
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    pose = sample_poses(int(poses), rng)
    fits = rng.uniform(fit_range[0], fit_range[1], int(poses))
    analytic = AnalyticVision.from_config(cfg, model)
    rendered = RenderedVision(cfg.camera)
    cams = camera_pair(cfg.camera, model)
    t0 = time.perf_counter()
    camera_references(model, cfg.camera)  # teach-in (4 renders), timed apart
    t_teach = time.perf_counter() - t0
    ares = analytic.features(pose)
    s = cfg.camera.scale_px_per_mm * 1e3
    gt = np.stack([-pose[:, 0] * s, -pose[:, 1] * s, -np.degrees(pose[:, 3]), -np.degrees(pose[:, 4])], axis=1)
    feats = np.zeros((len(pose), 4))
    valid = np.zeros((len(pose), 2), dtype=bool)
    t_total = 0.0
    saved: list[str] = []
    want = {"above": True, "inserted": True} if out_dir else {}
    for i in range(len(pose)):
        set_fit_amount(model, cell, float(fits[i]))
        set_peg_pose(model, data, pose[i])
        t = time.perf_counter()
        feats[i], valid[i], dets, imgs = rendered.features(model, data)
        t_total += time.perf_counter() - t
        kind = "above" if pose[i, 2] > 0 else "inserted"
        if want.get(kind):
            want[kind] = False
            os.makedirs(out_dir, exist_ok=True)
            for c, (img, det, cam) in enumerate(zip(imgs, dets, cams)):
                path = os.path.join(out_dir, f"vision_{kind}_{cam.name}.png")
                cv2.imwrite(path, annotate(img, det, cam, tuple(ares.peg_point[i, c]))[:, :, ::-1])
                saved.append(path)
    both = valid & ares.valid
    dpx, ddeg = [], []
    above = pose[:, 2] > 0
    split = {"above": ([], []), "inserted": ([], [])}
    for c, cam in enumerate(cams):
        ip, ia = cam.feature_index
        for i in np.flatnonzero(both[:, c]):
            a, b = abs(feats[i, ip] - ares.features[i, ip]), abs(feats[i, ia] - ares.features[i, ia])
            dpx.append(a)
            ddeg.append(b)
            key = "above" if above[i] else "inserted"
            split[key][0].append(a)
            split[key][1].append(b)
    n_views = int(ares.valid.sum())
    med_px, p95_px, max_px = _stats(np.array(dpx))
    med_deg, p95_deg, max_deg = _stats(np.array(ddeg))
    up = above[:, None] & ares.valid
    gt_err_px = np.abs(ares.features[:, :2] - gt[:, :2])[up[:, [0, 1]]]
    gt_err_deg = np.abs(ares.features[:, 2:] - gt[:, 2:])[up[:, [1, 0]]]
    result = {
        "poses": int(len(pose)),
        "views": 2 * int(len(pose)),
        "analytic_valid_views": n_views,
        "detected_views": int(both.sum()),
        "detection_rate": float(both.sum() / n_views) if n_views else 0.0,
        "median_px": med_px,
        "p95_px": p95_px,
        "max_px": max_px,
        "median_deg": med_deg,
        "p95_deg": p95_deg,
        "max_deg": max_deg,
        "above_mouth_poses": int(above.sum()),
        "occluded_poses": int((~above).sum()),
    }
    for key, (a, b) in split.items():
        result[f"median_px_{key}"], result[f"p95_px_{key}"], _ = _stats(np.array(a))
        result[f"median_deg_{key}"], result[f"p95_deg_{key}"], _ = _stats(np.array(b))
    result.update({
        "analytic_vs_gt_max_px_above": float(gt_err_px.max()) if gt_err_px.size else float("nan"),
        "analytic_vs_gt_max_deg_above": float(gt_err_deg.max()) if gt_err_deg.size else float("nan"),
        "ms_per_rendered_pair": 1e3 * t_total / len(pose),
        "teach_in_s": t_teach,
        "resolution": [cfg.camera.width, cfg.camera.height],
        "scale_px_per_mm": cfg.camera.scale_px_per_mm,
        "seed": int(seed),
        "images": saved,
    })
    return result


def format_table(r: dict) -> str:
    rows = [
        ("poses (above / occluded)", f"{r['poses']} ({r['above_mouth_poses']} / {r['occluded_poses']})"),
        ("detection rate", f"{r['detection_rate']:.3f} ({r['detected_views']}/{r['analytic_valid_views']} views)"),
        ("|Δe| px  median / p95 / max", f"{r['median_px']:.3f} / {r['p95_px']:.3f} / {r['max_px']:.3f}"),
        ("|Δe| deg median / p95 / max", f"{r['median_deg']:.4f} / {r['p95_deg']:.4f} / {r['max_deg']:.4f}"),
        ("analytic vs truth (above) px / deg",
         f"{r['analytic_vs_gt_max_px_above']:.3f} / {r['analytic_vs_gt_max_deg_above']:.4f}"),
        ("ms per rendered pair", f"{r['ms_per_rendered_pair']:.1f} (teach-in {r['teach_in_s']:.2f} s)"),
    ]
    if r["images"]:
        rows.append(("images", ", ".join(r["images"])))
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)
