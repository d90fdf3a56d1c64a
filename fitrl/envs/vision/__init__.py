"""Vision features V_P = [e_x px, e_y px, e_α °, e_β °] of the two side cameras (docs/method.md §3.3, Eq. 6).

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

Examples:
    >>> import numpy as np
    >>> from fitrl.envs.config import SimConfig
    >>> vis = AnalyticVision.from_config(SimConfig())
    >>> res = vis.features(np.array([[1e-4, -2e-4, 2e-4, 0.0, 0.0, 0.0]]))
    >>> np.round(res.features, 1).tolist(), res.valid.tolist()  # ≈ [−x·s, −y·s, −α, −β]
    ([[-10.0, 20.0, -0.0, 0.0]], [[True, True]])

Modules (each imports only the ones listed before it):

* :mod:`~fitrl.envs.vision.camera`: the pinhole camera model, camera names and feature slots;
* :mod:`~fitrl.envs.vision.projection`: the analytic path (:class:`AnalyticVision`);
* :mod:`~fitrl.envs.vision.render`: posing the peg and offscreen MuJoCo rendering;
* :mod:`~fitrl.envs.vision.detect`: the OpenCV/numpy edge detection of one image;
* :mod:`~fitrl.envs.vision.rendered_path`: teach-in references and :class:`RenderedVision`;
* :mod:`~fitrl.envs.vision.drawing`: drawing the detections (:func:`annotate`).
"""

from fitrl.envs.vision.camera import (ANGLE_AXIS, CAMERA_NAMES, FEATURE_INDEX, PinholeCamera, camera_pair,
                                      check_model_camera, check_scale)
from fitrl.envs.vision.projection import AnalyticVision, VisionResult, analytic_features
from fitrl.envs.vision.render import peg_heights, pose_to_qpos, render_pair, set_peg_pose
from fitrl.envs.vision.detect import (HOLE_PROFILE_SIGMA, HOLE_SIZE_REF, REFERENCE_HEIGHT, CameraDetection,
                                      CameraReference, extract_camera, hole_reference)
from fitrl.envs.vision.rendered_path import RenderedVision, camera_references, rendered_features
from fitrl.envs.vision.drawing import annotate

__all__ = [
    "CAMERA_NAMES", "FEATURE_INDEX", "PinholeCamera", "camera_pair", "VisionResult", "AnalyticVision",
    "analytic_features", "pose_to_qpos", "set_peg_pose", "render_pair", "CameraDetection", "CameraReference",
    "extract_camera", "camera_references", "hole_reference", "RenderedVision", "rendered_features", "annotate",
    "check_scale", "check_model_camera", "peg_heights",
    "ANGLE_AXIS", "REFERENCE_HEIGHT", "HOLE_SIZE_REF", "HOLE_PROFILE_SIGMA",
]
