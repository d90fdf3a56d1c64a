"""Analytic path: V_P (docs/method.md §3.3, Eq. 6) by pinhole projection of the peg's and the hole's edge points.

:class:`AnalyticVision` projects the peg centre (the bottom centre, or the peg axis at the hole-mouth
plane once the bottom is occluded), the hole-mouth centre and both axis directions from the pose,
vectorised over N, with a per-camera visibility test; no rendering. The noise, dropout and bias live
in :class:`fitrl.transforms.vision.VisionFeatures`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from fitrl.envs.config import GeometryConfig, SimConfig
from fitrl.envs.geometry import Polygon, make_cross_section
from fitrl.envs.kinematics import rot_xyz
from fitrl.envs.vision.camera import PinholeCamera, camera_pair

@dataclass
class VisionResult:
    """Features of N poses. ``features`` [N, 4] (px, px, °, °; 0 where a camera is not valid),
    ``valid`` [N, 2] per camera (cam1 → e_x, e_β; cam2 → e_y, e_α), ``bottom_visible`` [N, 2] (False
    once the peg bottom is below the hole mouth: the features come from the visible silhouette),
    ``edge_px`` [N, 2] visible side-edge length, and image points for drawing."""

    features: np.ndarray
    valid: np.ndarray
    bottom_visible: np.ndarray
    edge_px: np.ndarray
    peg_point: np.ndarray = field(default=None)  # [N, 2, 2] (u, v) of the peg centre per camera
    hole_point: np.ndarray = field(default=None)  # [N, 2, 2]


class AnalyticVision:
    """Pinhole projection of the peg's and the hole's edge points (no rendering).

    Args:
        cameras: (cam1, cam2) pinholes (:func:`camera_pair`).
        polygon: the peg cross-section (for the silhouette extent, used only for the visibility test).
        peg_height: peg length (m), for the visible part of an inserted peg.
        margin_px: the silhouette and the evaluated edge point must lie this far inside the image.
        min_edge_px: shortest visible side edge that still gives an angle.
    """

    def __init__(self, cameras: Sequence[PinholeCamera], polygon: Polygon, peg_height: float, margin_px: float = 4.0,
                 min_edge_px: float = 20.0) -> None:
        self.cameras = tuple(cameras)
        if len(self.cameras) != 2:
            raise ValueError("need two cameras (cam1, cam2)")
        self.polygon = polygon
        self.peg_height = float(peg_height)
        self.margin_px = float(margin_px)
        self.min_edge_px = float(min_edge_px)
        v2 = polygon.vertices
        self._local = np.concatenate([np.column_stack([v2, np.zeros(len(v2))]),
                                      np.column_stack([v2, np.full(len(v2), self.peg_height)])])  # [2k, 3]
        # both cameras stacked, so one pass projects every point into both images
        cams = self.cameras
        self._pos = np.stack([c.pos for c in cams])[:, None, None, :]  # [2, 1, 1, 3]
        self._axes = np.stack([c.axes for c in cams])  # [2, 3, 3]
        self._f = np.array([c.f_px for c in cams])[:, None, None]
        self._cx = np.array([c.cx for c in cams])[:, None, None]
        self._cy = np.array([c.cy for c in cams])[:, None, None]
        self._width = np.array([c.width for c in cams], dtype=np.float64)[:, None]
        self._height = np.array([c.height for c in cams], dtype=np.float64)[:, None]
        self._sign = np.array([c.angle_sign for c in cams])[:, None]
        # V_P columns: cam c's pixel feature (e_x, e_y) and angle feature (e_β, e_α)
        self._px_cols = [c.feature_index[0] for c in cams]
        self._ang_cols = [c.feature_index[1] for c in cams]
        # the hole-mouth centre and a point 1 mm up its axis, per camera: fixed in the world
        hole = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1e-3]])
        proj = [c.project(hole) for c in cams]
        self._u_h = np.array([u[0] for u, _, _ in proj])[:, None]
        self._v_h = np.array([v[0] for _, v, _ in proj])[:, None]
        self._lean_hole = np.array([np.arctan2(u[1] - u[0], v[0] - v[1]) for u, v, _ in proj])[:, None]

    def project_both(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points ``[N, K, 3]`` → (u, v), each ``[2, N, K]`` (cam1, cam2), as
        :meth:`PinholeCamera.project` gives them camera by camera."""
        p = np.matmul(points[None] - self._pos, self._axes[:, None])  # [2, N, K, 3] in camera axes
        depth = -p[..., 2]
        return self._cx + self._f * p[..., 0] / depth, self._cy - self._f * p[..., 1] / depth

    @classmethod
    def from_config(cls, cfg: SimConfig, model: mujoco.MjModel | None = None, **kw) -> "AnalyticVision":
        g: GeometryConfig = cfg.geometry
        poly = make_cross_section(g.shape, g.diameter, g.round_sides)
        return cls(camera_pair(cfg.camera, model), poly, g.peg_height, **kw)

    def features(self, pose: np.ndarray) -> VisionResult:
        """V_P of peg-bottom poses ``[N, 6]`` (x, y, z, α, β, γ rel. to the hole-mouth centre; m, rad)."""
        pose = np.atleast_2d(np.asarray(pose, dtype=np.float64))
        if pose.shape[-1] != 6:
            raise ValueError(f"pose must have shape [N, 6], got {pose.shape}")
        n = pose.shape[0]
        finite = np.all(np.isfinite(pose), axis=1)
        pose = np.where(finite[:, None], pose, 0.0)
        r = rot_xyz(pose[:, 3:6])
        axis = r[:, :, 2]
        bottom = pose[:, :3]
        above = bottom[:, 2] > 0.0
        t = np.where(above, 0.0, -bottom[:, 2] / np.maximum(axis[:, 2], 1e-9))
        point = bottom + t[:, None] * axis  # bottom centre, or the axis at the hole-mouth plane
        # every point either camera needs, projected in one pass per camera: [N, 3 + 2k, 3] =
        # peg centre, 1 mm up its axis, the top centre, the cross-section corners at bottom and top
        pts = np.concatenate([point[:, None], (point + 1e-3 * axis)[:, None],
                              (bottom + self.peg_height * axis)[:, None],
                              bottom[:, None, :] + np.einsum("nij,kj->nki", r, self._local)], axis=1)
        u, v = self.project_both(pts)  # [2, N, K]
        u_p, v_p = u[:, :, 0], v[:, :, 0]
        lean_peg = np.arctan2(u[:, :, 1] - u_p, v_p - v[:, :, 1])  # + = the axis leans to the image right going up
        edge = v_p - np.maximum(v[:, :, 2], 0.0)  # [2, N] visible side-edge length
        u_c = u[:, :, 3:]
        m = self.margin_px
        valid = (finite & (u_c.min(axis=2) >= m) & (u_c.max(axis=2) <= self._width - m)
                 & (v_p >= m) & (v_p <= self._height - m) & (edge >= self.min_edge_px))  # [2, N]
        feats = np.empty((n, 4))  # 0 where the camera is not valid
        feats[:, self._px_cols] = np.where(valid, self._u_h - u_p, 0.0).T
        feats[:, self._ang_cols] = np.where(valid, self._sign * np.degrees(self._lean_hole - lean_peg), 0.0).T
        peg_pt = np.stack([u_p, v_p], axis=-1).transpose(1, 0, 2)  # [N, 2 cams, (u, v)]
        hole_pt = np.broadcast_to(np.concatenate([self._u_h, self._v_h], axis=1), (n, 2, 2)).copy()
        valid, edge = valid.T.copy(), edge.T.copy()
        return VisionResult(feats, valid, np.stack([above, above], axis=1) & finite[:, None], edge, peg_pt, hole_pt)


def analytic_features(pose: np.ndarray, cfg: SimConfig | None = None) -> VisionResult:
    """Convenience: :class:`AnalyticVision` for ``cfg`` (default :class:`SimConfig`)."""
    return AnalyticVision.from_config(cfg or SimConfig()).features(pose)


__all__ = ["VisionResult", "AnalyticVision", "analytic_features"]
