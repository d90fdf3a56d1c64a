"""Physical and episode parameters of the simulator, SI units, one place for every constant.

The contact values are the measured ones of docs/simulator.md ("Contact parameters"); the episode
values are the paper's (§3.2, Table 2, Eq. 15). Configs (YAML) may speak millimetres; they are converted once in
:func:`fitrl.training.config.env_config_from_dict`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Largest |fit amount| the contact model is validated for (m); beyond it is not a "fit".
MAX_ABS_FIT = 0.2e-3

#: Largest edge break (m). ISO 13715 ("edges of undefined shape") dimensions a burr-free external edge
#: by the depth of its removal zone; its recommended sizes run −0.02, −0.05, −0.1, −0.3 mm, and the
#: shop rule "break all sharp edges" means 0.05–0.2 mm. Beyond 0.2 mm it is a chamfer: give ``chamfer``.
MAX_EDGE_BREAK = 0.2e-3

#: Default edge break (m): 30 µm, mid-zone of an ISO 13715 "−0.05" edge (removal 0 to 0.05 mm), as
#: deburring leaves it on a ground peg and on a reamed/EDM hole drawn "sharp". ISO 13715 leaves the
#: form open; fitrl models the peg's as a rounded edge (brushed/tumbled external edge) and the hole's
#: as a 45° chamfer (countersink deburring), see :mod:`fitrl.envs.model_builder`.
DEFAULT_EDGE_BREAK = 30e-6


@dataclass(frozen=True)
class GeometryConfig:
    shape: str = "irregular_hexagon"
    diameter: float = 10e-3  # circumscribed diameter of the peg, d_p (m)
    peg_height: float = 5e-3
    hole_depth: float = 5.5e-3  # a little deeper than the success depth, so success precedes the floor
    chamfer: float = 0.1e-3  # 45° chamfer size on the hole edge; 0 = no chamfer (paper G7)
    # edge breaks (m, ≤ MAX_EDGE_BREAK): the peg's bottom edge rounded to this radius (always); the
    # hole's edge a 45° chamfer of this leg, only when chamfer == 0 (a chamfer > 0 is the hole's
    # edge). 0 = a mathematically sharp edge (the old model: G7 cannot be entered at all).
    peg_edge_break: float = DEFAULT_EDGE_BREAK
    hole_edge_break: float = DEFAULT_EDGE_BREAK
    wall_thickness: float = 2e-3
    top_face_thickness: float = 20e-6  # stiff top face, set back by the chamfer (docs/simulator.md)
    deform: str = "none"  # none | bulge | taper  (paper G8, deformed peg)
    deform_size: float = 10e-6  # radial size of the bulge / taper (m)
    density: float = 7850.0  # steel
    round_sides: int = 24

    def __post_init__(self) -> None:
        if self.deform not in ("none", "bulge", "taper"):
            raise ValueError(f"deform must be one of none, bulge, taper; got {self.deform!r}")
        if not 0.0 <= self.chamfer <= 1e-3:
            raise ValueError(f"chamfer {self.chamfer} m outside [0, 1e-3] m")
        if not 0.0 <= self.deform_size <= 0.1e-3:
            raise ValueError(f"deform_size {self.deform_size} m outside [0, 1e-4] m")
        if not self.hole_depth >= self.peg_height > 0:
            raise ValueError(
                f"need hole_depth >= peg_height > 0, got {self.hole_depth} and {self.peg_height}"
            )
        if not self.chamfer < self.wall_thickness:
            raise ValueError(f"chamfer {self.chamfer} m must be smaller than wall_thickness {self.wall_thickness} m")
        self._check_edge_break("hole_edge_break", self.hole_edge_break, min(MAX_EDGE_BREAK, 0.5 * self.wall_thickness),
                               "at most 0.2 mm (ISO 13715 edge sizes) and half the wall thickness")
        peg_limit = min(MAX_EDGE_BREAK, 0.5 * self.peg_height)
        why = "at most 0.2 mm (ISO 13715 edge sizes) and half the peg height"
        if self.peg_edge_break > 0 and np.isfinite(self.peg_edge_break):
            from fitrl.envs.geometry import make_cross_section  # same layer; geometry imports nothing of fitrl

            inset = make_cross_section(self.shape, self.diameter, self.round_sides).max_inset()
            if inset < peg_limit:
                peg_limit, why = inset, f"the {self.shape} cross-section's inset limit"
        self._check_edge_break("peg_edge_break", self.peg_edge_break, peg_limit, why)

    @staticmethod
    def _check_edge_break(name: str, value: float, limit: float, why: str) -> None:
        v = float(value)
        if not (np.isfinite(v) and 0.0 <= v <= limit):
            raise ValueError(
                f"{name}={value!r} m ({v * 1e3:.4g} mm): expected [0, {limit * 1e3:.4g}] mm ({why})"
            )

    @property
    def hole_edge(self) -> float:
        """Size of the hole's 45° edge (m): the chamfer, or the edge break when there is no chamfer."""
        return self.chamfer if self.chamfer > 0 else self.hole_edge_break

    @property
    def top_face_depth(self) -> float:
        """Thickness of the stiff top face (m): ``top_face_thickness``, thinned to half a small edge.

        The stiff face is a modelling device (docs/simulator.md, "Contact parameters": it keeps a
        0.3 mm-offset peg from sinking into the soft rim); the soft 45° face below it keeps at least half the edge's height, so a
        peg that overlaps the wall by less than half the edge lands on the soft face (no ledge).
        """
        e = self.hole_edge
        return min(self.top_face_thickness, 0.5 * e) if e > 0 else self.top_face_thickness


#: allowed ``ContactConfig.impratio``: MuJoCo's default 1 to MuJoCo Menagerie's legged robots' 100
IMPRATIO_RANGE = (1.0, 100.0)


@dataclass(frozen=True)
class ContactConfig:
    """Measured MuJoCo settings for 10 µm fits (docs/simulator.md, "Contact parameters")."""

    timestep: float = 2e-4
    substeps: int = 25  # one control step = 5 ms
    iterations: int = 50
    ls_iterations: int = 20
    tolerance: float = 1e-10
    wall_solref: tuple[float, float] = (0.0008, 1.0)  # refit for the one-piece side: 71 N/mm
    wall_solimp: tuple[float, ...] = (0.9, 0.95, 0.001, 0.5, 2.0)
    stiff_solref: tuple[float, float] = (0.0004, 1.0)
    friction: float = 0.2
    #: the elliptic cone's frictional-to-normal impedance ratio (MuJoCo ``option/impratio``, default 1): above
    #: 1 the friction constraint is harder, so a contact loaded below its friction limit creeps less
    #: (MuJoCo's friction is velocity-regularised: no true stiction). Allowed [1, 100]: MuJoCo's default
    #: up to the value MuJoCo Menagerie's legged robots use to limit slip. 67.125: the calibrated cell's
    #: (fitrl.envs.cells; realistic-v1 and realistic-v0: 1).
    impratio: float = 67.125

    def __post_init__(self) -> None:
        if not (IMPRATIO_RANGE[0] <= self.impratio <= IMPRATIO_RANGE[1]):  # NaN fails too
            raise ValueError(f"contact.impratio={self.impratio!r} outside the allowed range "
                             f"[{IMPRATIO_RANGE[0]:g}, {IMPRATIO_RANGE[1]:g}]")


@dataclass(frozen=True)
class CupConfig:
    """Compliant suction cup between the flange and the peg (position-actuated joints)."""

    k_lateral: float = 5000.0  # N/m
    k_axial: float = 5000.0  # N/m
    k_rot: float = 2.0  # Nm/rad
    damping_ratio: float = 1.0  # kv = 2·ζ·sqrt(k·m), ≈ critical
    rot_armature: float = 1e-7
    sensor_lever: float = 53.18e-3  # O_S above the peg bottom (F/T sensor above the cup): the calibrated cell's (v0: 40 mm)


@dataclass(frozen=True)
class CameraConfig:
    """Two orthogonal side cameras (paper Fig. 3): cam1 at −y looks along +y, cam2 at +x along −x.

    1280 × 480 px at 100 px/mm spans 12.8 × 4.8 mm, so the 10 mm peg's outer silhouette edges are in
    view (see :mod:`fitrl.envs.vision` for why a 640 px image cannot measure e_x without a yaw bias).
    """

    scale_px_per_mm: float = 100.0
    width: int = 1280
    height: int = 480
    distance: float = 0.15  # camera to hole axis (m)
    elevation: float = 0.5e-3  # optical axis height above the hole mouth (m)

    def __post_init__(self) -> None:
        if not self.scale_px_per_mm > 0:
            raise ValueError(f"camera scale must be > 0 px/mm, got {self.scale_px_per_mm}")
        if self.width < 16 or self.height < 16:
            raise ValueError(f"camera resolution must be >= 16 px, got {self.width}x{self.height}")

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view that gives ``scale_px_per_mm`` at the hole axis."""
        half_h = 0.5 * self.height / (self.scale_px_per_mm * 1e3)
        return float(np.degrees(2.0 * np.arctan(half_h / self.distance)))


#: Largest success depth / start gap / rim depth an episode may be given (m): beyond the 5 mm peg.
MAX_EPISODE_DEPTH = 10e-3
#: ``EpisodeConfig.axial_reward_exempt``: where r_FM (Eq. 15) leaves F_z out for interference fits
AXIAL_REWARD_EXEMPT = ("interference", "past_rim")


@dataclass(frozen=True)
class EpisodeConfig:
    """Paper §3.2 / Table 2 / Eq. 15, docs/method.md §2.

    Episode geometry: the paper's stored Table 2 lost the "Assembly depth" value, so the start gap and the
    success depth H are free parameters of the cell (:mod:`fitrl.envs.cells`), fitted with the others so
    that FVFC-CP (k̂) reproduces the paper's FVFC-CP rows (``benchmarks/tools/calibrate_cell.py``,
    ``benchmarks/results/calibrate_cell.json``): start gap 0.9422 mm, H 3.049 mm, a travel of 3.99 mm
    (80 steps at 50 µm, the fastest aligned descent; FVFC-CP's T4 mean 82.1 against the paper's 81.2;
    the first fit, ``realistic-v1``: H 2.699 mm).
    The cell before the calibration (``realistic-v0``: 0.2 mm gap, H 3.6 mm, docs/episode_geometry.md)
    had the peg land on the hole's top face from most starts, which no row of the paper's Tables 4–5
    shows (FVFC-CP's T4 F_z 2.8 N against 0.47 N).
    ``rim_depth`` and ``force_filter_window`` are the failure limit's rule (:mod:`fitrl.envs.limits`).
    """

    success_depth: float = 3.049e-3  # H: the calibrated cell's (fitrl.envs.cells; realistic-v0: 3.6 mm)
    force_limit: tuple[float, ...] = (2.0, 2.0, 5.0, 0.2, 0.2, 0.2)  # |F'_S| bounds (N, Nm)
    vision_limit: tuple[float, ...] = (60.0, 60.0, 5.0, 5.0)  # |V_P| bounds (px, px, °, °)
    max_steps: int = 150  # T_max
    max_step_translation: float = 1e-4  # |Δp| clamp (m)
    max_step_rotation_deg: float = 0.2  # |Δθ| clamp
    start_gap: float = 0.9422e-3  # peg bottom above the hole mouth at reset (m): the calibrated cell's (v0: 0.2 mm)
    # the axial bound holds for interference fits only while the highest point of the peg's bottom edge
    # is less than this below the mouth (m): the peg is at the rim (fitrl.envs.limits); = the stiff
    # top face's thickness (GeometryConfig.top_face_thickness, 20 µm)
    rim_depth: float = 0.02e-3
    force_filter_window: int = 3  # control steps the failure limit's mean filter spans (F'_S, Eq. 4)
    # where Eq. 15's r_FM leaves F_z out (AXIAL_REWARD_EXEMPT, fitrl.envs.limits.axial_reward_exempt):
    # "interference" (every step of an interference fit, docs/method.md §2.3) | "past_rim" (an interference peg
    # only once the axial failure bound stops applying to it, the rule of fitrl.envs.limits)
    axial_reward_exempt: str = "interference"
    k_insert_per_mm: float = 2.0  # k_i
    k_force: float = 0.2  # k_F (1/N)
    k_moment: float = 2.0  # k_M (1/Nm)
    step_penalty: float = 0.05  # k_stp
    success_reward: float = 20.0  # k_s
    failure_reward: float = -10.0  # k_f
    # docs/method.md §2.2 counts T_max among the failures; the step stays a truncation (bootstrapped) but is
    # paid like one: without it a slow T1/T2 insertion costs nothing beyond 0.05 per step
    timeout_reward: float = -10.0
    fault_speed: float = 5.0  # peg speed (m/s) that counts as an ejection (contact spikes reach ~1 m/s)

    def __post_init__(self) -> None:
        lim = MAX_EPISODE_DEPTH * 1e3
        for name, lo_open in (("success_depth", True), ("start_gap", False), ("rim_depth", False)):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and np.isfinite(v) and (v > 0 if lo_open else v >= 0)
            if not (ok and v <= MAX_EPISODE_DEPTH):
                bracket = "(0" if lo_open else "[0"
                raise ValueError(f"{name}={v!r} m: expected a number in {bracket}, {lim:g}] mm")
        if not self.rim_depth < self.success_depth:
            raise ValueError(f"rim_depth={self.rim_depth!r} m: expected < success_depth={self.success_depth!r} m "
                             "(the peg is at the rim only before it is inserted)")
        if self.axial_reward_exempt not in AXIAL_REWARD_EXEMPT:
            raise ValueError(f"axial_reward_exempt={self.axial_reward_exempt!r}: expected one of "
                             f"{', '.join(AXIAL_REWARD_EXEMPT)}")
        if isinstance(self.force_filter_window, bool) or not isinstance(self.force_filter_window, (int, np.integer)) \
                or not 1 <= self.force_filter_window <= 50:
            raise ValueError(f"force_filter_window={self.force_filter_window!r}: expected an integer in [1, 50] steps")

    @classmethod
    def from_mm(cls, **kw) -> EpisodeConfig:
        """The defaults with ``success_depth_mm``, ``start_gap_mm``, ``rim_depth_mm`` given in mm (YAML's unit)
        and ``axial_reward_exempt`` as is.

        Examples:
            >>> EpisodeConfig.from_mm(success_depth_mm=4.0).success_depth
            0.004
            >>> EpisodeConfig.from_mm(axial_reward_exempt="past_rim").axial_reward_exempt
            'past_rim'
        """
        allowed = ("success_depth_mm", "start_gap_mm", "rim_depth_mm", "axial_reward_exempt")
        bad = sorted(set(kw) - set(allowed))
        if bad:
            raise ValueError(f"EpisodeConfig.from_mm: unknown key(s) {bad}; allowed: {', '.join(allowed)}")
        si = {}
        for k, v in kw.items():
            if k == "axial_reward_exempt":
                si[k] = v
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{k}={v!r}: expected a number of mm")
            si[k[:-3]] = float(v) / 1e3  # / 1e3, not * 1e-3: 3.6 mm gives exactly 3.6e-3 m
        return cls(**si)

    @property
    def travel(self) -> float:
        """Axial travel from the start to success, start_gap + H (m)."""
        return self.start_gap + self.success_depth

    def min_steps(self, step: float = 5e-5) -> int:
        """Fewest control steps to success descending ``step`` (m, default |Δz_ref| of Table 2) a step."""
        if not (np.isfinite(step) and 0 < step <= self.max_step_translation):
            raise ValueError(f"step={step!r} m: expected a number in (0, {self.max_step_translation:g}] m "
                             "(the per-step translation clamp)")
        return int(np.ceil(round(self.travel / step, 9)))


@dataclass(frozen=True)
class SimConfig:
    geometry: GeometryConfig = field(default_factory=GeometryConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    cup: CupConfig = field(default_factory=CupConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)


def check_fit_amount(fit: float) -> float:
    """Validate a fit amount f (m) and return it as float."""
    f = float(fit)
    if not np.isfinite(f) or abs(f) > MAX_ABS_FIT:
        raise ValueError(
            f"fit amount {fit!r} m ({f * 1e3:.4g} mm) outside the physically sensible range "
            f"[-{MAX_ABS_FIT * 1e3:g}, {MAX_ABS_FIT * 1e3:g}] mm"
        )
    return f
