"""Edge detection: the rendered path's OpenCV/numpy extraction of V_P (docs/method.md §3.3, Eq. 6) from one image.

Colour segmentation (orange peg, grey hole part, black background); the peg's silhouette edges
(sub-pixel from the anti-aliasing coverage, fitted with ``cv2.fitLine``); the hole-top edge,
compared with the teach-in edge column by column; and a 1-D least-squares registration of the hole
part's column profile against the teach-in profiles (:class:`CameraReference`,
:func:`hole_reference`). Works on image arrays only (no MuJoCo).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from fitrl.envs.vision.camera import PinholeCamera

REFERENCE_HEIGHT = 0.2e-3  # peg-bottom height of the teach-in image (m)
HOLE_SIZE_REF = 0.04e-3  # the teach-in images show the hole at fit amounts ∓ this (m)
HOLE_PROFILE_SIGMA = 1.5  # px, smoothing of the hole-part column profile before registration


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


__all__ = ["REFERENCE_HEIGHT", "HOLE_SIZE_REF", "HOLE_PROFILE_SIGMA", "CameraDetection", "CameraReference", "hole_reference", "extract_camera"]
