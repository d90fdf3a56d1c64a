"""Vision features V_P as a TorchRL transform, with the camera's noise, dropout and calibration bias.

**[reconstructed]** (docs/method.md §3.3, Eq. 6; definitions in :mod:`fitrl.envs.vision`).

``VisionFeatures`` reads ("privileged", "peg_pose") and "episode_seed" and writes

==========================  ======  ===========================================================
key                         shape   meaning
==========================  ======  ===========================================================
("vision", "features")      [N, 4]  V_P = [e_x px, e_y px, e_α °, e_β °] (float32)
("vision", "valid")         [N, 1]  bool: both cameras delivered a fresh detection this step
("vision", "valid_cam")     [N, 2]  bool per camera: cam1 (→ e_x, e_β), cam2 (→ e_y, e_α)
==========================  ======  ===========================================================

A camera whose detection is missing this step (its view lost the features, or a dropout) is flagged
invalid and its two features **hold their last valid value** (zero before the first valid detection
of the episode); features are never zero with valid = True by construction.

Measurement model (per camera detection, in this order):

1. the features: ``mode="analytic"`` — pinhole projection of the visible edge points
   (:class:`fitrl.envs.vision.AnalyticVision`, occlusion included: once the peg bottom is inside the
   hole, the centre and angle come from the visible silhouette); ``mode="rendered"`` — render both
   cameras of each slot (``env.sim.models[i]``, ``env.sim.batch.get_data(i)``) and extract with
   OpenCV (:class:`fitrl.envs.vision.RenderedVision`; ≈ 50 ms per slot and step on this CPU);
2. + a per-episode calibration bias, uniform ±``bias_mm`` (× the scale → px) and ±``bias_deg``;
3. + white noise, σ = ``noise_px`` on the pixel features and ``noise_px · noise_deg_per_px`` on the
   angles (0.1 °/px by default: a line fit over ≈ 800 px);
4. pixel features rounded to whole pixels (``quantize``);
5. dropout: each camera's detection is lost with probability ``dropout``.

Seeding: at reset each reset row draws its bias from ``SeedSequence([episode_seed, 0x7615])`` and
keeps that generator for the per-step noise and dropout (a fixed count of draws per step), so the
same episode seed and actions give the same features, whatever the other rows do.

Bias source (``bias_source``): ``"auto"`` (default) uses the env's drawn
``EpisodeVariation.camera_bias`` (mm, mm, °, °; logged in the episode summary) when this config has
a non-zero bias and the env's variation has ``camera`` on, otherwise draws it from the seed with
this config's ranges; ``"seed"`` always draws; ``"env"`` requires the env's value.

Examples:
    >>> from torchrl.envs import TransformedEnv
    >>> from fitrl.envs import PegInHoleEnv, FitRange, decompose_fit_range
    >>> base = PegInHoleEnv(decompose_fit_range(FitRange()), num_envs=2, seed=0)
    >>> env = TransformedEnv(base, VisionFeatures(base.config.camera))
    >>> td = env.reset()
    >>> td["vision", "features"].shape, td["vision", "valid"].shape
    (torch.Size([2, 4]), torch.Size([2, 1]))
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs.transforms import Transform

from fitrl.envs.config import CameraConfig, GeometryConfig, SimConfig
from fitrl.envs.geometry import make_cross_section
from fitrl.envs.variation import VariationConfig
from fitrl.envs.vision import FEATURE_INDEX, AnalyticVision, RenderedVision, camera_pair, check_model_camera, check_scale

__all__ = ["VisionConfig", "VisionFeatures"]

MODES = ("analytic", "rendered")
BIAS_SOURCES = ("auto", "seed", "env")
_STREAM = 0x7615  # seed-sequence stream of the vision noise (independent of the env's draws)
#: columns of V_P each camera delivers (cam1: e_x, e_β; cam2: e_y, e_α)
_CAM_COLS = (list(FEATURE_INDEX["cam1"]), list(FEATURE_INDEX["cam2"]))


@dataclass(frozen=True)
class VisionConfig:
    """Camera measurement model of :class:`VisionFeatures` (defaults: the realistic variation)."""

    mode: str = "analytic"
    noise_px: float = 1.0
    noise_deg_per_px: float = 0.1
    quantize: bool = True
    dropout: float = 0.2
    bias_mm: float = VariationConfig.camera_bias_mm
    bias_deg: float = VariationConfig.camera_bias_deg
    bias_source: str = "auto"
    margin_px: float = 4.0
    min_edge_px: float = 20.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"vision mode must be one of {', '.join(MODES)}; got {self.mode!r}")
        if self.bias_source not in BIAS_SOURCES:
            raise ValueError(f"bias_source must be one of {', '.join(BIAS_SOURCES)}; got {self.bias_source!r}")
        for name in ("noise_px", "noise_deg_per_px", "bias_mm", "bias_deg", "margin_px", "min_edge_px"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"vision {name} must be a finite value >= 0, got {v!r}")
        if not 0.0 <= self.dropout <= 1.0:
            raise ValueError(f"vision dropout must be a probability in [0, 1], got {self.dropout!r}")

    @classmethod
    def none(cls, mode: str = "analytic", **overrides) -> "VisionConfig":
        """Noise-free, never dropped, unbiased, not quantised: the exact features."""
        return cls(**{"mode": mode, "noise_px": 0.0, "quantize": False, "dropout": 0.0, "bias_mm": 0.0,
                      "bias_deg": 0.0, **overrides})

    @classmethod
    def from_variation(cls, variation: VariationConfig, mode: str = "analytic", **overrides) -> "VisionConfig":
        """The camera part of a :class:`VariationConfig`: its ranges when ``camera`` is on, else none."""
        if not variation.on("camera"):
            return cls.none(mode, **overrides)
        return cls(**{"mode": mode, "noise_px": variation.camera_noise_px, "dropout": variation.camera_dropout,
                      "bias_mm": variation.camera_bias_mm, "bias_deg": variation.camera_bias_deg, **overrides})

    @property
    def has_bias(self) -> bool:
        return self.bias_mm > 0 or self.bias_deg > 0


def _rng_for(seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed) % 2**64, _STREAM]))


class VisionFeatures(Transform):
    """Observation transform: peg pose → V_P with the camera's errors (see module doc).

    Args:
        camera: the camera config the env's model was built with (scale, resolution); default
            the env's (``parent.base_env.config.camera``) or :class:`CameraConfig`.
        config: the measurement model (:class:`VisionConfig`; default the realistic one).
        mode: overrides ``config.mode`` (``"analytic"`` | ``"rendered"``).
        geometry: peg geometry for the analytic visibility test (default the env's).
        pose_key: input key of the poses.
        seed_key: input key of the per-episode noise seeds.
        features_key: output key of the features.
        valid_key: output key of the validity flags.
        valid_cam_key: output key of the per-camera validity flags.
    """

    def __init__(
        self,
        camera: CameraConfig | None = None,
        config: VisionConfig | None = None,
        *,
        mode: str | None = None,
        geometry: GeometryConfig | None = None,
        pose_key: NestedKey = ("privileged", "peg_pose"),
        seed_key: NestedKey = "episode_seed",
        features_key: NestedKey = ("vision", "features"),
        valid_key: NestedKey = ("vision", "valid"),
        valid_cam_key: NestedKey = ("vision", "valid_cam"),
    ) -> None:
        config = config or VisionConfig()
        if mode is not None:
            config = replace(config, mode=mode)
        if camera is not None:
            check_scale(getattr(camera, "scale_px_per_mm", float("nan")))
        super().__init__(in_keys=[pose_key, seed_key], out_keys=[features_key, valid_key, valid_cam_key])
        self.config = config
        self._camera = camera
        self._geometry = geometry
        self.pose_key, self.seed_key = pose_key, seed_key
        self.features_key, self.valid_key, self.valid_cam_key = features_key, valid_key, valid_cam_key
        self._analytic: AnalyticVision | None = None
        self._rendered: RenderedVision | None = None
        self._rngs: list[np.random.Generator | None] = []
        self._started = np.zeros(0, dtype=bool)  # rows whose episode generator exists
        self._bias = np.zeros((0, 4))
        self._last = np.zeros((0, 4))
        self._out_valid = np.zeros((0, 2), dtype=bool)
        self._data_cache: dict[int, object] = {}

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_variation(cls, variation: VariationConfig | None, camera_cfg: CameraConfig | None = None,
                       mode: str = "analytic", **kwargs) -> "VisionFeatures":
        """The camera model of ``variation`` (``VariationConfig.none()`` → exact features).

        ``kwargs`` that name :class:`VisionConfig` fields override it; the rest go to ``__init__``.
        """
        names = {f.name for f in fields(VisionConfig)}
        over = {k: kwargs.pop(k) for k in list(kwargs) if k in names}
        cfg = VisionConfig.from_variation(variation or VariationConfig.none(), mode=mode, **over)
        return cls(camera_cfg, cfg, **kwargs)

    @property
    def mode(self) -> str:
        return self.config.mode

    def _base_env(self):
        p = self.parent
        while p is not None and hasattr(p, "base_env"):
            p = p.base_env
        return p

    @property
    def camera(self) -> CameraConfig:
        if self._camera is None:
            env = self._base_env()
            cfg = getattr(env, "config", None)
            self._camera = cfg.camera if isinstance(cfg, SimConfig) else CameraConfig()
            check_scale(self._camera.scale_px_per_mm)
        return self._camera

    def _analytic_model(self) -> AnalyticVision:
        if self._analytic is None:
            env = self._base_env()
            cfg = getattr(env, "config", None)
            geom = self._geometry or (cfg.geometry if isinstance(cfg, SimConfig) else GeometryConfig())
            sim = getattr(env, "sim", None)
            model = sim.models[0] if sim is not None and getattr(sim, "models", None) else None
            cam = self.camera
            if model is not None:
                check_model_camera(model, cam)
            poly = make_cross_section(geom.shape, geom.diameter, geom.round_sides)
            self._analytic = AnalyticVision(camera_pair(cam, model), poly, geom.peg_height,
                                            margin_px=self.config.margin_px, min_edge_px=self.config.min_edge_px)
        return self._analytic

    # -- measurement --------------------------------------------------------------------------
    def _exact(self, td: TensorDictBase, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free features [len(rows), 4] and per-camera validity [len(rows), 2]."""
        if self.config.mode == "analytic":
            pose = td.get(self.pose_key).detach().reshape(-1, 6).cpu().numpy().astype(np.float64)
            res = self._analytic_model().features(pose if len(rows) == len(pose) else pose[rows])
            return res.features, res.valid
        env = self._base_env()
        sim = getattr(env, "sim", None)
        if sim is None or not hasattr(sim, "batch"):
            raise RuntimeError("VisionFeatures(mode='rendered') needs a PegInHoleEnv parent (env.sim.models, "
                               "env.sim.batch.get_data)")
        if self._rendered is None:
            self._rendered = RenderedVision(self.camera)
        feats = np.zeros((len(rows), 4))
        valid = np.zeros((len(rows), 2), dtype=bool)
        for k, i in enumerate(rows):
            i = int(i)
            data = sim.batch.get_data(i, self._data_cache.get(i))
            self._data_cache[i] = data
            feats[k], valid[k], _, _ = self._rendered.features(sim.models[i], data)
        return feats, valid

    def _begin_episode(self, rows: np.ndarray, seeds: np.ndarray) -> None:
        c = self.config
        scale = self.camera.scale_px_per_mm
        span = np.array([c.bias_mm * scale, c.bias_mm * scale, c.bias_deg, c.bias_deg])
        env = self._base_env()
        env_var = getattr(env, "episode_variation", None)
        env_on = env_var is not None and getattr(env, "variation", None) is not None and env.variation.on("camera")
        if c.bias_source == "env" and not env_on:
            raise RuntimeError("bias_source='env' needs a parent env whose variation has 'camera' on")
        use_env = c.bias_source == "env" or (c.bias_source == "auto" and c.has_bias and env_on)
        for i, seed in zip(rows, seeds):
            rng = _rng_for(int(seed))
            drawn = rng.uniform(-1.0, 1.0, 4) * span  # always drawn: a fixed stream whatever the source
            if use_env:
                b = np.asarray(env_var[int(i)].camera_bias, dtype=np.float64)
                drawn = np.array([b[0] * scale, b[1] * scale, b[2], b[3]])
            self._rngs[int(i)] = rng
            self._bias[i] = drawn
            self._last[i] = 0.0
            self._started[i] = True

    def _measure(self, exact: np.ndarray, valid: np.ndarray, rows: np.ndarray) -> None:
        """Apply bias, noise, quantisation and dropout to ``rows``; update the held values.

        Each row draws from its own generator (4 normals, then 2 uniforms, per step); the rest is one
        vectorised pass over the rows."""
        c = self.config
        k = len(rows)
        z, u = np.empty((k, 4)), np.empty((k, 2))
        for j, i in enumerate(rows.tolist()):
            rng = self._rngs[i]
            z[j] = rng.standard_normal(4)
            u[j] = rng.random(2)
        sigma = np.array([c.noise_px, c.noise_px, c.noise_px * c.noise_deg_per_px, c.noise_px * c.noise_deg_per_px])
        meas = exact + self._bias[rows] + z * sigma
        if c.quantize:
            meas[:, :2] = np.round(meas[:, :2])
        ok = valid & (u >= c.dropout) if c.dropout > 0 else valid.copy()
        last = self._last[rows]
        for cam in range(2):
            cols = _CAM_COLS[cam]
            last[:, cols] = np.where(ok[:, cam:cam + 1], meas[:, cols], last[:, cols])
        self._last[rows] = last
        self._out_valid[rows] = ok

    def _ensure_state(self, n: int) -> None:
        if len(self._rngs) != n:
            self._rngs = [None] * n
            self._started = np.zeros(n, dtype=bool)
            self._bias = np.zeros((n, 4))
            self._last = np.zeros((n, 4))
            self._out_valid = np.zeros((n, 2), dtype=bool)

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        shape = td.batch_size
        valid = self._out_valid
        td.set(self.features_key, torch.from_numpy(self._last.astype(np.float32)).reshape(*shape, 4))
        td.set(self.valid_cam_key, torch.from_numpy(valid.copy()).reshape(*shape, 2))
        td.set(self.valid_key, torch.from_numpy(valid.all(-1, keepdims=True)).reshape(*shape, 1))
        return td

    def _seeds(self, td: TensorDictBase, n: int) -> np.ndarray:
        seed = td.get(self.seed_key, None)
        if seed is None:
            raise KeyError(f"VisionFeatures: {self.seed_key!r} not found; the env must emit the episode seed")
        return seed.reshape(n).cpu().numpy().astype(np.int64)

    # -- TorchRL hooks ------------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None, tensordict_reset: TensorDictBase) -> TensorDictBase:
        n = int(np.prod(tensordict_reset.batch_size)) if len(tensordict_reset.batch_size) else 1
        self._ensure_state(n)
        mask = None if tensordict is None else tensordict.get("_reset", None)
        rows = np.arange(n) if mask is None else np.flatnonzero(mask.reshape(n).cpu().numpy())
        missing = np.flatnonzero(~self._started)  # never started: start them too
        rows = np.union1d(rows, missing).astype(np.int64)
        if len(rows):
            self._begin_episode(rows, self._seeds(tensordict_reset, n)[rows])
            exact, valid = self._exact(tensordict_reset, rows)
            self._measure(exact, valid, rows)
        return self._write(tensordict_reset)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        shape = next_tensordict.batch_size
        n = int(np.prod(shape)) if len(shape) else 1
        self._ensure_state(n)
        rows = np.arange(n)
        fresh = ~self._started
        if fresh.any():  # stepped without a reset through this transform: start from the seeds
            self._begin_episode(rows[fresh], self._seeds(next_tensordict, n)[fresh])
        exact, valid = self._exact(next_tensordict, rows)
        self._measure(exact, valid, rows)
        return self._write(next_tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        keys = observation_spec.keys(True, True)
        if self.pose_key not in keys:
            raise KeyError(f"VisionFeatures: {self.pose_key!r} is not in the observation spec (keys: {list(keys)})")
        if self.seed_key not in keys:
            raise KeyError(f"VisionFeatures: {self.seed_key!r} is not in the observation spec")
        shape = observation_spec.shape
        dev = observation_spec.device
        observation_spec[self.features_key] = Unbounded(shape=(*shape, 4), dtype=torch.float32, device=dev)
        observation_spec[self.valid_key] = Categorical(2, shape=(*shape, 1), dtype=torch.bool, device=dev)
        observation_spec[self.valid_cam_key] = Categorical(2, shape=(*shape, 2), dtype=torch.bool, device=dev)
        return observation_spec

    def __repr__(self) -> str:
        c = self.config
        return (f"{type(self).__name__}(mode={c.mode!r}, noise_px={c.noise_px}, dropout={c.dropout}, "
                f"bias=({c.bias_mm} mm, {c.bias_deg}°), quantize={c.quantize}, bias_source={c.bias_source!r})")
