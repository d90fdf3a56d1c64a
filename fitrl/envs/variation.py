"""Per-episode physical variation that a real batch setup has and an ideal simulator lacks.

Every factor is drawn from the episode seed (so an episode replays exactly) and can be switched off
on its own. ``VariationConfig.realistic()`` is the default for training and evaluation;
``VariationConfig.none()`` is the ideal simulator of the physics tests.

========================  =====================================  ===========================================
factor                    default range (realistic)              physical source
========================  =====================================  ===========================================
friction                  μ ~ U[0.15, 0.30] per part             machined steel on steel, lubricated → dry
cup_stiffness             scale ~ U[0.7, 1.3] per grasp          suction-cup regrasp: seal and lip spread ±30 %
grasp                     offset U±0.03 mm, tilt U±0.1° per      peg seated off-centre in the cup
                          grasp (unknown to the robot)
ft_noise                  σ = resolution/4, white, per axis:     6-axis F/T sensor noise (``FT_SENSOR``, below):
                          F 3.1, 3.1, 6.3 mN; M 0.19 mNm         the ±2σ (95 %) band is one datasheet step
ft_bias                   U± half a resolution step per axis     tare residual: the sensor is tared in free air
                          and episode (6.3 / 13 mN, 0.38 mNm)    before each insertion, down to its resolution
ft_drift                  U± half a step per second (≤ 0.38      strain-gauge drift left after that tare
                          step over T_max = 0.75 s)              within one short episode (upper bound)
camera                    bias U±0.03 mm, U±0.2°; noise σ 1 px;  hand–eye / camera calibration error, pixel
                          dropout 20 %                           noise, lost edge detections (fitrl.transforms)
robot                     offset U±0.05 mm per episode; per-step UR10 repeatability ±0.05–0.1 mm (ISO 9283),
                          tracking σ 3 µm, 0.005°               servo tracking error
latency                   0 or 1 control step (p = 0.5)          controller → robot command pipeline
form_error                per-side U±2 µm of the hole polygon   form tolerance of the hexagon beyond f
========================  =====================================  ===========================================

The F/T factors are calibrated to a named sensor, ``FT_SENSOR`` = ATI Gamma SI-65-5 (ranges
F_x,y ±65 N, F_z ±200 N, T ±5 Nm; resolution F_x,y 1/80 N, F_z 1/40 N, T_x,y,z 1/1333 Nm: ATI
Industrial Automation, F/T *Transducer Section* manual, document 9610-05-1033, Gamma calibrations, and
the Gamma product page ati-ia.com/products/ft/ft_models.aspx?id=Gamma). ATI quotes the resolution as the
effective resolution after dropping four counts of noise, i.e. one step is the width of the noise band,
so the white noise is given σ = resolution/4 (±2σ, 95 % of the samples, spans one step). Taring
before each insertion leaves an offset within ± half a step (the tare cannot resolve less); a drift
of at most half a step per second bounds what is left of thermal drift within a ≤ 0.75 s episode
(an assumption: ATI gives no short-term drift figure). The paper's sensor, an SRI M3815B
(Sunrise Instruments), is a strain-gauge 6-axis F/M sensor of the same class; its datasheet figures
could not be read from the sources available here, so the ATI figures stand in for it. Whatever the
sensor, one source of noise feeds both the metrics and the policy: the env adds it to
``("sensor", "wrench")`` and :class:`fitrl.transforms.InsertionPointForce` mean-filters that signal for
the controller and the state. The previous, coarser model (σ 0.05 N / 2.5e-3 Nm, bias ±0.1 N /
±5e-3 Nm, drift ±0.1 N/s / ±5e-3 Nm/s, all axes) is ``LEGACY_FT``. A still peg's mean max |F|, |M|
per axis (filtered, at O_P, 50–150 steps) was 0.11–0.14 N, 0.005–0.008 Nm under it (raw 0.17–0.20 N),
at the paper's smallest reported peaks (0.18 N, 0.002 Nm); with ``FT_SENSOR`` it is 0.007–0.017 N,
0.0004–0.0006 Nm (``benchmarks/results/force_floor.json``).

Examples:
    >>> cfg = VariationConfig.realistic()
    >>> v = sample_variation(cfg, np.random.default_rng(0))
    >>> 0.15 <= v.friction <= 0.30
    True
    >>> cfg.ft_noise_force                          # σ per axis (N), from FT_SENSOR
    (0.003125, 0.003125, 0.00625)
    >>> round(cfg.ft_noise_moment[2], 7)            # Nm
    0.0001875
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

FACTORS = ("friction", "cup_stiffness", "grasp", "ft_noise", "ft_bias", "ft_drift", "camera", "robot", "latency",
           "form_error")


def _check_range(name: str, lo: float, hi: float, positive: bool = False) -> None:
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError(f"{name}: range [{lo}, {hi}] must be finite")
    if lo > hi:
        raise ValueError(f"{name}: range low {lo} > high {hi}")
    if positive and lo <= 0:
        raise ValueError(f"{name}: values must be > 0, got low {lo}")


def _check_nonneg(name: str, value: float) -> None:
    if not (np.isfinite(value) and value >= 0):
        raise ValueError(f"{name}: must be a finite value >= 0, got {value}")


@dataclass(frozen=True)
class FTSensorSpec:
    """A 6-axis F/T sensor's datasheet resolution (sensor frame) and where it comes from.

    ``resolution`` = (F_x, F_y, F_z in N, T_x, T_y, T_z in Nm). :meth:`variation_ranges` turns it into
    the ``ft_*`` fields of :class:`VariationConfig`: noise σ = ``noise_per_step`` × resolution, tare
    residual U± ``bias_steps`` × resolution, drift U± ``drift_steps_per_s`` × resolution per second.
    """

    name: str
    resolution: tuple[float, float, float, float, float, float]
    source: str
    noise_per_step: float = 0.25  # σ / resolution: ±2σ spans one step
    bias_steps: float = 0.5  # tare residual within ± half a step
    drift_steps_per_s: float = 0.5

    def __post_init__(self) -> None:
        if len(self.resolution) != 6 or not all(np.isfinite(r) and r > 0 for r in self.resolution):
            raise ValueError(f"FTSensorSpec {self.name!r}: resolution={self.resolution}: expected 6 finite values > 0")
        for k in ("noise_per_step", "bias_steps", "drift_steps_per_s"):
            _check_nonneg(f"FTSensorSpec.{k}", getattr(self, k))

    def variation_ranges(self) -> dict[str, tuple[float, float, float]]:
        r = np.asarray(self.resolution, dtype=float)

        def axes(scale: float, sl: slice) -> tuple[float, float, float]:
            return tuple(float(x) for x in r[sl] * scale)

        out = {}
        for field_, scale in (("noise", self.noise_per_step), ("bias", self.bias_steps), ("drift", self.drift_steps_per_s)):
            out[f"ft_{field_}_force"] = axes(scale, slice(0, 3))
            out[f"ft_{field_}_moment"] = axes(scale, slice(3, 6))
        return out


#: The sensor the F/T factors are calibrated to (see the module doc for the citation).
FT_SENSOR = FTSensorSpec(
    name="ATI Gamma SI-65-5",
    resolution=(1 / 80, 1 / 80, 1 / 40, 1 / 1333, 1 / 1333, 1 / 1333),
    source="ATI Industrial Automation, F/T Transducer Section manual (document 9610-05-1033), Gamma SI-65-5 "
           "calibration: resolution Fx,Fy 1/80 N, Fz 1/40 N, Tx,Ty,Tz 1/1333 Nm (effective resolution after "
           "dropping four counts of noise)",
)

#: The F/T model before the recalibration (all axes alike), kept for before/after measurements.
LEGACY_FT = {"ft_noise_force": 0.05, "ft_noise_moment": 2.5e-3, "ft_bias_force": 0.1, "ft_bias_moment": 5e-3,
             "ft_drift_force": 0.1, "ft_drift_moment": 5e-3}

_FT_FIELDS = tuple(FT_SENSOR.variation_ranges())
_FT_DEFAULT = FT_SENSOR.variation_ranges()


def _axes3(name: str, value) -> tuple[float, float, float]:
    """A per-axis (x, y, z) F/T range from a scalar (all three axes) or three values."""
    v = np.atleast_1d(np.asarray(value, dtype=float)).reshape(-1)
    if v.size == 1:
        v = np.repeat(v, 3)
    if v.size != 3:
        raise ValueError(f"{name}={value!r}: expected one value or three (x, y, z)")
    if not np.all(np.isfinite(v) & (v >= 0)):
        raise ValueError(f"{name}={value!r}: expected finite values >= 0")
    return tuple(float(x) for x in v)


@dataclass(frozen=True)
class VariationConfig:
    """Ranges of each factor and which factors are on (``enabled``). Units SI (m, rad, N, Nm, s)."""

    enabled: tuple[str, ...] = FACTORS
    # friction, cup_stiffness_scale, camera_bias_*: the calibrated cell's (fitrl.envs.cells, configs/cells/realistic.yaml;
    # tests/test_cells.py checks they agree); the cell before the calibration: env.cell=realistic-v0
    friction: tuple[float, float] = (0.0826, 0.2326)
    cup_stiffness_scale: tuple[float, float] = (1.11713, 2.07467)
    grasp_offset: float = 0.03e-3
    grasp_tilt_deg: float = 0.1
    # F/T sensor (per axis x, y, z; a scalar means all three): noise σ (N, Nm), tare residual U± (N, Nm),
    # drift U± (N/s, Nm/s); defaults from FT_SENSOR (ATI Gamma SI-65-5)
    ft_noise_force: tuple[float, float, float] = _FT_DEFAULT["ft_noise_force"]
    ft_noise_moment: tuple[float, float, float] = _FT_DEFAULT["ft_noise_moment"]
    ft_bias_force: tuple[float, float, float] = _FT_DEFAULT["ft_bias_force"]
    ft_bias_moment: tuple[float, float, float] = _FT_DEFAULT["ft_bias_moment"]
    ft_drift_force: tuple[float, float, float] = _FT_DEFAULT["ft_drift_force"]
    ft_drift_moment: tuple[float, float, float] = _FT_DEFAULT["ft_drift_moment"]
    camera_bias_mm: float = 0.135
    camera_bias_deg: float = 0.21875
    camera_noise_px: float = 1.0
    camera_dropout: float = 0.2
    robot_offset: float = 0.05e-3
    robot_tracking: float = 3e-6
    robot_tracking_deg: float = 0.005
    latency_prob: float = 0.5
    form_error: float = 2e-6
    control_dt: float = 5e-3
    max_steps: int = 150

    def __post_init__(self) -> None:
        unknown = [f for f in self.enabled if f not in FACTORS]
        if unknown:
            raise ValueError(f"unknown variation factor(s) {unknown}; allowed: {', '.join(FACTORS)}")
        _check_range("friction", *self.friction, positive=True)
        _check_range("cup_stiffness_scale", *self.cup_stiffness_scale, positive=True)
        for name in _FT_FIELDS:
            object.__setattr__(self, name, _axes3(name, getattr(self, name)))
        for f in fields(self):
            if f.name in ("enabled", "friction", "cup_stiffness_scale", "max_steps") or f.name in _FT_FIELDS:
                continue
            _check_nonneg(f.name, getattr(self, f.name))
        if self.camera_dropout > 1 or self.latency_prob > 1:
            raise ValueError(f"camera_dropout and latency_prob must be in [0, 1], got "
                             f"{self.camera_dropout}, {self.latency_prob}")

    @classmethod
    def none(cls) -> "VariationConfig":
        return cls(enabled=())

    @classmethod
    def realistic(cls, **overrides) -> "VariationConfig":
        return cls(**overrides)

    @classmethod
    def only(cls, *factors: str, **overrides) -> "VariationConfig":
        """One factor (or a few) at a time, for ablations."""
        return cls(enabled=tuple(factors), **overrides)

    @classmethod
    def from_name(cls, name: str, **overrides) -> "VariationConfig":
        if name == "none":
            return cls.none()
        if name == "realistic":
            return cls.realistic(**overrides)
        if name in FACTORS:
            return cls.only(name, **overrides)
        raise ValueError(f"unknown variation {name!r}; allowed: none, realistic, or one factor of {', '.join(FACTORS)}")

    def on(self, factor: str) -> bool:
        return factor in self.enabled


@dataclass
class EpisodeVariation:
    """The drawn values of one episode (logged, so a failure can be replayed)."""

    friction: float | None = None
    cup_stiffness_scale: np.ndarray | None = None
    grasp_offset: np.ndarray = field(default_factory=lambda: np.zeros(6))
    ft_bias: np.ndarray = field(default_factory=lambda: np.zeros(6))
    ft_drift: np.ndarray = field(default_factory=lambda: np.zeros(6))
    ft_noise: np.ndarray | None = None  # [T+1, 6]
    robot_errors: np.ndarray | None = None  # [T+1, 6], per-episode offset included
    latency_steps: int = 0
    form_error: np.ndarray | None = None  # per-side shift (m)
    camera_bias: np.ndarray = field(default_factory=lambda: np.zeros(4))  # px, px, °, ° at 1 px/mm·1e-3…
    control_dt: float = 5e-3

    @classmethod
    def nominal(cls) -> "EpisodeVariation":
        return cls()

    def summary(self) -> dict:
        """Scalars for the per-episode log."""
        out = {"friction": self.friction, "latency_steps": self.latency_steps}
        if self.cup_stiffness_scale is not None:
            out["cup_stiffness_scale_lat"] = float(self.cup_stiffness_scale[0])
            out["cup_stiffness_scale_rot"] = float(self.cup_stiffness_scale[3])
        out.update({f"ft_bias_{i}": float(b) for i, b in enumerate(self.ft_bias)})
        out.update({f"grasp_{i}": float(b) for i, b in enumerate(self.grasp_offset)})
        out.update({f"camera_bias_{i}": float(b) for i, b in enumerate(self.camera_bias)})
        return out


def sample_variation(cfg: VariationConfig, rng: np.random.Generator, num_sides: int = 6) -> EpisodeVariation:
    """Draw one episode's variation. Always consumes the same random numbers whatever is enabled,
    so switching one factor off leaves the others' draws unchanged (clean one-at-a-time ablations)."""
    t = cfg.max_steps + 1
    u = lambda lo, hi, size=None: rng.uniform(lo, hi, size)  # noqa: E731
    mu = u(*cfg.friction)
    k_lat, k_rot = u(*cfg.cup_stiffness_scale), u(*cfg.cup_stiffness_scale)
    g_off = u(-1, 1, 2) * cfg.grasp_offset
    g_tilt = np.deg2rad(u(-1, 1, 2) * cfg.grasp_tilt_deg)
    f_scale = np.array(cfg.ft_noise_force + cfg.ft_noise_moment)  # per axis, sensor frame
    noise = rng.standard_normal((t, 6)) * f_scale
    b_scale = np.array(cfg.ft_bias_force + cfg.ft_bias_moment)
    bias = u(-1, 1, 6) * b_scale
    d_scale = np.array(cfg.ft_drift_force + cfg.ft_drift_moment)
    drift = u(-1, 1, 6) * d_scale
    cam = u(-1, 1, 4) * np.array([cfg.camera_bias_mm, cfg.camera_bias_mm, cfg.camera_bias_deg, cfg.camera_bias_deg])
    r_off = u(-1, 1, 3) * cfg.robot_offset
    r_trk = rng.standard_normal((t, 6)) * np.array([cfg.robot_tracking] * 3 + [np.deg2rad(cfg.robot_tracking_deg)] * 3)
    lat = int(rng.uniform() < cfg.latency_prob)
    form = u(-1, 1, num_sides) * cfg.form_error

    v = EpisodeVariation(control_dt=cfg.control_dt)
    if cfg.on("friction"):
        v.friction = float(mu)
    if cfg.on("cup_stiffness"):
        v.cup_stiffness_scale = np.array([k_lat] * 3 + [k_rot] * 3)
    if cfg.on("grasp"):
        v.grasp_offset = np.array([g_off[0], g_off[1], 0.0, g_tilt[0], g_tilt[1], 0.0])
    if cfg.on("ft_noise"):
        v.ft_noise = noise
    if cfg.on("ft_bias"):
        v.ft_bias = bias
    if cfg.on("ft_drift"):
        v.ft_drift = drift
    if cfg.on("camera"):
        v.camera_bias = cam  # mm, mm, °, ° (converted to px by the vision transform)
    if cfg.on("robot"):
        r = r_trk.copy()
        r[:, :3] += r_off
        v.robot_errors = r
    if cfg.on("latency"):
        v.latency_steps = lat
    if cfg.on("form_error"):
        v.form_error = form
    return v


def variation_from_dict(d: dict | str | None) -> VariationConfig:
    """Build from a config mapping ``{"mode": "realistic", "enabled": [...], <range overrides>}``."""
    if d is None:
        return VariationConfig.realistic()
    if isinstance(d, str):
        return VariationConfig.from_name(d)
    d = dict(d)
    mode = d.pop("mode", "realistic")
    allowed = {f.name for f in fields(VariationConfig)}
    unknown = set(d) - allowed
    if unknown:
        raise ValueError(f"unknown variation key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    for k in ("friction", "cup_stiffness_scale"):
        if k in d:
            d[k] = tuple(d[k])
    if "enabled" in d:
        d["enabled"] = tuple(d["enabled"])
    if mode == "none":
        return VariationConfig(**{**d, "enabled": ()})
    if mode != "realistic":
        raise ValueError(f"variation mode must be none or realistic, got {mode!r}")
    return VariationConfig(**d)


__all__ = ["FACTORS", "FT_SENSOR", "FTSensorSpec", "LEGACY_FT", "VariationConfig", "EpisodeVariation", "sample_variation",
           "variation_from_dict", "variation_from_name", "asdict", "replace"]


def variation_from_name(name: str, overrides: dict | None = None) -> "VariationConfig":
    """``none`` | ``realistic`` | one factor name, with optional range overrides."""
    if not isinstance(name, str):
        raise ValueError(f"env.variation={name!r}: expected none, realistic or a factor name")
    if not overrides:
        return VariationConfig.from_name(name)
    if name in ("none", "realistic"):
        return variation_from_dict({"mode": name, **overrides})
    if name in FACTORS:
        return variation_from_dict({"mode": "realistic", "enabled": [name], **overrides})
    return VariationConfig.from_name(name)  # raises with the allowed names
