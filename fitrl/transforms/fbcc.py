"""FBCC: feature-based compliance control after Gai et al. [9] (paper §4), as an action transform.

[9] (Gai, Guo, Wu, Chen, *Feature-Based Compliance Control for Precise Peg-in-Hole Assembly*, IEEE TIE
2022) models the peg–hole contact with elastic mechanics and reads the pose error from contact
*features* of the wrench instead of a camera. The stored paper gives no equations of [9]; the law
below is **reconstructed** from its description (§1, §4: "constant-parameter compliance force
control", contact force and moment as features, no vision) and from measured contact physics of
this simulator (tests/test_fbcc.py):

* An offset peg that misses the 0.1 mm chamfer lands on the flat top face. The face pushes up on the
  rim of the peg that overhangs the solid face, i.e. on the side *away* from the hole. For a normal
  contact force F_z at a point ρ = (ρ_x, ρ_y, 0) of the peg's bottom plane the moment about O_P is
  M = ρ × F, so M_x = ρ_y·F_z and M_y = −ρ_x·F_z: a landing offset in +x gives M_y < 0, in +y
  M_x > 0 (measured levers |M|/F_z: 2.2–2.8 mm along x, 0.7–1.5 mm along y for the irregular hexagon;
  the compliant cup lets the peg tilt about that rim). The lever hardly depends on the offset's size
  once the chamfer is missed (0.15 and 0.3 mm give the same moment), so the feature term below is a
  directed walk of about k_C·|ρ| per step until the peg reaches the chamfer.
* The contact point therefore estimates the direction of the lateral error, the hole lying opposite
  it: ê = −ρ, with ρ_x = −M_y/F̄_z, ρ_y = M_x/F̄_z (the lever arm of the moment) — a moment about y
  drives an x correction, a moment about x a y correction. On the chamfer the contact point moves
  around the rim as the peg centres, and the chamfer's lateral reaction adds the usual F_x, F_y
  compliance.

Reconstructed law, per control step, as a pose increment at O_P (wrench [F_P, M_P] of Eq. 5):

    contact weight     c   = clip((F_z − F_c)/F_c, 0, 1)                                  (F1)
    feature estimate   ê_x = M_y/F̄_z,  ê_y = −M_x/F̄_z,  F̄_z = max(F_z, F_c),  |ê| ≤ r_peg   (F2)
    phase              s = 1 (search) if  d̂ = d_robot − max(F_z, 0)/k_cup < d_ins,  else 0   (F3)
    lateral            Δx = k_F,x·F_x + s·c·k_C,x·ê_x     Δy = k_F,y·F_y + s·c·k_C,y·ê_y      (F4)
    axial              Δz = Δz_ref + k_F,z·F_z                                                (F5)
    angular            Δα = k_M,x·M_x,  Δβ = k_M,y·M_y,  Δγ = k_M,z·M_z                        (F6)

d_robot is the depth the robot knows from its flange height, k_cup the cup's nominal axial stiffness
(so d̂ does not count the cup's compression on the top face as depth), Δz_ref = −5e-5 m as in the
FVFC. Each component is clamped (1e-4 m, 0.2°) and moved to the flange origin O_R like the FVFC's.
Search (before entry) adds the feature correction to force/moment compliance; insertion is force/moment
compliance alone, since once the peg is inside the hole the moment at O_P comes from wall contacts
(tilt), not from a rim landing. Every gain is one constant for both phases (the paper: "a
constant-parameter compliance force control algorithm"): like FVFC-CP it has a single axial gain,
stalling at |Δz_ref|/k_F,z, and no gain schedule.

Gains (constant, :data:`FBCC_GAIN_NAMES`): k_F,x, k_F,y, k_F,z (m/N), k_M,x,y,z (rad/Nm), k_C,x, k_C,y
(1: fraction of the estimated offset corrected per step) and the phase depth d_ins (m). Bounds (:data:`FBCC_LOW`, :data:`FBCC_HIGH`): the force/moment gains keep Table 2's, k_C
the vision gains' k_V,x,y range, d_ins 0.05–1 mm. Tuned values come from ``configs/gains/fbcc.yaml``
(:func:`fitrl.transforms.methods.tuned_gains`), written by ``benchmarks/tools/gain_search.py --method fbcc``.

Examples:
    >>> import torch
    >>> w = torch.tensor([[0.0, 0.0, 2.0, 0.0, -6e-3, 0.0]])  # rim contact 3 mm in +x of the axis
    >>> inc = fbcc_increment(FBCC_PRIOR.unsqueeze(0), w, torch.zeros(1))
    >>> bool(inc[0, 0] < 0)  # the hole lies in −x: move −x
    True
"""

from __future__ import annotations

from typing import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from fitrl.transforms.gains import unit_action_spec
from fitrl.transforms.increment import clamp_increment, increment_at_flange

FBCC_GAIN_NAMES = ("k_Fx", "k_Fy", "k_Fz", "k_Mx", "k_My", "k_Mz", "k_Cx", "k_Cy", "d_ins")

#: Bounds on the FBCC gains: Table 2's for the force/moment gains (as the FVFC's), k_V,x,y's for k_C.
FBCC_LOW = torch.tensor([-1e-5, -1e-5, 0.0, -3.5e-2, -3.5e-2, -3.5e-2, -1e-2, -1e-2, 0.05e-3])
FBCC_HIGH = torch.tensor([6e-5, 6e-5, 3e-5, 3.5e-2, 3.5e-2, 3.5e-2, 6e-2, 6e-2, 1.0e-3])

#: Centre of the gain search (not a tuned set): FVFC-CP's force/moment gains k̂[:6], a 2 % feature
#: correction per step, d_ins = 0.3 mm.
FBCC_PRIOR = torch.tensor([1.4e-6, 1.4e-6, 6.0e-6, -0.017, -0.017, 0.031, 0.02, 0.02, 0.3e-3])

#: Untuned fixed parameters: contact threshold (N, above the F/T noise and bias), nominal cup axial
#: stiffness (N/m, docs/simulator.md, "Suction cup and drive"), peg circumradius (m) that bounds the
#: feature estimate.
F_CONTACT = 0.3
K_CUP_AXIAL = 5000.0
PEG_RADIUS = 5e-3


def check_fbcc_gains(gains: torch.Tensor | Sequence[float], name: str = "fbcc gains") -> torch.Tensor:
    """Raise if any FBCC gain is non-finite or outside :data:`FBCC_LOW`–:data:`FBCC_HIGH` (names it)."""
    g = torch.as_tensor(gains, dtype=torch.float32)
    n = len(FBCC_GAIN_NAMES)
    if g.ndim not in (1, 2) or g.shape[-1] != n:
        raise ValueError(f"{name} must have {n} entries {FBCC_GAIN_NAMES} (or [N, {n}]), got shape {tuple(g.shape)}")
    bad = (g < FBCC_LOW - 1e-12) | (g > FBCC_HIGH + 1e-12) | ~torch.isfinite(g)
    if bad.any():
        flat, fb = g.reshape(-1, n), bad.reshape(-1, n)
        i = int(fb.any(0).nonzero()[0])
        v = flat[:, i][fb[:, i]][0].item()
        raise ValueError(f"{name}: {FBCC_GAIN_NAMES[i]} = {v:g} outside its range "
                         f"[{FBCC_LOW[i].item():g}, {FBCC_HIGH[i].item():g}]")
    return g


def feature_error(wrench_p: torch.Tensor, f_contact: float = F_CONTACT,
                  radius: float = PEG_RADIUS) -> tuple[torch.Tensor, torch.Tensor]:
    """Eqs. F1–F2: contact weight c ``[N]`` and the lateral error estimate ê ``[N, 2]`` (m, peg → hole)."""
    fz, mx, my = wrench_p[..., 2], wrench_p[..., 3], wrench_p[..., 4]
    c = ((fz - f_contact) / f_contact).clamp(0.0, 1.0)
    fbar = fz.clamp(min=f_contact)
    e = torch.stack([my / fbar, -mx / fbar], dim=-1).clamp(-radius, radius)
    return c, e


def search_phase(gains: torch.Tensor, wrench_p: torch.Tensor, depth_robot: torch.Tensor,
                 k_cup: float = K_CUP_AXIAL) -> torch.Tensor:
    """Eq. F3: True where the peg has not entered by d_ins (the cup's compression removed from the depth)."""
    d_hat = depth_robot - wrench_p[..., 2].clamp(min=0.0) / k_cup
    return d_hat < gains[..., 8]


def fbcc_increment(gains: torch.Tensor, wrench_p: torch.Tensor, depth_robot: torch.Tensor,
                   dz_ref: float = -5e-5, max_translation: float = 1e-4, max_rotation_deg: float = 0.2,
                   f_contact: float = F_CONTACT, k_cup: float = K_CUP_AXIAL,
                   radius: float = PEG_RADIUS) -> torch.Tensor:
    """Eqs. F1–F6 (reconstructed): the FBCC pose increment at O_P, clamped, ``[N, 6]``.

    ``gains`` ``[N, 9]`` (:data:`FBCC_GAIN_NAMES`), ``wrench_p`` ``[N, 6]`` (F_P, M_P), ``depth_robot``
    ``[N]`` (m, from the flange height).
    """
    k = gains
    f, m = wrench_p[..., :3], wrench_p[..., 3:6]
    c, e = feature_error(wrench_p, f_contact, radius)
    search = search_phase(k, wrench_p, depth_robot, k_cup)
    s = search.to(wrench_p.dtype)
    dxy = k[..., 0:2] * f[..., 0:2] + (s * c).unsqueeze(-1) * k[..., 6:8] * e
    dz = dz_ref + k[..., 2] * f[..., 2]
    dang = k[..., 3:6] * m
    inc = torch.cat([dxy, dz.unsqueeze(-1), dang], dim=-1)
    return clamp_increment(inc, max_translation, max_rotation_deg)


def fvfc_layout(gains: torch.Tensor) -> torch.Tensor:
    """FBCC's force/moment gains in the FVFC's 10-gain layout (k_V = 0), ``[N, 10]``: what the state's
    k_{t−1} slot (Eq. 12) records for this controller."""
    zeros = torch.zeros(*gains.shape[:-1], 4, dtype=gains.dtype, device=gains.device)
    return torch.cat([gains[..., 0:6], zeros], dim=-1)


class FBCCController(Transform):
    """Action transform: FBCC's constant-gain law (Eqs. F1–F6) → flange pose increment.

    Same key conventions as :class:`~fitrl.transforms.controller.FVFCController` in ``constant`` mode:
    the policy's 1-D action is ignored (a constant baseline), ``wrench_key`` (F_P, M_P) and
    ("robot", "depth_est") are read from the step input; each next observation gets
    ``("controller", "gains")`` (the applied force/moment gains in the FVFC layout, k_V = 0),
    ``("controller", "phase")`` (1 search, 0 insertion) and ``("controller", "feature_error")``
    (ê, m). No vision input is used.

    Args:
        gains: ``[9]`` (or ``[N, 9]``, one set per env, for gain searches), :data:`FBCC_GAIN_NAMES`.
        dz_ref: as the FVFC's.
        max_translation: as the FVFC's.
        max_rotation_deg: as the FVFC's.
        peg_height: for the O_P → O_R lever.
        f_contact: contact threshold F_c (N, Eqs. F1–F2).
        k_cup: nominal cup axial stiffness (N/m, Eq. F3).
        radius: peg circumradius r_peg bounding ê (m, Eq. F2).
        m_per_px: accepted (and unused) so callers that build controllers by mode can pass it.
    """

    action_dim = 0

    def __init__(self, gains: torch.Tensor | Sequence[float] | None = None, dz_ref: float = -5e-5,
                 max_translation: float = 1e-4, max_rotation_deg: float = 0.2, peg_height: float = 5e-3,
                 f_contact: float = F_CONTACT, k_cup: float = K_CUP_AXIAL, radius: float = PEG_RADIUS,
                 m_per_px: float | None = None, wrench_key=("force", "wrench_p"),
                 gains_key=("controller", "gains")) -> None:
        for name, v in (("f_contact", f_contact), ("k_cup", k_cup), ("radius", radius), ("peg_height", peg_height),
                        ("max_translation", max_translation), ("max_rotation_deg", max_rotation_deg)):
            if not v > 0:
                raise ValueError(f"{name}={v}: expected > 0")
        super().__init__(in_keys=[], out_keys=[gains_key], in_keys_inv=["action"], out_keys_inv=["action"])
        g = FBCC_PRIOR if gains is None else gains
        self.register_buffer("k_hat", check_fbcc_gains(g, "FBCC gains"))
        self.dz_ref, self.max_translation, self.max_rotation_deg = dz_ref, max_translation, max_rotation_deg
        self.peg_height, self.f_contact, self.k_cup, self.radius = peg_height, f_contact, k_cup, radius
        self.wrench_key, self.gains_key = wrench_key, gains_key
        self.phase_key, self.error_key = (gains_key[0], "phase"), (gains_key[0], "feature_error")
        self._last: dict[str, torch.Tensor] | None = None

    @property
    def mode(self) -> str:
        return "fbcc"

    def _gains(self, n: torch.Size) -> torch.Tensor:
        return self.k_hat.expand(*n, self.k_hat.shape[-1])

    def _step_gains(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The gains ``[N, 9]`` applied at this step: the constant ones (a learned subclass maps the action)."""
        return self._gains(tensordict.batch_size)

    def _state_gains(self, gains: torch.Tensor) -> torch.Tensor:
        """What the state's k_{t−1} slot (10 entries) records for ``gains`` ``[N, 9]``."""
        return fvfc_layout(gains)

    # policy → env
    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        k = self._step_gains(tensordict)
        wrench = tensordict.get(self.wrench_key)
        depth = tensordict.get(("robot", "depth_est")).squeeze(-1)
        inc = fbcc_increment(k, wrench, depth, self.dz_ref, self.max_translation, self.max_rotation_deg,
                             self.f_contact, self.k_cup, self.radius)
        search = search_phase(k, wrench, depth, self.k_cup)
        _, err = feature_error(wrench, self.f_contact, self.radius)
        lever = self.peg_height - 0.5 * depth.clamp(0.0, self.peg_height)
        inc = increment_at_flange(inc, lever)
        self._last = {"gains": self._state_gains(k).detach(), "phase": search.unsqueeze(-1).float(),
                      "error": err.detach()}
        # ``inv`` (TransformedEnv's Compose.inv, or Transform.inv) hands this a copy of its input already
        tensordict.set("action", inc.to(torch.float32))
        return tensordict

    def _write(self, td: TensorDictBase, last: dict[str, torch.Tensor] | None) -> TensorDictBase:
        n = td.batch_size
        if last is None or last["gains"].shape[:-1] != n:
            k = self._gains(n)
            last = {"gains": self._state_gains(k), "phase": torch.ones(*n, 1),
                    "error": torch.zeros(*n, 2)}
        td.set(self.gains_key, last["gains"].to(torch.float32).clone())
        td.set(self.phase_key, last["phase"].to(torch.float32).clone())
        td.set(self.error_key, last["error"].to(torch.float32).clone())
        return td

    # env → policy
    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._write(next_tensordict, self._last)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        n = tensordict_reset.batch_size
        fresh = self._write(tensordict_reset.empty(), None)
        if self._last is not None and self._last["gains"].shape[:-1] == n and tensordict is not None \
                and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(*n, 1)
            self._last = {"gains": torch.where(mask, fresh.get(self.gains_key), self._last["gains"]),
                          "phase": torch.where(mask, fresh.get(self.phase_key), self._last["phase"]),
                          "error": torch.where(mask, fresh.get(self.error_key), self._last["error"])}
        else:
            self._last = {"gains": fresh.get(self.gains_key), "phase": fresh.get(self.phase_key),
                          "error": fresh.get(self.error_key)}
        return self._write(tensordict_reset, self._last)

    def transform_action_spec(self, action_spec):
        return unit_action_spec(action_spec, self.action_dim)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        n = observation_spec.shape
        observation_spec[self.gains_key] = Unbounded(shape=(*n, 10), dtype=torch.float32)
        observation_spec[self.phase_key] = Unbounded(shape=(*n, 1), dtype=torch.float32)
        observation_spec[self.error_key] = Unbounded(shape=(*n, 2), dtype=torch.float32)
        return observation_spec
