"""Fit-amount tasks: batch distribution (Eq. 1), decomposition into subtasks (Eq. 2), misalignment.

Sign convention (paper Table 1, docs/method.md §1): f = d_hole − d_peg; f > 0 clearance, f < 0 interference.

Examples:
    >>> tasks = decompose_fit_range(FitRange(-0.04e-3, 0.04e-3), n=4)
    >>> [t.name for t in tasks], [round(t.fit * 1e3, 3) for t in tasks]
    (['T1', 'T2', 'T3', 'T4'], [-0.03, -0.01, 0.01, 0.03])
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from fitrl.envs.config import check_fit_amount


@dataclass(frozen=True)
class FitRange:
    """[d_p,min − d_h,max, d_p,max − d_h,min] of the batch, in Table 1's sign (docs/method.md §1; metres)."""

    low: float = -0.04e-3
    high: float = 0.04e-3

    def __post_init__(self) -> None:
        check_fit_amount(self.low)
        check_fit_amount(self.high)
        if not self.low < self.high:
            raise ValueError(f"fit range needs low < high, got [{self.low}, {self.high}] m")


@dataclass(frozen=True)
class Task:
    """One deterministic peg–hole pair (a subtask T_j or an evaluation group).

    ``geometry`` overrides fields of :class:`fitrl.envs.config.GeometryConfig` (e.g. ``chamfer=0``
    for a hole without chamfer, ``deform="bulge"`` for a deformed peg).

    ``episode_key`` is the index its evaluation episodes are seeded by
    (:func:`fitrl.episodes.episode_seed`): T_j of :func:`decompose_fit_range` has ``j - 1``, G_i of
    :func:`batch_groups` ``i - 1``, a sweep point its position, so a subtask replays the same episodes
    whether it is evaluated alone (STRL, MDRL, ``fitrl evaluate --tasks T4``) or among all four. ``None``:
    the task's position in the list it is evaluated in.

        >>> [t.episode_key for t in decompose_fit_range(FitRange(), 4)][1:3]
        [1, 2]
    """

    name: str
    fit: float
    interval: tuple[float, float] | None = None
    max_offset: float = 0.3e-3  # uniform ±, x and y (m)
    max_tilt_deg: float = 0.5  # uniform ±, three angles
    geometry: dict = field(default_factory=dict)
    episode_key: int | None = None

    def __post_init__(self) -> None:
        check_fit_amount(self.fit)
        if self.episode_key is not None and (isinstance(self.episode_key, bool)
                                             or not isinstance(self.episode_key, (int, np.integer))
                                             or self.episode_key < 0):
            raise ValueError(f"episode_key {self.episode_key!r} of task {self.name!r}: need an integer >= 0 or None")
        if not 0.0 <= self.max_offset <= 2e-3:
            raise ValueError(f"max_offset {self.max_offset} m outside [0, 2e-3] m")
        if not 0.0 <= self.max_tilt_deg <= 5.0:
            raise ValueError(f"max_tilt_deg {self.max_tilt_deg} outside [0, 5] deg")

    @property
    def geometry_key(self) -> tuple:
        return tuple(sorted(self.geometry.items()))


def decompose_fit_range(
    fit_range: FitRange,
    n: int = 4,
    representative: Sequence[float] | None = None,
    max_offset: float = 0.3e-3,
    largest_clearance_offset: float = 0.4e-3,
    max_tilt_deg: float = 0.5,
) -> list[Task]:
    """Eq. 2: split the range into ``n`` sub-intervals of width κ = range/n.

    Each subtask T_j is a fixed f (the interval midpoint unless ``representative`` gives one per
    task); the task with the largest clearance gets the wider ±0.4 mm start offset (docs/method.md §2.1).
    """
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"number of subtasks n must be an integer >= 1, got {n!r}")
    kappa = (fit_range.high - fit_range.low) / n
    if representative is not None and len(representative) != n:
        raise ValueError(f"representative fits: need {n} values, got {len(representative)}")
    tasks = []
    for j in range(n):
        lo, hi = fit_range.low + j * kappa, fit_range.low + (j + 1) * kappa
        f = 0.5 * (lo + hi) if representative is None else float(representative[j])
        if not lo - 1e-12 <= f <= hi + 1e-12:
            raise ValueError(f"representative fit {f} m of T{j + 1} outside its interval [{lo}, {hi}] m")
        off = largest_clearance_offset if (j == n - 1 and f > 0) else max_offset
        tasks.append(Task(f"T{j + 1}", f, (lo, hi), off, max_tilt_deg, episode_key=j))
    return tasks


def sample_batch_fits(fit_range: FitRange, size: int, sigma: float = 0.02e-3, mean: float = 0.0,
                      rng: np.random.Generator | None = None) -> np.ndarray:
    """Eq. 1: fit amounts of a manufactured batch, normal(mean, σ) truncated to the range (rejection)."""
    if not sigma > 0:
        raise ValueError(f"sigma must be > 0, got {sigma}")
    rng = np.random.default_rng() if rng is None else rng
    out = np.empty(0)
    while out.size < size:
        draw = rng.normal(mean, sigma, size=2 * size + 8)
        out = np.concatenate([out, draw[(draw >= fit_range.low) & (draw <= fit_range.high)]])
    return out[:size]


def sample_misalignment(task: Task, rng: np.random.Generator) -> np.ndarray:
    """Initial flange error ``[6]``: uniform ±offset in x, y; 0 in z; uniform ±tilt in α, β, γ (rad)."""
    off = rng.uniform(-task.max_offset, task.max_offset, size=2)
    ang = np.deg2rad(rng.uniform(-task.max_tilt_deg, task.max_tilt_deg, size=3))
    return np.array([off[0], off[1], 0.0, *ang])


#: Paper §4.4 / Table 6 batch groups: two clearance (G1–G2), three interference inside the trained
#: range (G3–G5), one interference beyond it (G6), and two hard interference groups: a hole without
#: chamfer (G7) and a deformed (bulged) peg (G8).
GROUP_KINDS = ("clearance", "clearance", "interference", "interference", "interference", "beyond", "no_chamfer",
               "deformed")

#: Table 6's interference forces (N): "the axial force F_z when the insertion is successfully completed".
TABLE6_INTERFERENCE_FORCE = {"G3": 2.67, "G4": 0.92, "G5": 3.03, "G6": 5.18, "G7": 2.57, "G8": 4.90}

#: Fit amounts (m) calibrated so that a straight aligned descent at 50 µm per step gives Table 6's
#: interference force (the evaluation's measure: mean raw F'_z at 1.5–4 mm depth) on the current model,
#: within 0.4 % (``benchmarks/tools/calibrate_groups.py`` → ``benchmarks/results/calibrate_groups.json``;
#: the interference force is linear in |f|: 71.1 N/mm·|f| + 0.44 N there). G4 is the light group
#: (0.92 N, like T2's ≈ 1 N), G6 lies beyond the trained range (−0.0665 < −0.04 mm), G7 is on the
#: no-chamfer hole (its 30 µm edge break).
CALIBRATED_GROUP_FITS = {"G3": -0.03124e-3, "G4": -0.00664e-3, "G5": -0.03630e-3, "G6": -0.06653e-3,
                         "G7": -0.02991e-3}
BEYOND_RANGE_FIT = CALIBRATED_GROUP_FITS["G6"]
#: G8: the deformed peg keeps its batch draw's fit (Eq. 1, seed 2024) and gets the radial mid-height
#: bulge that brings its interference force to Table 6's 4.90 N (same script; 2.40 N with no bulge).
G8_FIT = -0.027528e-3
G8_BULGE = 0.03987e-3


def batch_groups(fit_range: FitRange | None = None, seed: int = 2024, sigma: float = 0.02e-3,
                 max_offset: float = 0.3e-3, max_tilt_deg: float = 0.5, deform_size: float = G8_BULGE) -> list[Task]:
    """G1–G8 of Table 6.

    G1–G2 take the first two clearance draws of the Eq. 1 batch distribution (fixed ``seed``; Table 6
    gives clearance groups no force to match). G3–G7 have the fits of :data:`CALIBRATED_GROUP_FITS`
    and G8 the fit :data:`G8_FIT` with a bulge of ``deform_size`` (default :data:`G8_BULGE`), so that
    each interference force is Table 6's (:data:`TABLE6_INTERFERENCE_FORCE`). G7's hole has no chamfer:
    its edge is the deburring edge break (``GeometryConfig.hole_edge_break``, 30 µm). G3–G5 must lie
    inside ``fit_range`` and G6 below it (ValueError otherwise).
    """
    fr = fit_range or FitRange()
    draws = sample_batch_fits(fr, 64, sigma=sigma, rng=np.random.default_rng(seed))
    clear = [f for f in draws if f > 0.002e-3]
    for g in ("G3", "G4", "G5"):
        if not fr.low <= CALIBRATED_GROUP_FITS[g] <= fr.high:
            raise ValueError(f"fit_range=[{fr.low}, {fr.high}] m: must hold {g}'s calibrated fit "
                             f"{CALIBRATED_GROUP_FITS[g]} m (a group inside the trained range)")
    if not BEYOND_RANGE_FIT < fr.low:
        raise ValueError(f"fit_range=[{fr.low}, {fr.high}] m: G6's calibrated fit {BEYOND_RANGE_FIT} m must lie "
                         "below it (the group beyond the trained range)")
    fits = clear[:2] + [CALIBRATED_GROUP_FITS[g] for g in ("G3", "G4", "G5", "G6", "G7")] + [G8_FIT]
    geos = [{}] * 6 + [{"chamfer": 0.0}, {"deform": "bulge", "deform_size": float(deform_size)}]
    return [Task(f"G{i + 1}", float(round(f, 9)), None, max_offset, max_tilt_deg, g, episode_key=i)
            for i, (f, g) in enumerate(zip(fits, geos))]


def fit_sweep(low: float = -0.05e-3, high: float = 0.05e-3, points: int = 11, max_offset: float = 0.3e-3,
              max_tilt_deg: float = 0.5) -> list[Task]:
    """Tasks at evenly spaced fit amounts, for the success-vs-fit curve."""
    if points < 2:
        raise ValueError(f"a sweep needs >= 2 points, got {points}")
    return [Task(f"f{f * 1e3:+.3f}", float(f), None, max_offset, max_tilt_deg, episode_key=i)
            for i, f in enumerate(np.linspace(low, high, points))]
