"""Camera model: the two side cameras as pinholes, their names and their slots in V_P (docs/method.md §3.3, Eq. 6).

cam1 at −y looks along +y (image right = world +x) and gives e_x and e_β; cam2 at +x looks along −x
(image right = world +y) and gives e_y and e_α (:data:`FEATURE_INDEX`). :class:`PinholeCamera` is
built from a :class:`fitrl.envs.config.CameraConfig` (the placement :mod:`fitrl.envs.model_builder`
uses) or read from a model's camera (:func:`camera_pair`). :func:`check_scale` validates the px/mm
scale, :func:`check_model_camera` that a model was built with the same camera config.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from fitrl.envs.config import CameraConfig

CAMERA_NAMES = ("cam1", "cam2")
#: per camera: (index of its pixel feature, index of its angle feature) in V_P = [e_x, e_y, e_α, e_β]
FEATURE_INDEX = {"cam1": (0, 3), "cam2": (1, 2)}
#: per camera: the world axis its angle feature rotates about (cam1: β about +y, cam2: α about +x)
ANGLE_AXIS = {"cam1": np.array([0.0, 1.0, 0.0]), "cam2": np.array([1.0, 0.0, 0.0])}


def check_scale(scale_px_per_mm: float) -> float:
    s = float(scale_px_per_mm)
    if not np.isfinite(s) or s <= 0:
        raise ValueError(f"camera scale must be a finite value > 0 px/mm, got {scale_px_per_mm!r}")
    return s


@dataclass(frozen=True)
class PinholeCamera:
    """A MuJoCo camera as a pinhole: looks along −z_cam, image right = x_cam, image up = y_cam.

    Continuous pixel coordinates: column u ∈ [0, width) from the left, row v ∈ [0, height) from the
    top (pixel c covers [c, c+1)); the principal point is the image centre.
    """

    name: str
    pos: np.ndarray  # [3] world position
    axes: np.ndarray  # [3, 3] columns = camera x, y, z axes in world
    f_px: float
    width: int
    height: int

    @property
    def cx(self) -> float:
        return 0.5 * self.width

    @property
    def cy(self) -> float:
        return 0.5 * self.height

    @property
    def feature_index(self) -> tuple[int, int]:
        return FEATURE_INDEX[self.name]

    @property
    def angle_sign(self) -> float:
        """+1 where image-CCW is a rotation about −(angle axis) (cam1), −1 otherwise (cam2)."""
        return float(-np.dot(self.axes[:, 2], ANGLE_AXIS[self.name]))

    def scale_at(self, point: np.ndarray) -> float:
        """px per metre for a lateral displacement at ``point`` (the hole axis: px/mm · 1e3)."""
        depth = float(-(np.asarray(point) - self.pos) @ self.axes[:, 2])
        return self.f_px / depth

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World points ``[..., 3]`` → (u, v, depth), each ``[...]``."""
        p = (np.asarray(points, dtype=np.float64) - self.pos) @ self.axes
        depth = -p[..., 2]
        u = self.cx + self.f_px * p[..., 0] / depth
        v = self.cy - self.f_px * p[..., 1] / depth
        return u, v, depth

    @classmethod
    def from_config(cls, cfg: CameraConfig, name: str) -> "PinholeCamera":
        """The camera :mod:`fitrl.envs.model_builder` builds from ``cfg`` (no model needed)."""
        check_scale(cfg.scale_px_per_mm)
        if name == "cam1":
            pos, axes = (0.0, -cfg.distance, cfg.elevation), [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
        elif name == "cam2":
            pos, axes = (cfg.distance, 0.0, cfg.elevation), [[0, 1, 0], [0, 0, 1], [1, 0, 0]]
        else:
            raise ValueError(f"unknown camera {name!r}; allowed: {', '.join(CAMERA_NAMES)}")
        f = 0.5 * cfg.height / np.tan(0.5 * np.radians(cfg.fovy_deg))
        return cls(name, np.array(pos, dtype=np.float64), np.array(axes, dtype=np.float64).T, float(f),
                   int(cfg.width), int(cfg.height))

    @classmethod
    def from_model(cls, model: mujoco.MjModel, name: str, width: int, height: int) -> "PinholeCamera":
        """Intrinsics and pose of the model's camera ``name`` (fovy, pose; cameras fixed in the world)."""
        cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
        if cid < 0:
            raise ValueError(f"the model has no camera {name!r}")
        if name not in FEATURE_INDEX:
            raise ValueError(f"unknown camera {name!r}; allowed: {', '.join(CAMERA_NAMES)}")
        if model.cam_bodyid[cid] != 0:
            raise ValueError(f"camera {name!r} must be fixed in the world")
        if np.any(model.cam_sensorsize[cid] > 0):
            raise ValueError(f"camera {name!r} uses sensor intrinsics; only fovy cameras are supported")
        f = 0.5 * height / np.tan(0.5 * np.radians(model.cam_fovy[cid]))
        axes = model.cam_mat0[cid].reshape(3, 3).copy()
        return cls(name, model.cam_pos0[cid].copy(), axes, float(f), int(width), int(height))


def camera_pair(cfg: CameraConfig, model: mujoco.MjModel | None = None) -> tuple[PinholeCamera, PinholeCamera]:
    """(cam1, cam2) from the model's cameras if given, else from the config."""
    if model is None:
        return tuple(PinholeCamera.from_config(cfg, n) for n in CAMERA_NAMES)  # type: ignore[return-value]
    return tuple(PinholeCamera.from_model(model, n, cfg.width, cfg.height) for n in CAMERA_NAMES)  # type: ignore[return-value]



def check_model_camera(model: mujoco.MjModel, cfg: CameraConfig) -> None:
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "cam1")
    if cid < 0:
        raise ValueError("the model has no camera 'cam1' (build it with fitrl.envs.model_builder)")
    if abs(float(model.cam_fovy[cid]) - cfg.fovy_deg) > 1e-6 * max(1.0, cfg.fovy_deg):
        raise ValueError(f"model camera fovy {model.cam_fovy[cid]:.6g}° differs from the camera config "
                         f"({cfg.fovy_deg:.6g}° for {cfg.scale_px_per_mm} px/mm at {cfg.height} px): "
                         "build the model with the same CameraConfig")


__all__ = ["CAMERA_NAMES", "FEATURE_INDEX", "ANGLE_AXIS", "check_scale", "PinholeCamera", "camera_pair", "check_model_camera"]
