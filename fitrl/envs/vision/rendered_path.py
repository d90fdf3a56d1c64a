"""Rendered path: teach-in references and :class:`RenderedVision`, which renders, extracts and returns V_P (Eq. 6).

:func:`camera_references` renders 3 image pairs once per mesh/camera set (the hole without the peg
at fit amounts ∓``HOLE_SIZE_REF``, the peg at the nominal pose) and caches the references.
:class:`RenderedVision` renders both cameras (:mod:`fitrl.envs.vision.render`), extracts each image
(:mod:`fitrl.envs.vision.detect`) and returns V_P like
:class:`fitrl.envs.vision.projection.AnalyticVision`.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from fitrl.envs.config import CameraConfig
from fitrl.envs.vision.camera import camera_pair, check_scale
from fitrl.envs.vision.detect import (HOLE_SIZE_REF, REFERENCE_HEIGHT, CameraReference, extract_camera,
                                      hole_reference)
from fitrl.envs.vision.render import _fingerprint, render_pair, set_peg_pose

_REFERENCES: dict[tuple, tuple] = {}


def _reference_model(model: mujoco.MjModel, fit: float) -> mujoco.MjModel:
    """A copy with the hole at fit amount ``fit`` (each side body shifted by apothem·f/d along its
    outward normal, as :func:`fitrl.envs.model_builder.set_fit_amount`; no form error)."""
    m = copy.deepcopy(model)
    ids = [i for i in range(m.nbody) if m.body(i).name.startswith("side")]
    verts = []
    for i in ids:  # the side's normal and apothem from its top-face box (centred on the side, yawed)
        gid = int(m.body_geomadr[i]) + 1
        q = m.geom_quat[gid]
        yaw = 2.0 * np.arctan2(q[3], q[0])
        verts.append((np.array([np.cos(yaw), np.sin(yaw)]), m.geom_pos[gid, :2]))
    peg_gid = int(m.body_geomadr[m.body("peg").id])
    mesh = int(m.geom_dataid[peg_gid])
    mv = m.mesh_vert[m.mesh_vertadr[mesh]:m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]].astype(np.float64)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.geom_quat[peg_gid])
    pv = (mv @ rot.reshape(3, 3).T + m.geom_pos[peg_gid])[:, :2]  # mesh frame → peg body frame
    diameter = 2.0 * float(np.max(np.linalg.norm(pv, axis=1)))
    for i, (n, _) in zip(ids, verts):
        apothem = float(np.max(pv @ n))
        m.body_pos[i, :2] = n * apothem * fit / diameter
        m.body_pos[i, 2] = 0.0
    return m


def camera_references(model: mujoco.MjModel, cfg: CameraConfig) -> tuple[CameraReference, CameraReference]:
    """Teach-in references of both cameras (3 render pairs once per mesh/camera set, cached): the
    hole without the peg at fit amounts ∓``HOLE_SIZE_REF``, the peg at the nominal pose."""
    key = (_fingerprint(model), cfg.width, cfg.height)
    if key not in _REFERENCES:
        cams = camera_pair(cfg, model)
        holes = []
        for fit in (-HOLE_SIZE_REF, HOLE_SIZE_REF):
            m = _reference_model(model, fit)
            d = mujoco.MjData(m)
            set_peg_pose(m, d, np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0]))  # out of view
            holes.append(render_pair(m, d, cfg))
        m = _reference_model(model, 0.0)
        d = mujoco.MjData(m)
        set_peg_pose(m, d, np.array([0.0, 0.0, REFERENCE_HEIGHT, 0.0, 0.0, 0.0]))
        refs = []
        for c, (img, cam) in enumerate(zip(render_pair(m, d, cfg), cams)):
            det = extract_camera(img, cam, None)
            if not det.valid:
                raise RuntimeError(f"vision teach-in failed for {cam.name}: {det.reason}")
            top_lo, band0, prof_lo = hole_reference(holes[0][c])
            top_hi, band0, prof_hi = hole_reference(holes[1][c], band0 + 2)  # one band for both sizes
            _, _, prof_lo = hole_reference(holes[0][c], band0)
            u_c, _, _ = cam.project(np.array([0.0, 0.0, REFERENCE_HEIGHT]))
            refs.append(CameraReference(det.u_mid, det.lean_peg, 0.5 * (top_lo + top_hi), band0, prof_lo, prof_hi,
                                        float(u_c)))
        _REFERENCES[key] = tuple(refs)
    return _REFERENCES[key]


class RenderedVision:
    """Rendered path: render both cameras, extract, return V_P like :class:`AnalyticVision`.

    Examples:
        >>> from fitrl.envs.config import SimConfig
        >>> from fitrl.envs.model_builder import build_cell
        >>> cfg = SimConfig()
        >>> model = build_cell(cfg).model
        >>> data = mujoco.MjData(model)
        >>> set_peg_pose(model, data, np.array([1e-4, 0.0, 5e-4, 0.0, 0.0, 0.0]))  # 0.1 mm off in x, above the hole
        >>> feats, valid, dets, imgs = RenderedVision(cfg.camera).features(model, data)
        >>> valid.tolist(), imgs[0].shape, bool(abs(feats[0] + 10.0) < 1.0)       # e_x ≈ −10 px at 100 px/mm
        ([True, True], (480, 1280, 3), True)
    """

    def __init__(self, cfg: CameraConfig, max_shift: int = 12) -> None:
        check_scale(cfg.scale_px_per_mm)
        self.cfg = cfg
        self.max_shift = int(max_shift)

    def features(self, model: mujoco.MjModel, data: mujoco.MjData):
        """(features [4], valid [2], detections (cam1, cam2), images (cam1, cam2))."""
        imgs = render_pair(model, data, self.cfg)
        refs = camera_references(model, self.cfg)
        cams = camera_pair(self.cfg, model)
        feats = np.zeros(4)
        valid = np.zeros(2, dtype=bool)
        dets = []
        for c, (img, cam, ref) in enumerate(zip(imgs, cams, refs)):
            det = extract_camera(img, cam, ref, self.max_shift)
            dets.append(det)
            if det.valid:
                ip, ia = cam.feature_index
                feats[ip], feats[ia] = det.e_px, det.e_deg
                valid[c] = True
        return feats, valid, tuple(dets), imgs


def rendered_features(model: mujoco.MjModel, data: mujoco.MjData, cfg: CameraConfig):
    """Convenience: ``RenderedVision(cfg).features(model, data)``."""
    return RenderedVision(cfg).features(model, data)


__all__ = ["camera_references", "RenderedVision", "rendered_features"]
