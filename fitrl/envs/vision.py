"""Vision features V_P = [e_x px, e_y px, e_α °, e_β °] of the two side cameras (METHOD.md §3, Eq. 6).

**[reconstructed]**: the stored paper text lacks Eq. 6, so this is our definition.

Cameras (built in :mod:`fitrl.envs.model_builder`): cam1 at −y looks along +y (image right = world +x,
image up = world +z) and sees the x–z plane; cam2 at +x looks along −x (image right = world +y) and
sees the y–z plane. Both are level pinholes whose scale at the hole axis is the configured px/mm
(``f_px = scale · distance``). Each camera gives one offset and one angle; errors point from the peg
to the hole:

* ``e_px = u_hole − u_peg`` (image columns): cam1 → e_x ≈ −x·s, cam2 → e_y ≈ −y·s (s = px per m);
* ``e_deg``: the rotation about the camera's world axis (cam1: +y → e_β, cam2: +x → e_α) that turns
  the peg's edge lines onto the hole's: ≈ −β and −α. The env's ground truth is
  ``vision_gt = [−x·s, −y·s, −deg(α), −deg(β)]``; above the mouth the analytic path agrees with it
  to ≈ 0.06 px and 0.001°. The residue is perspective only (the peg sits up to 0.3 mm off the hole
  axis in depth).

Both paths use the same definitions of the peg-bottom edge centre, the hole-top edge centre and the
angle between the edge lines, per camera:

* **Peg centre**: the peg axis at the bottom edge. While the peg bottom is above the hole mouth
  (z > 0) this is the projected peg-bottom centre. Once it is **occluded** (z ≤ 0: the hole's front
  rim hides the bottom edge) it is the peg axis where it crosses the hole-mouth plane, i.e. the
  centre line of the visible silhouette at the hole-top edge. In the analytic path that is
  ``−s·(x + depth·tan β / cos α)`` and ``−s·(y − depth·tan α)``. The rendered path measures the
  mid-line of the peg's two outer silhouette edges (vertex edges about 5 mm off the axis) at the
  lowest visible peg row, relative to a teach-in image of the peg at the nominal pose. For the
  default irregular hexagon this mid-line is nearly yaw-free: cam1's silhouette vertices lie on
  y = 0, and cam2's mid-point moves by 0.2 mm·γ. That holds for |γ| < 1.6°; beyond it cam2's
  silhouette switches to another vertex (≈ 4 px bias). A regular hexagon (cam2) or a square
  (both cameras) has silhouette vertices off the axis, so yaw biases e_x/e_y there by up to
  ≈ 2–3 px at 0.5° of yaw.
* **Hole centre**: the projected hole-mouth centre. A level side camera sees the hole's top face
  edge-on, not the mouth outline. The rendered path therefore registers the hole part's vertical
  edges below the hole-top edge: the ends of the chamfered wall pieces (the chamfer corners) and
  the face junctions. Their column profile is fitted by 1-D least squares to teach-in images of
  the hole without the peg, centred (the centre projects to the principal point), taken at two
  sizes (f = ∓0.04 mm). The fit solves for shift and hole size together, because a larger hole
  moves each wall piece along its own normal; without the size term cam2 would be biased by
  ≈ 0.9 px at f = ±0.04 mm.
* **Angle**: the peg's side-edge direction (parallel to its axis) against the normal of the
  hole-top edge. For the face that fronts cam1 this equals the angle between the peg-bottom edge and
  the hole-top edge. It stays defined once the bottom edge is occluded. It also stays unbiased in
  cam2, whose visible bottom edges belong to two oblique faces that a β tilt bends into a V. The
  rendered path fits the silhouette edges (sub-pixel from the anti-aliasing coverage) with
  ``cv2.fitLine``. It compares the hole-top edge with the teach-in edge column by column, because
  that edge is not one straight line: the wall pieces' far edges sit at different depths.

Image size: at 100 px/mm a 640 px wide image spans 6.4 mm, less than the 10 mm peg. Only inner
vertex edges (at y = −4.33 mm) are then visible, and their mid-point moves by 4.33 mm·γ (≈ 3.8 px
per 0.5° of yaw), with no view that separates yaw from offset. The default is therefore 1280 × 480
(12.8 × 4.8 mm): both outer silhouette edges stay in view for offsets up to ≈ ±1.2 mm. Rendering
takes ≈ 25–50 ms per image pair here (EGL on CPU); extraction ≈ 20 ms per pair.

Paths:

* :class:`AnalyticVision`: pinhole projection of the edge points from the pose, vectorised over N,
  with a per-camera visibility test: the silhouette inside the image, the evaluated edge point in
  view, and ≥ 20 px of side edge visible. The noise, dropout and bias live in
  :class:`fitrl.transforms.vision.VisionFeatures`.
* :func:`render_pair` + :func:`extract_camera` (or :class:`RenderedVision`): ``mujoco.Renderer``
  images with sites hidden, and an OpenCV/numpy extraction by colour segmentation (orange peg, grey
  hole part, black background). The teach-in takes 3 render pairs per mesh/camera set and is cached.
  :func:`annotate` draws what was found.

Example:
    >>> import numpy as np
    >>> from fitrl.envs.config import SimConfig
    >>> vis = AnalyticVision.from_config(SimConfig())
    >>> res = vis.features(np.array([[1e-4, -2e-4, 2e-4, 0.0, 0.0, 0.0]]))
    >>> np.round(res.features, 1).tolist(), res.valid.tolist()  # ≈ [−x·s, −y·s, −α, −β]
    ([[-10.0, 20.0, -0.0, 0.0]], [[True, True]])
"""

from __future__ import annotations

import copy
import hashlib
from dataclasses import dataclass, field

import cv2
import mujoco
import numpy as np

from fitrl.envs.config import CameraConfig, GeometryConfig, SimConfig
from fitrl.envs.geometry import Polygon, make_cross_section
from fitrl.envs.kinematics import rot_xyz

CAMERA_NAMES = ("cam1", "cam2")
#: per camera: (index of its pixel feature, index of its angle feature) in V_P = [e_x, e_y, e_α, e_β]
FEATURE_INDEX = {"cam1": (0, 3), "cam2": (1, 2)}
#: per camera: the world axis its angle feature rotates about (cam1: β about +y, cam2: α about +x)
ANGLE_AXIS = {"cam1": np.array([0.0, 1.0, 0.0]), "cam2": np.array([1.0, 0.0, 0.0])}
REFERENCE_HEIGHT = 0.2e-3  # peg-bottom height of the teach-in image (m)
HOLE_SIZE_REF = 0.04e-3  # the teach-in images show the hole at fit amounts ∓ this (m)
HOLE_PROFILE_SIGMA = 1.5  # px, smoothing of the hole-part column profile before registration


def check_scale(scale_px_per_mm: float) -> float:
    s = float(scale_px_per_mm)
    if not np.isfinite(s) or s <= 0:
        raise ValueError(f"camera scale must be a finite value > 0 px/mm, got {scale_px_per_mm!r}")
    return s


# ------------------------------------------------------------------------------------------------
# pinhole cameras
# ------------------------------------------------------------------------------------------------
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


# ------------------------------------------------------------------------------------------------
# analytic path
# ------------------------------------------------------------------------------------------------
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

    def __init__(self, cameras, polygon: Polygon, peg_height: float, margin_px: float = 4.0,
                 min_edge_px: float = 20.0) -> None:
        self.cameras = tuple(cameras)
        if len(self.cameras) != 2:
            raise ValueError("need two cameras (cam1, cam2)")
        self.polygon = polygon
        self.peg_height = float(peg_height)
        self.margin_px = float(margin_px)
        self.min_edge_px = float(min_edge_px)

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
        up = point + 1e-3 * axis
        top = bottom + self.peg_height * axis
        v2 = self.polygon.vertices
        local = np.concatenate([np.column_stack([v2, np.zeros(len(v2))]),
                                np.column_stack([v2, np.full(len(v2), self.peg_height)])])
        corners = bottom[:, None, :] + np.einsum("nij,kj->nki", r, local)  # [N, 2k, 3]
        hole = np.zeros(3)
        feats = np.zeros((n, 4))
        valid = np.zeros((n, 2), dtype=bool)
        edge = np.zeros((n, 2))
        peg_pt = np.zeros((n, 2, 2))
        hole_pt = np.zeros((n, 2, 2))
        m = self.margin_px
        for c, cam in enumerate(self.cameras):
            ip, ia = cam.feature_index
            u_p, v_p, _ = cam.project(point)
            u_q, v_q, _ = cam.project(up)
            u_h, v_h, _ = cam.project(hole)
            u_h1, v_h1, _ = cam.project(hole + np.array([0.0, 0.0, 1e-3]))
            lean_peg = np.arctan2(u_q - u_p, v_p - v_q)  # + = the axis leans to the image right going up
            lean_hole = np.arctan2(u_h1 - u_h, v_h - v_h1)
            feats[:, ip] = u_h - u_p
            feats[:, ia] = cam.angle_sign * np.degrees(lean_hole - lean_peg)
            u_c, _, _ = cam.project(corners)
            _, v_top, _ = cam.project(top)
            edge[:, c] = v_p - np.maximum(v_top, 0.0)
            valid[:, c] = (finite & (u_c.min(axis=1) >= m) & (u_c.max(axis=1) <= cam.width - m)
                           & (v_p >= m) & (v_p <= cam.height - m) & (edge[:, c] >= self.min_edge_px))
            peg_pt[:, c] = np.stack([u_p, v_p], axis=1)
            hole_pt[:, c] = np.array([u_h, v_h])
        feats[~np.repeat(valid, 2, axis=1)[:, [0, 2, 3, 1]]] = 0.0
        return VisionResult(feats, valid, np.stack([above, above], axis=1) & finite[:, None], edge, peg_pt, hole_pt)


def analytic_features(pose: np.ndarray, cfg: SimConfig | None = None) -> VisionResult:
    """Convenience: :class:`AnalyticVision` for ``cfg`` (default :class:`SimConfig`)."""
    return AnalyticVision.from_config(cfg or SimConfig()).features(pose)


# ------------------------------------------------------------------------------------------------
# posing the peg in a model (for rendering and checks)
# ------------------------------------------------------------------------------------------------
def peg_heights(model: mujoco.MjModel) -> tuple[float, float]:
    """(pivot height of O_R above the mouth in the zero pose, peg length) from the model."""
    pivot = float(model.body("ft").pos[2])
    length = float(-model.site("peg_bottom").pos[2])
    return pivot, length


def pose_to_qpos(model: mujoco.MjModel, pose: np.ndarray) -> np.ndarray:
    """Cup-joint positions that put the peg bottom at ``pose`` [6] (inverse of ``peg_bottom_pose``)."""
    pose = np.asarray(pose, dtype=np.float64)
    pivot_h, length = peg_heights(model)
    r = rot_xyz(pose[None, 3:6])[0]
    pivot = pose[:3] + r[:, 2] * length
    return np.concatenate([pivot - np.array([0.0, 0.0, pivot_h]), pose[3:6]])


def set_peg_pose(model: mujoco.MjModel, data: mujoco.MjData, pose: np.ndarray) -> None:
    data.qpos[:6] = pose_to_qpos(model, pose)
    data.qvel[:] = 0.0
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)


# ------------------------------------------------------------------------------------------------
# rendering
# ------------------------------------------------------------------------------------------------
_RENDERERS: dict[tuple, mujoco.Renderer] = {}
_REFERENCES: dict[tuple, tuple] = {}


def _fingerprint(model: mujoco.MjModel) -> str:
    """Identifies what a render depends on besides the body poses (meshes, colours, cameras)."""
    h = hashlib.sha1()
    for a in (model.mesh_vert, model.mesh_face, model.geom_rgba, model.geom_size, model.geom_dataid,
              model.cam_pos0, model.cam_mat0, model.cam_fovy, model.light_dir, model.light_diffuse):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _renderer(model: mujoco.MjModel, cfg: CameraConfig) -> mujoco.Renderer:
    key = (_fingerprint(model), cfg.width, cfg.height)
    if key not in _RENDERERS:
        if model.vis.global_.offwidth < cfg.width or model.vis.global_.offheight < cfg.height:
            raise ValueError(f"model offscreen buffer {model.vis.global_.offwidth}x{model.vis.global_.offheight} "
                             f"is smaller than the camera resolution {cfg.width}x{cfg.height}")
        _RENDERERS[key] = mujoco.Renderer(model, cfg.height, cfg.width)
    return _RENDERERS[key]


def check_model_camera(model: mujoco.MjModel, cfg: CameraConfig) -> None:
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "cam1")
    if cid < 0:
        raise ValueError("the model has no camera 'cam1' (build it with fitrl.envs.model_builder)")
    if abs(float(model.cam_fovy[cid]) - cfg.fovy_deg) > 1e-6 * max(1.0, cfg.fovy_deg):
        raise ValueError(f"model camera fovy {model.cam_fovy[cid]:.6g}° differs from the camera config "
                         f"({cfg.fovy_deg:.6g}° for {cfg.scale_px_per_mm} px/mm at {cfg.height} px): "
                         "build the model with the same CameraConfig")


def render_pair(model: mujoco.MjModel, data: mujoco.MjData, cfg: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """RGB images (uint8, [H, W, 3]) of cam1 and cam2, sites hidden.

    Recomputes the data's kinematics (``mj_kinematics`` + ``mj_camlight``; positions only). One
    renderer (GL context) per mesh/camera set is cached, so slots that differ only in body positions
    (fit amount) or physics share it.
    """
    check_scale(cfg.scale_px_per_mm)
    check_model_camera(model, cfg)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    r = _renderer(model, cfg)
    opt = mujoco.MjvOption()
    opt.sitegroup[:] = 0
    out = []
    for name in CAMERA_NAMES:
        r.update_scene(data, camera=name, scene_option=opt)
        out.append(r.render().copy())
    return out[0], out[1]


# ------------------------------------------------------------------------------------------------
# rendered path: extraction
# ------------------------------------------------------------------------------------------------
@dataclass
class CameraDetection:
    """What :func:`extract_camera` found in one image (continuous pixel coordinates).

    ``e_px``, ``e_deg``: the camera's features (relative to the teach-in reference when one is
    given, else raw). Lines are (point, direction) pairs in (u, v).
    """

    valid: bool
    reason: str = ""
    e_px: float = 0.0
    e_deg: float = 0.0
    bottom_visible: bool = False
    left_line: tuple | None = None  # u = a + b·v over rows [v0, v1]: (a, b, v0, v1)
    right_line: tuple | None = None
    hole_line: tuple | None = None  # v = c + d·u over columns [u0, u1]: (c, d, u0, u1)
    bottom_line: tuple | None = None  # v = c + d·u over columns [u0, u1]
    v_eval: float = 0.0
    u_mid: float = 0.0  # peg centre line at v_eval
    lean_peg: float = 0.0  # rad, + = leans to the image right going up
    angle_hole: float = 0.0  # rad, image angle of the hole-top edge line (+ = rises to the right)
    hole_shift: float = 0.0  # px, hole part relative to the reference
    hole_size: float = 0.0  # hole size estimate k ≈ f / HOLE_SIZE_REF (a by-product of the registration)
    hole_corr: float = 0.0  # normalised correlation of the hole profile with the reference
    profile: np.ndarray | None = None
    u_hole: float = 0.0  # hole centre column (reference principal point + shift)
    u_peg: float = 0.0  # peg centre column in reference terms


def _peg_mask(img: np.ndarray) -> np.ndarray:
    r = img[..., 0].astype(np.int16)
    b = img[..., 2].astype(np.int16)
    return (r >= 3) & ((r - b) * 10 >= 3 * r)


def _robust_line(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float] | None:
    """y = a + b·x by ``cv2.fitLine`` (Huber), then least squares on the inliers; (a, b, rms)."""
    if len(x) < 2:
        return None
    pts = np.column_stack([x, y]).astype(np.float32)
    vx, vy, x0, y0 = cv2.fitLine(pts, cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
    if abs(vx) < 1e-9:
        return None
    b = vy / vx
    a = y0 - b * x0
    res = y - (a + b * x)
    keep = np.abs(res) <= max(3.0 * 1.4826 * np.median(np.abs(res)), 0.3)
    if keep.sum() >= 2:
        b, a = np.polyfit(x[keep], y[keep], 1)
        res = y[keep] - (a + b * x[keep])
    return float(a), float(b), float(np.sqrt(np.mean(res**2)))


def _silhouette_edges(red: np.ndarray, mask: np.ndarray, rows: np.ndarray):
    """Sub-pixel left/right silhouette positions for ``rows`` (anti-aliasing coverage against the
    black background, normalised by the face value next to the edge). Returns (rows, left, right)
    in continuous pixel coordinates (row centres at r + 0.5)."""
    w = mask.shape[1]
    m = mask[rows]
    count = m.sum(axis=1)
    lft = np.argmax(m, axis=1)
    rgt = w - 1 - np.argmax(m[:, ::-1], axis=1)
    ok = (count >= 12) & (lft >= 3) & (rgt <= w - 4) & (lft + 8 < rgt - 8)
    rows, lft, rgt = rows[ok], lft[ok], rgt[ok]
    if len(rows) == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    rr = rows[:, None]
    pl = np.median(red[rr, lft[:, None] + np.arange(3, 7)], axis=1)
    pr = np.median(red[rr, rgt[:, None] - np.arange(3, 7)], axis=1)
    good = (pl > 0) & (pr > 0)
    cl = np.clip(red[rr, lft[:, None] + np.arange(-1, 3)] / np.maximum(pl, 1e-9)[:, None], 0.0, 1.0)
    cr = np.clip(red[rr, rgt[:, None] + np.arange(-2, 2)] / np.maximum(pr, 1e-9)[:, None], 0.0, 1.0)
    left = lft - 1 + np.sum(1.0 - cl, axis=1)
    right = rgt - 2 + np.sum(cr, axis=1)
    return (rows + 0.5)[good], left[good], right[good]


def _lowest_peg_row(red: np.ndarray, mask: np.ndarray, cols: np.ndarray, row_max: int) -> float | None:
    """Median over ``cols`` of the sub-pixel lower end of the peg region above ``row_max``."""
    cols = cols[(cols >= 0) & (cols < mask.shape[1])]
    if len(cols) == 0 or row_max < 8:
        return None
    m = mask[:row_max, cols]
    has = m.sum(axis=0) >= 4
    last = row_max - 1 - np.argmax(m[::-1], axis=0)
    cols, last = cols[has], last[has]
    if len(cols) == 0:
        return None
    ref = red[last - 3, cols]
    p = np.where(ref > 0, np.clip(red[last, cols] / np.maximum(ref, 1e-9), 0.0, 1.0), 1.0)
    return float(np.median(last + p))


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    return cv2.GaussianBlur(np.asarray(x, dtype=np.float64).reshape(1, -1), (0, 0), sigma,
                            borderType=cv2.BORDER_REPLICATE).ravel()


def _register_profile(p: np.ndarray, ref_lo: np.ndarray, ref_hi: np.ndarray, max_shift: int,
                      sigma: float = HOLE_PROFILE_SIGMA) -> tuple[float, float, float]:
    """Register a hole-part column profile against the teach-in profiles of the hole at the two
    reference sizes (fit amounts ∓``HOLE_SIZE_REF``): p(u) ≈ A(u − s) + k·B(u − s), with
    A = (lo + hi)/2 and B = (hi − lo)/2, solving for the shift s (px) and the size k (≈ f / 0.04 mm).

    The wall pieces move along their own normals when the hole is larger, so without k an
    asymmetric cross-section biases s (≈ 0.9 px in cam2 at f = ±0.04 mm). Returns (s, k, corr) with
    corr the normalised correlation of the profile's gradient with the fitted model's.
    """
    p, lo, hi = (_smooth(x, sigma) for x in (p, ref_lo, ref_hi))
    a, b = 0.5 * (lo + hi), 0.5 * (hi - lo)
    g, ga = np.diff(p), np.diff(a)
    n = len(g)
    s_max = int(max_shift)
    i0, i1 = s_max, n - s_max
    scores = []
    for s in range(-s_max, s_max + 1):
        x, y = g[i0:i1], ga[i0 - s:i1 - s]
        den = np.sqrt(np.sum(x * x) * np.sum(y * y))
        scores.append(float(np.sum(x * y) / den) if den > 0 else 0.0)
    scores = np.array(scores)
    j = int(np.argmax(scores))
    shift, k = float(j - s_max), 0.0
    if 0 < j < len(scores) - 1:
        y0, y1, y2 = scores[j - 1], scores[j], scores[j + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            shift += 0.5 * (y0 - y2) / den
    u = np.arange(len(p), dtype=np.float64)
    sl = slice(s_max + 2, len(p) - s_max - 2)
    da, db = np.gradient(a), np.gradient(b)
    for _ in range(8):
        us = u - shift
        a_s, b_s = np.interp(us, u, a)[sl], np.interp(us, u, b)[sl]
        ja = -(np.interp(us, u, da) + k * np.interp(us, u, db))[sl]
        res = p[sl] - a_s - k * b_s
        jac = np.column_stack([ja, b_s])
        try:
            step = np.linalg.solve(jac.T @ jac, jac.T @ res)
        except np.linalg.LinAlgError:
            break
        shift += float(np.clip(step[0], -0.5, 0.5))
        k += float(np.clip(step[1], -0.5, 0.5))
        if abs(step[0]) < 1e-3 and abs(step[1]) < 1e-3:
            break
    us = u - shift
    fit = np.interp(us, u, a) + k * np.interp(us, u, b)
    x, y = np.diff(p[sl]), np.diff(fit[sl])
    den = np.sqrt(np.sum(x * x) * np.sum(y * y))
    return shift, k, float(np.sum(x * y) / den) if den > 0 else 0.0


@dataclass
class CameraReference:
    """Teach-in values of one camera. Hole: images without the peg, hole centred at the two
    reference sizes (fit amounts ∓``HOLE_SIZE_REF``); peg: the nominal pose ``REFERENCE_HEIGHT``
    above the mouth, axis on the hole axis."""

    u_mid: float
    lean_peg: float
    top: np.ndarray  # [W] sub-pixel row of the hole-top edge per column (NaN: not seen)
    band0: int  # first row of the hole-part profile band
    profile_lo: np.ndarray  # hole-part column profile at fit amount −HOLE_SIZE_REF
    profile_hi: np.ndarray  # … at +HOLE_SIZE_REF
    u_centre: float  # principal-point column: where the hole centre and the nominal peg centre project


def _hole_top(img: np.ndarray, gray: np.ndarray, peg: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel first grey row (the hole part's top silhouette) in ``cols``: (cols, rows)."""
    h = img.shape[0]
    grey = (gray[:, cols] >= 8) & ~peg[:, cols]
    has = grey.any(axis=0)
    r0 = np.argmax(grey, axis=0)
    keep = has & (r0 < h - 4)
    cols, r0 = cols[keep], r0[keep]
    plateau = gray[r0 + 1, cols]
    p = np.where(plateau > 0, np.clip(gray[r0, cols] / np.maximum(plateau, 1e-9), 0.0, 1.0), 1.0)
    return cols, r0 + 1.0 - p


def hole_reference(img: np.ndarray, band0: int | None = None) -> tuple[np.ndarray, int, np.ndarray]:
    """(top [W], band0, profile) of a teach-in image of the hole part without the peg; the profile
    band starts 12 rows below the lowest hole-top edge point unless ``band0`` is given."""
    h, w = img.shape[:2]
    gray = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY).astype(np.float32)
    cols, v = _hole_top(img, gray, _peg_mask(img), np.arange(2, w - 2))
    if len(cols) < w // 2:
        raise RuntimeError("vision teach-in: the hole-top edge is not visible")
    top = np.full(w, np.nan)
    top[cols] = v
    band0 = int(np.ceil(np.nanmax(top))) + 12 if band0 is None else int(band0)
    if band0 > h - 20:
        raise RuntimeError("vision teach-in: no hole part below the hole-top edge")
    return top, band0, gray[band0:h - 2].mean(axis=0).astype(np.float64)


def extract_camera(img: np.ndarray, cam: PinholeCamera, ref: CameraReference | None = None,
                   max_shift: int = 12) -> CameraDetection:
    """Peg silhouette edges, peg-bottom edge, hole-top edge and hole profile of one image.

    Without ``ref`` only the raw measurements are filled (used to build the reference).
    """
    h, w = img.shape[:2]
    if (w, h) != (cam.width, cam.height):
        raise ValueError(f"image {w}x{h} does not match camera {cam.name} ({cam.width}x{cam.height})")
    peg = _peg_mask(img)
    red = img[..., 0].astype(np.float32)
    gray = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY).astype(np.float32)
    det = CameraDetection(valid=False)
    peg_cols = np.flatnonzero(peg.any(axis=0))
    if len(peg_cols) < 40:
        det.reason = "no peg"
        return det
    # hole-top edge: first grey row from the top, in columns clear of the peg
    lft, rgt = int(peg_cols[0]), int(peg_cols[-1])
    cols = np.concatenate([np.arange(2, max(2, lft - 8)), np.arange(min(w - 2, rgt + 9), w - 2)])
    cols, vs = _hole_top(img, gray, peg, cols)
    if len(cols) < 20:
        det.reason = "hole-top edge not found"
        return det
    us = cols + 0.5
    hl = _robust_line(us, vs)
    if hl is None:
        det.reason = "hole-top edge not found"
        return det
    c0, d0, _ = hl
    det.hole_line = (c0, d0, float(us.min()), float(us.max()))
    det.angle_hole = float(np.arctan(-d0))
    if ref is not None:  # the edge is not one straight line (pieces at different depths): compare per column
        known = np.isfinite(ref.top[cols])
        rel = _robust_line(us[known], vs[known] - ref.top[cols[known]]) if known.sum() >= 20 else None
        if rel is None:
            det.reason = "hole-top edge not registered"
            return det
        det.angle_hole = float(np.arctan(-rel[1]))
    # peg silhouette above the hole-top edge
    row_limit = int(np.floor(min(c0 + d0 * lft, c0 + d0 * rgt))) - 3
    if row_limit < 30:
        det.reason = "hole-top edge too high"
        return det
    r_, l_, rt_ = _silhouette_edges(red, peg, np.arange(1, row_limit))
    if len(r_) < 20:
        det.reason = "peg silhouette not found"
        return det
    # lowest visible peg row next to each outer edge (the bottom corners, or the hole-top edge)
    lf, rf = int(np.median(l_[-10:])), int(np.median(rt_[-10:]))
    vb_l = _lowest_peg_row(red, peg, np.arange(lf + 3, lf + 20), row_limit + 3)
    vb_r = _lowest_peg_row(red, peg, np.arange(rf - 19, rf - 2), row_limit + 3)
    if vb_l is None or vb_r is None:
        det.reason = "peg bottom not found"
        return det
    v_eval = 0.5 * (vb_l + vb_r)
    sel = r_ <= v_eval - 4.0
    if sel.sum() < 20:
        det.reason = "visible peg edge too short"
        return det
    ll = _robust_line(r_[sel], l_[sel])
    rl = _robust_line(r_[sel], rt_[sel])
    if ll is None or rl is None or max(ll[2], rl[2]) > 0.75:
        det.reason = "peg edges not straight"
        return det
    v0, v1 = float(r_[sel][0]), float(r_[sel][-1])
    det.left_line, det.right_line = (ll[0], ll[1], v0, v1), (rl[0], rl[1], v0, v1)
    det.v_eval = v_eval
    det.u_mid = 0.5 * ((ll[0] + ll[1] * v_eval) + (rl[0] + rl[1] * v_eval))
    det.lean_peg = float(0.5 * (np.arctan(-ll[1]) + np.arctan(-rl[1])))
    det.bottom_visible = bool(c0 + d0 * det.u_mid - v_eval > 1.5)
    # peg-bottom edge line (drawn only): lower boundary of the central 70 % of the peg
    ua, ub = ll[0] + ll[1] * v_eval, rl[0] + rl[1] * v_eval
    bc = np.arange(int(ua + 0.15 * (ub - ua)), int(ub - 0.15 * (ub - ua)), 3)
    if len(bc) >= 10:
        mb = peg[: row_limit + 3, bc]
        hb = mb.any(axis=0)
        lastb = row_limit + 2 - np.argmax(mb[::-1], axis=0)
        if hb.sum() >= 10:
            bl = _robust_line(bc[hb] + 0.5, lastb[hb] + 1.0)
            if bl is not None:
                det.bottom_line = (bl[0], bl[1], float(bc[hb][0] + 0.5), float(bc[hb][-1] + 0.5))
    # hole part profile below the hole-top edge
    if ref is None:
        det.valid = True
        return det
    det.profile = gray[ref.band0:h - 2].mean(axis=0).astype(np.float64)
    det.hole_shift, det.hole_size, det.hole_corr = _register_profile(det.profile, ref.profile_lo,
                                                                      ref.profile_hi, max_shift)
    if det.hole_corr < 0.8 or abs(det.hole_shift) > max_shift - 1:
        det.reason = f"hole not registered (corr {det.hole_corr:.2f}, shift {det.hole_shift:.1f} px)"
        return det
    det.u_hole = ref.u_centre + det.hole_shift
    det.u_peg = ref.u_centre + (det.u_mid - ref.u_mid)
    det.e_px = det.u_hole - det.u_peg
    lean_hole = -det.angle_hole  # relative to the teach-in; the hole axis is the normal of its top edge
    det.e_deg = cam.angle_sign * float(np.degrees(lean_hole - (det.lean_peg - ref.lean_peg)))
    det.valid = True
    return det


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

    Example:
        >>> rv = RenderedVision(SimConfig().camera)                    # doctest: +SKIP
        >>> feats, valid, dets, imgs = rv.features(model, data)        # doctest: +SKIP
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


# ------------------------------------------------------------------------------------------------
# drawing
# ------------------------------------------------------------------------------------------------
def _pt(u: float, v: float) -> tuple[int, int]:
    return int(round(u - 0.5)), int(round(v - 0.5))


def annotate(img: np.ndarray, det: CameraDetection, cam: PinholeCamera, analytic: tuple | None = None) -> np.ndarray:
    """A copy of ``img`` (RGB) with the detected lines and centres drawn.

    Green: peg silhouette edges and centre line; blue: hole-top edge; yellow: peg-bottom edge;
    red cross: hole centre; cyan dot: peg centre; magenta ring: analytic peg centre ``analytic``
    ((u, v) of the projected peg centre) if given.
    """
    out = np.ascontiguousarray(img.copy())
    h, w = out.shape[:2]
    green, blue, yellow, red, cyan, mag = (0, 220, 0), (40, 90, 255), (255, 230, 0), (255, 0, 0), (0, 255, 255), (255, 0, 255)
    for line in (det.left_line, det.right_line):
        if line is not None:
            a, b, v0, v1 = line
            v1 = det.v_eval or v1
            cv2.line(out, _pt(a + b * v0, v0), _pt(a + b * v1, v1), green, 1, cv2.LINE_AA)
    if det.left_line is not None and det.right_line is not None:
        (al, bl, v0, _), (ar, br, _, _) = det.left_line, det.right_line
        am, bm = 0.5 * (al + ar), 0.5 * (bl + br)
        cv2.line(out, _pt(am + bm * v0, v0), _pt(am + bm * det.v_eval, det.v_eval), green, 1, cv2.LINE_AA)
    if det.hole_line is not None:
        c, d, _, _ = det.hole_line
        cv2.line(out, _pt(0, c), _pt(w, c + d * w), blue, 1, cv2.LINE_AA)
    if det.bottom_line is not None:
        c, d, u0, u1 = det.bottom_line
        cv2.line(out, _pt(u0, c + d * u0), _pt(u1, c + d * u1), yellow, 1, cv2.LINE_AA)
    if det.valid and det.hole_line is not None:
        c, d, _, _ = det.hole_line
        u_img_hole = det.u_hole
        uh = _pt(u_img_hole, c + d * u_img_hole)
        cv2.drawMarker(out, uh, red, cv2.MARKER_CROSS, 24, 2)
        cv2.circle(out, _pt(det.u_mid, det.v_eval), 5, cyan, -1, cv2.LINE_AA)
    if analytic is not None:
        cv2.circle(out, _pt(*analytic), 9, mag, 1, cv2.LINE_AA)
    text = (f"{cam.name}: e_px {det.e_px:+.2f}  e_deg {det.e_deg:+.3f}  "
            f"{'bottom visible' if det.bottom_visible else 'bottom occluded'}" if det.valid
            else f"{cam.name}: not detected ({det.reason})")
    cv2.putText(out, text, (10, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
    return out


__all__ = [
    "CAMERA_NAMES", "FEATURE_INDEX", "PinholeCamera", "camera_pair", "VisionResult", "AnalyticVision",
    "analytic_features", "pose_to_qpos", "set_peg_pose", "render_pair", "CameraDetection", "CameraReference",
    "extract_camera", "camera_references", "hole_reference", "RenderedVision", "rendered_features", "annotate",
    "check_scale", "check_model_camera", "peg_heights",
]
