"""Force–vision fusion controller (FVFC) and its baselines as action transforms (docs/method.md §3–4).

The policy acts in *gain space*; :class:`FVFCController` turns its action into the flange pose
increment the base env takes. Reconstructed Eqs. 7–9 (docs/method.md §3.4), as a pose increment at O_P:

    Δx = k_F,x·F_P,x + k_V,x·s·e_x      Δα = k_M,x·M_P,x + k_V,α·e_α
    Δy = k_F,y·F_P,y + k_V,y·s·e_y      Δβ = k_M,y·M_P,y + k_V,β·e_β
    Δz = Δz_ref + k_F,z·F_P,z            Δγ = k_M,z·M_P,z

(s in m/px, angles in rad, Δz_ref = −5e-5 m), each clamped (1e-4 m, 0.2°), then moved from O_P to
the flange origin O_R (the cup pivot): Δp_R = Δp_P + Δθ × r_PR. Eq. 14: k_t = k̂ + a_t, with the
action a ∈ [−1, 1]^A mapped so that k_t can never leave Table 2's bounds:

* ``action_map="bounds"`` — two slopes: a = 0 ↦ k̂, a = −1 ↦ lower bound, a = +1 ↦ upper bound;
* ``action_map="residual"`` (default) — k̂ + a·r·(half range), clipped to the bounds
  (docs/method.md §3.5: a narrower search than the full box; r = 0.2 here, 0.4 in configs/default.yaml,
  whose range docs/learning.md, "Residual range", measures).

Modes: ``fvfc`` (10 gains), ``mdrl`` (6 force/moment gains, k_V = 0: ``mdrl.controller=fvfc_kv0``),
``constant`` (no action channel is used: FVFC-CP with k̂ — a zero action gives exactly k̂; with k_V = 0
it is the old, vision-free "FBCC" of fitrl ≤ 0.2, kept for comparison), ``fbcc``, which builds the
feature-based compliance controller of :mod:`fitrl.transforms.fbcc` (after [9]) instead, and ``fbcc_rl``,
that controller with per-step gains from a 9-D action (MDRL after [16], :mod:`fitrl.transforms.mdrl`).

Examples:
    >>> import torch
    >>> k = gains_from_action(torch.zeros(1, 10), DEFAULT_K_HAT, "residual")
    >>> torch.allclose(k, DEFAULT_K_HAT.expand(1, 10))
    True
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from fitrl.transforms.increment import clamp_increment, increment_at_flange

# the gain vector's names, Table 2 bounds and Eq. 14's options live in fitrl.transforms.gains (re-exported here)
from fitrl.transforms.gains import (  # noqa: E402
    ACTION_MAPS, DEFAULT_RESIDUAL_FRACTION, GAIN_HIGH, GAIN_LOW, GAIN_NAMES, unit_action_spec,
)

_GAIN_LOW_NP, _GAIN_HIGH_NP = GAIN_LOW.numpy(), GAIN_HIGH.numpy()  # views of the same memory

#: FVFC-CP gains k̂: the best set of the seeded constant-gain search on the calibrated cell ``realistic``
#: (``python -m benchmarks.tools.gain_search --method fvfc-cp``, ``benchmarks/results/gain_search_fvfc-cp_realistic.json``,
#: ``best.gains`` to 7 digits; tests/test_gain_search.py checks). The cell was calibrated holding ``K_HAT_V1``, the
#: search's best set on the first fit ``realistic-v1`` (``gain_search_fvfc-cp_realistic_v1.json``; pass it as
#: ``controller.k_hat`` to rerun that cell's setup); ``K_HAT_V0`` is the best common set of the constant-controller
#: probe on the cell before the calibration (docs/simulator.md).
DEFAULT_K_HAT = torch.tensor([1.273278e-05, 5.943728e-05, 5.665716e-06, -0.02799488, 0.02327295, 0.01627973,
                              0.04619515, 0.05537415, 0.02616561, 0.01957182])
K_HAT_V1 = torch.tensor([1.536603e-05, 6e-05, 8.216961e-06, -0.02496891, 0.02909433, 0.02086134,
                         0.03723086, 0.05711347, 0.02753523, 0.01823773])
K_HAT_V0 = torch.tensor([1.4e-6, 1.4e-6, 6.0e-6, -0.017, -0.017, 0.031, 0.06, 0.06, 0.018, 0.018])

#: fitrl's old "FBCC": FVFC-CP's force/moment compliance with k_V = 0 (no lateral cue off the chamfer);
#: the method ``fbcc`` is now :mod:`fitrl.transforms.fbcc`. Kept as the comparison point.
DEFAULT_FBCC = torch.cat([DEFAULT_K_HAT[:6], torch.zeros(4)])

MODES = {"fvfc": 10, "mdrl": 6, "constant": 0}
#: Every mode ``FVFCController(mode=...)`` accepts; ``fbcc`` builds :class:`~fitrl.transforms.fbcc.FBCCController`,
#: ``fbcc_rl`` (MDRL after [16]: a 9-D action on FBCC's gains) :class:`~fitrl.transforms.mdrl.FBCCGainController`.
CONTROLLER_MODES = (*MODES, "fbcc", "fbcc_rl")


def check_gains(gains: torch.Tensor, name: str = "gains") -> torch.Tensor:
    """Raise if any gain lies outside Table 2's bounds (names the gain, value and range)."""
    g = torch.as_tensor(gains, dtype=torch.float32)
    if g.shape[-1] != 10:
        raise ValueError(f"{name} must have 10 entries {GAIN_NAMES}, got shape {tuple(g.shape)}")
    bad = (g < GAIN_LOW - 1e-12) | (g > GAIN_HIGH + 1e-12) | ~torch.isfinite(g)
    if bad.any():
        i = int(bad.reshape(-1, 10).any(0).nonzero()[0])
        v = g.reshape(-1, 10)[:, i][bad.reshape(-1, 10)[:, i]][0].item()
        raise ValueError(f"{name}: {GAIN_NAMES[i]} = {v:g} outside Table 2 bounds "
                         f"[{GAIN_LOW[i].item():g}, {GAIN_HIGH[i].item():g}]")
    return g


def _xp(x):
    """``numpy`` for an ndarray, else ``torch``: the control laws below run on either, with the same
    float32 arithmetic (elementwise ops; the env's hot path calls them on numpy arrays, whose small-array
    ops cost a fraction of torch's)."""
    return np if isinstance(x, np.ndarray) else torch


def gains_from_action(action: torch.Tensor, k_hat: torch.Tensor, action_map: str = "residual",
                      residual_fraction: float = DEFAULT_RESIDUAL_FRACTION, mode: str = "fvfc") -> torch.Tensor:
    """Eq. 14: k_t = k̂ + a_t, with a ∈ [−1, 1]^A mapped inside Table 2's bounds (see module doc).

    ``action`` a tensor or a float32 ndarray (then ``k_hat`` a tensor or ndarray; the result an ndarray)."""
    xp = _xp(action)
    if xp is np:
        lo, hi = _GAIN_LOW_NP, _GAIN_HIGH_NP
        k_hat = k_hat.detach().cpu().numpy() if isinstance(k_hat, torch.Tensor) else np.asarray(k_hat, np.float32)
    else:
        lo, hi = GAIN_LOW.to(action.device), GAIN_HIGH.to(action.device)
        k_hat = k_hat.to(action.device)
    n = MODES[mode]
    if n == 10 and action.shape[-1] == 10:
        a = xp.minimum(xp.maximum(action, -1.0), 1.0) if xp is np else action.clamp(-1.0, 1.0)  # = clip
    else:
        a = (np.zeros((*action.shape[:-1], 10), dtype=action.dtype) if xp is np
             else torch.zeros(*action.shape[:-1], 10, device=action.device, dtype=action.dtype))
        if n:
            a[..., :n] = xp.clip(action[..., :n], -1.0, 1.0)
    if action_map == "bounds":
        k = xp.where(a >= 0, k_hat + a * (hi - k_hat), k_hat + a * (k_hat - lo))
    elif action_map == "residual":
        k = k_hat + a * residual_fraction * 0.5 * (hi - lo)
    else:
        raise ValueError(f"unknown action_map {action_map!r}; allowed: {', '.join(ACTION_MAPS)}")
    k = xp.minimum(xp.maximum(k, lo), hi)
    if mode == "mdrl":
        k[..., 6:] = 0.0
    return k


def fvfc_increment(gains: torch.Tensor, wrench_p: torch.Tensor, vision: torch.Tensor, m_per_px: float,
                   dz_ref: float = -5e-5, max_translation: float = 1e-4,
                   max_rotation_deg: float = 0.2) -> torch.Tensor:
    """Eqs. 7–9 (reconstructed): the pose increment at O_P, clamped, ``[N, 6]`` (tensors or ndarrays)."""
    xp = _xp(gains)
    k = gains
    f, m = wrench_p[..., :3], wrench_p[..., 3:6]
    e_px, e_ang = vision[..., :2], xp.deg2rad(vision[..., 2:4])
    dxy = k[..., 0:2] * f[..., 0:2] + k[..., 6:8] * m_per_px * e_px
    dz = dz_ref + k[..., 2] * f[..., 2]
    dab = k[..., 3:5] * m[..., 0:2] + k[..., 8:10] * e_ang
    dg = k[..., 5] * m[..., 2]
    inc = xp.concatenate([dxy, dz[..., None], dab, dg[..., None]], axis=-1)
    return clamp_increment(inc, max_translation, max_rotation_deg)


class FVFCController(Transform):
    """Action transform: gain-space policy action → flange pose increment (Eqs. 7–9, 14).

    Reads ``wrench_key`` (F_P, M_P at O_P, e.g. from :class:`~fitrl.transforms.InsertionPointForce`),
    ``vision_key`` (V_P in px, px, °, °) and ("robot", "depth_est") from the step input; writes the
    gains it applied under ``("controller", "gains")`` in each next observation (k_{t−1} of Eq. 12;
    k̂ at reset).

    Args:
        mode: ``fvfc`` | ``mdrl`` | ``constant`` | ``fbcc`` | ``fbcc_rl`` (see module doc; ``fbcc`` returns an
            :class:`~fitrl.transforms.fbcc.FBCCController`, ``k_hat`` its gains, None: its untuned prior;
            ``fbcc_rl`` a :class:`~fitrl.transforms.mdrl.FBCCGainController` around them).
        k_hat: constant gains k̂ ``[10]`` (or ``[N, 10]``, one set per env, for gain searches).
        action_map: the Eq. 14 mapping of actions to gains.
        residual_fraction: the Eq. 14 residual share around ``k_hat``.
        m_per_px: camera scale (metres per pixel; 1e-5 for 100 px/mm).
        peg_height: for the O_P → O_R lever.
    """

    def __new__(cls, *args, **kwargs):
        """``mode="fbcc"`` builds the FBCC transform (:class:`~fitrl.transforms.fbcc.FBCCController`, its own
        law and gains vector, given as ``k_hat``), so a caller that picks a controller by mode name (the
        evaluator, :class:`~fitrl.transforms.methods.MethodSpec`) gets it; the Eq. 14 options do not apply
        to a constant baseline and are ignored. TorchRL's ``MacroPrimitiveTransform`` uses the same pattern."""
        mode = kwargs.get("mode", args[0] if args else "fvfc")
        if cls is FVFCController and mode in ("fbcc", "fbcc_rl"):
            from fitrl.transforms.fbcc import FBCCController
            from fitrl.transforms.mdrl import FBCCGainController

            k_hat = kwargs.get("k_hat", args[1] if len(args) > 1 else None)
            keep = ("dz_ref", "max_translation", "max_rotation_deg", "peg_height", "m_per_px", "wrench_key", "gains_key")
            kw = {k: kwargs[k] for k in keep if k in kwargs}
            if mode == "fbcc_rl":  # MDRL after [16]: the Eq. 14 options map the action into FBCC's gain box
                kw.update({k: kwargs[k] for k in ("action_map", "residual_fraction") if k in kwargs})
                return FBCCGainController(k_hat, **kw)
            return FBCCController(k_hat, **kw)
        return super().__new__(cls)

    def __init__(self, mode: str = "fvfc", k_hat: torch.Tensor | Sequence[float] | None = None,
                 action_map: str = "residual", residual_fraction: float = DEFAULT_RESIDUAL_FRACTION,
                 m_per_px: float = 1e-5,
                 dz_ref: float = -5e-5, max_translation: float = 1e-4, max_rotation_deg: float = 0.2,
                 peg_height: float = 5e-3, wrench_key=("force", "wrench_p"), vision_key=("vision", "features"),
                 gains_key=("controller", "gains")) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown controller mode {mode!r}; allowed: {', '.join(CONTROLLER_MODES)}")
        if action_map not in ACTION_MAPS:
            raise ValueError(f"unknown action_map {action_map!r}; allowed: {', '.join(ACTION_MAPS)}")
        if not 0 < residual_fraction <= 1:
            raise ValueError(f"residual_fraction must be in (0, 1], got {residual_fraction}")
        if not m_per_px > 0:
            raise ValueError(f"m_per_px (camera scale) must be > 0, got {m_per_px}")
        super().__init__(in_keys=[], out_keys=[gains_key], in_keys_inv=["action"], out_keys_inv=["action"])
        k_hat = DEFAULT_K_HAT if k_hat is None else torch.as_tensor(k_hat, dtype=torch.float32)
        self.register_buffer("k_hat", check_gains(k_hat, "k_hat"))
        self.mode, self.action_map, self.residual_fraction = mode, action_map, residual_fraction
        self.m_per_px, self.dz_ref = m_per_px, dz_ref
        self.max_translation, self.max_rotation_deg = max_translation, max_rotation_deg
        self.peg_height = peg_height
        self.wrench_key, self.vision_key, self.gains_key = wrench_key, vision_key, gains_key
        self._last_gains: torch.Tensor | None = None

    @property
    def action_dim(self) -> int:
        return MODES[self.mode]

    def gains(self, action: torch.Tensor) -> torch.Tensor:
        return gains_from_action(action, self.k_hat, self.action_map, self.residual_fraction, self.mode)

    def increment(self, gains: torch.Tensor, wrench_p: torch.Tensor, vision: torch.Tensor | None,
                  depth_est: torch.Tensor) -> torch.Tensor:
        """The flange pose increment ``[N, 6]`` (float32) for ``gains`` (Eqs. 7–9, moved O_P → O_R).

        ``vision`` None: zero features, allowed only when every vision gain is zero. ``depth_est`` ``[N, 1]``.
        Tensors in, a tensor out; float32 ndarrays in, an ndarray out (the same numbers).
        """
        if vision is None:
            if not bool((gains[..., 6:] == 0).all()):
                raise KeyError(f"the FVFC needs vision features under {self.vision_key} (add VisionFeatures)")
            vision = (np.zeros((*gains.shape[:-1], 4), dtype=np.float32) if isinstance(gains, np.ndarray)
                      else torch.zeros(*gains.shape[:-1], 4))
        inc = fvfc_increment(gains, wrench_p, vision, self.m_per_px, self.dz_ref, self.max_translation,
                             self.max_rotation_deg)
        depth = (depth_est[..., 0] if depth_est.shape[-1] == 1 else depth_est).clip(0.0, self.peg_height)
        inc = increment_at_flange(inc, self.peg_height - 0.5 * depth)
        return inc.astype(np.float32, copy=False) if isinstance(inc, np.ndarray) else inc.to(torch.float32)

    def _policy_action(self, tensordict: TensorDictBase) -> torch.Tensor:
        action = None if self.mode == "constant" else tensordict.get("action", None)
        if action is None:
            return torch.zeros(*tensordict.batch_size, max(self.action_dim, 1))
        if action.shape[-1] != self.action_dim:
            raise ValueError(f"{self.mode} controller expects a {self.action_dim}-D gain action, "
                             f"got shape {tuple(action.shape)}")
        finite = (np.isfinite(action.detach().numpy()).all()
                  if action.device.type == "cpu" and action.dtype in (torch.float32, torch.float64)
                  else bool(torch.isfinite(action).all()))
        if not finite:
            raise ValueError("policy action contains NaN/Inf")
        return action

    # policy → env
    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self._policy_action(tensordict)
        wrench, vision = tensordict.get(self.wrench_key), tensordict.get(self.vision_key, None)
        depth = tensordict.get(("robot", "depth_est"))
        args = (action, wrench, depth, self.k_hat) + (() if vision is None else (vision,))
        if all(x.dtype == torch.float32 and x.device.type == "cpu" for x in args):
            # the same laws on numpy views of the inputs (float32 throughout, same numbers)
            k = self.gains(action.detach().numpy())
            inc = torch.from_numpy(self.increment(k, wrench.detach().numpy(),
                                                  None if vision is None else vision.detach().numpy(),
                                                  depth.detach().numpy()))
            k = torch.from_numpy(k)
        else:
            k = self.gains(action)
            inc = self.increment(k, wrench, vision, depth)
        object.__setattr__(self, "_last_gains", k.detach())  # a plain attribute (skips nn.Module's setattr)
        # ``inv`` (TransformedEnv's Compose.inv, or Transform.inv) hands this a copy of its input already
        tensordict.set("action", inc)
        return tensordict

    # env → policy: the gains applied (k_{t-1} for the next state)
    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        gains = self._last_gains
        n = next_tensordict.batch_size
        if gains is None or gains.shape[:-1] != n:
            gains = self.k_hat.expand(*n, 10)
        next_tensordict.set(self.gains_key, gains.to(torch.float32).clone())
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        n = tensordict_reset.batch_size
        k_hat = self.k_hat.expand(*n, 10).clone()
        if self._last_gains is not None and self._last_gains.shape[:-1] == n and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(*n, 1)
            k_hat = torch.where(mask, k_hat, self._last_gains)
        self._last_gains = k_hat
        tensordict_reset.set(self.gains_key, k_hat.to(torch.float32))
        return tensordict_reset

    def transform_action_spec(self, action_spec):
        return unit_action_spec(action_spec, self.action_dim)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        n = observation_spec.shape
        observation_spec[self.gains_key] = Unbounded(shape=(*n, 10), dtype=torch.float32)
        return observation_spec
