"""Wrench processing shared by the env (reward, failure check) and the force transform (Eq. 4–5).

Works on numpy arrays and torch tensors alike (elementwise arithmetic only).

Frames (docs/method.md §3.1): O_S is the F/T sensor on the flange, O_P the centre of the peg's inserted
region (the peg bottom centre before contact, then half the insertion depth up the axis), z up.
O_P's axes are taken parallel to O_S's (the grasp is nominally aligned), so R_SP = I and
r_SP = O_P − O_S = (0, 0, −L) with L the sensor-to-O_P lever.
"""

from __future__ import annotations

GRAVITY = 9.81


def gravity_compensate(wrench, mass, com_lever, r_flange=None):
    """Eq. 4: remove the tool's weight from a sensor reading ``[..., 6]`` (sensor frame).

    The peg's weight loads the sensor with F = Rᵀ(0, 0, −m·g) and, with its centre of mass
    ``com_lever`` below O_S along the sensor z axis, the moment (−l·ẑ_S) × F. ``r_flange`` is the
    flange rotation ``[..., 3, 3]`` (None: upright).
    """
    out = wrench * 1.0
    mg = mass * GRAVITY
    if r_flange is None:
        gx, gy, gz = 0.0 * mg, 0.0 * mg, -mg
    else:  # gravity in the sensor frame: Rᵀ (0, 0, −mg) = −mg · (third row of R)
        gx, gy, gz = -mg * r_flange[..., 2, 0], -mg * r_flange[..., 2, 1], -mg * r_flange[..., 2, 2]
    out[..., 0] = out[..., 0] - gx
    out[..., 1] = out[..., 1] - gy
    out[..., 2] = out[..., 2] - gz
    # moment of the weight about O_S: (0, 0, −l) × (gx, gy, gz) = (l·gy, −l·gx, 0)
    out[..., 3] = out[..., 3] - com_lever * gy
    out[..., 4] = out[..., 4] + com_lever * gx
    return out


def insertion_point_lever(sensor_lever, depth, peg_height):
    """L = |O_S − O_P|: O_P starts at the peg bottom and rises by half the insertion depth."""
    d = depth.clip(0.0, peg_height) if hasattr(depth, "clip") else min(max(depth, 0.0), peg_height)
    return sensor_lever - 0.5 * d


def wrench_at_insertion_point(wrench_s, lever):
    """Eq. 5 (reconstructed): F_P = R_SPᵀ F'_S, M_P = R_SPᵀ (M'_S − r_SP × F'_S), R_SP = I.

    With r_SP = (0, 0, −L): M_P = (M_x − L·F_y, M_y + L·F_x, M_z). ``wrench_s`` ``[..., 6]``,
    ``lever`` broadcastable to ``[...]``.
    """
    out = wrench_s * 1.0
    out[..., 3] = wrench_s[..., 3] - lever * wrench_s[..., 1]
    out[..., 4] = wrench_s[..., 4] + lever * wrench_s[..., 0]
    return out
