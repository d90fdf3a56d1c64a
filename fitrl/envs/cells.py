"""Named simulated cells: the free parameters the paper does not print, their sourced bounds, and their values.

The paper's real cell (§4.1: UR10, SRI M3815B F/M sensor, SMC suction cup with the peg glued to it, two
Hikrobot MV-CH120-10UC cameras) leaves parameters unprinted that decide how hard a fixed controller's
task is: how far above the hole an episode starts and how deep success is (Table 2's "Assembly depth"
row is lost), how well the cameras are calibrated to the robot (hand-eye error), the friction of the
parts, the suction cup's stiffness and where the F/T sensor sits above the peg. :data:`CELL_PARAMETERS`
names each with its bounds and their source; ``benchmarks/tools/calibrate_cell.py`` fits them, inside
those bounds, so that FVFC-CP with the constant gains k̂ reproduces the paper's FVFC-CP rows (Table 3
success and reward per subtask, Tables 4–5 maxima and steps) and writes ``configs/cells/<name>.yaml``.

Cells (:data:`CELL_NAMES`): ``realistic`` — the calibrated cell, every parameter fitted
(``configs/cells/realistic.yaml``), the default of training and evaluation; ``realistic-v1`` — the first
calibration, which held ``impratio`` at 1 (``configs/cells/realistic-v1.yaml``); ``realistic-v0`` — the cell
before any calibration (every parameter at its :attr:`CellParameter.v0` value); ``realistic-hard-friction`` —
a probe, not a fit: ``realistic-v1`` with the friction constraint at its hardest (``impratio`` 100,
:data:`DERIVED_CELLS`), where the constant gains no longer recover a peg that stands on the top face
(``benchmarks/studies/friction_hardness.py``).

Examples:
    >>> p = cell_values("realistic-v0")
    >>> p["start_gap_mm"], p["sensor_lever_mm"]
    (0.2, 40.0)
    >>> check_cell_values({"start_gap_mm": 5.0})
    Traceback (most recent call last):
    ...
    ValueError: cell parameter start_gap_mm=5.0 mm outside its bounds [0.2, 2] mm (the start gap must clear a peg tilted 0.5° (74 µm) plus the robot's z repeatability; Tables 4–5's step counts (80–97 at 50 µm a step) bound the travel start_gap + H ≤ 4.85 mm)
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping

import numpy as np
import yaml

from fitrl.envs.config import IMPRATIO_RANGE, EpisodeConfig, SimConfig
from fitrl.envs.variation import VariationConfig


@dataclass(frozen=True)
class CellParameter:
    """One free parameter of the cell: its bounds (``lo``, ``hi``), the pre-calibration value, unit, source."""

    name: str
    lo: float
    hi: float
    v0: float
    unit: str
    source: str

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lo) and np.isfinite(self.hi) and self.lo < self.hi):
            raise ValueError(f"cell parameter {self.name}: bounds [{self.lo}, {self.hi}] must be finite with lo < hi")
        if not self.lo <= self.v0 <= self.hi:
            raise ValueError(f"cell parameter {self.name}: bounds [{self.lo:g}, {self.hi:g}] {self.unit} exclude its "
                             f"current value {self.v0:g} {self.unit}")


#: The calibrated parameters, in the order of the fit's vector.
CELL_PARAMETERS: tuple[CellParameter, ...] = (
    CellParameter("start_gap_mm", 0.2, 2.0, 0.2, "mm",
                  "the start gap must clear a peg tilted 0.5° (74 µm) plus the robot's z repeatability; Tables 4–5's "
                  "step counts (80–97 at 50 µm a step) bound the travel start_gap + H ≤ 4.85 mm"),
    CellParameter("success_depth_mm", 2.0, 4.8, 3.6, "mm",
                  "H, Table 2's lost 'Assembly depth': inside the 5 mm peg and hole (§4.1), and with the start gap "
                  "inside Tables 4–5's step counts"),
    CellParameter("hand_eye_mm", 0.0, 0.28, 0.03, "mm",
                  "camera-to-robot (hand-eye) calibration error, uniform ± per episode: ≤ 0.28 mm for UR5/UR10e "
                  "cells (arXiv 2407.16041)"),
    CellParameter("hand_eye_deg", 0.0, 0.25, 0.2, "°",
                  "the same calibration's rotation error: ≤ 0.25° (arXiv 2407.16041)"),
    CellParameter("friction_mean", 0.1, 0.6, 0.225, "",
                  "peg–hole Coulomb μ, per part U(mean ± 0.075): steel on steel 0.06–0.15 lubricated to 0.42–0.57 "
                  "dry kinetic (LBL friction table; handbooks disagree 2–3×)"),
    CellParameter("cup_stiffness_scale", 0.14, 4.0, 1.0, "× 5000 N/m",
                  "suction-cup stiffness (lateral, axial, rotational) per grasp U(scale × [0.7, 1.3]): no SMC pad "
                  "figure was found; 0.14 × 5000 = 700 N/m is Drake's 30 mm bellows cup model; 4 × 5000 = 2e4 N/m "
                  "is a quarter of a flat Ø10 NBR pad's lip in compression (Shore A 50, E ≈ 2.2 MPa, 50 mm² over "
                  "1.5 mm: 7e4 N/m), the pad being softer than its solid lip"),
    CellParameter("impratio", *IMPRATIO_RANGE, 1.0, "",
                  "the friction constraint's hardness, MuJoCo's elliptic-cone option/impratio: 1 is MuJoCo's default "
                  "(a contact loaded below μ·F_n still creeps); 100 is what MuJoCo Menagerie's legged robots use to "
                  "limit slip; parts that stick below μ·F_n (stiction) lie towards it. Fitted: 67.1 in realistic "
                  "(realistic-v1 held it at 1)"),
    CellParameter("sensor_lever_mm", 30.0, 80.0, 40.0, "mm",
                  "F/T sensor origin O_S above the peg bottom: the 5 mm peg, an SMC pad with its fitting (15–40 mm) "
                  "and the sensor's adapter; the paper's Tables 4–5 moments are 48–60 mm × the lateral force for "
                  "every method, which is the lever of moments read at O_S"),
)
PARAMETER_NAMES = tuple(p.name for p in CELL_PARAMETERS)
_BY_NAME = {p.name: p for p in CELL_PARAMETERS}
#: the friction spread of a cell around its mean (half-width of the per-part uniform draw)
FRICTION_HALF_WIDTH = 0.075
#: cells defined as another cell with some values replaced: name -> (base cell, values)
DERIVED_CELLS: dict[str, tuple[str, dict[str, float]]] = {
    "realistic-hard-friction": ("realistic-v1", {"impratio": 100.0}),
}
#: cells read from ``configs/cells/<name>.yaml`` (a calibration's result)
FILE_CELLS = ("realistic", "realistic-v1")
CELL_NAMES = (*FILE_CELLS, "realistic-v0", *DERIVED_CELLS)


def cell_file(name: str = "realistic") -> Path:
    """``<configs>/cells/<name>.yaml`` (the file need not exist)."""
    from fitrl.common.paths import config_dir

    return config_dir() / "cells" / f"{name}.yaml"


def check_cell_values(values: Mapping[str, float]) -> dict[str, float]:
    """``values`` checked: known names, finite numbers inside each parameter's bounds (one-line errors)."""
    unknown = sorted(set(values) - set(PARAMETER_NAMES))
    if unknown:
        raise ValueError(f"unknown cell parameter(s) {unknown}; allowed: {', '.join(PARAMETER_NAMES)}")
    out = {}
    for k, v in values.items():
        p = _BY_NAME[k]
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not np.isfinite(v):
            raise ValueError(f"cell parameter {k}={v!r}: expected a finite number of {p.unit or 'units'}")
        if not p.lo <= float(v) <= p.hi:
            raise ValueError(f"cell parameter {k}={v!r} {p.unit} outside its bounds [{p.lo:g}, {p.hi:g}] {p.unit} "
                             f"({p.source})")
        out[k] = float(v)
    return out


def cell_values(name: str = "realistic") -> dict[str, float]:
    """Every parameter's value in cell ``name`` (``realistic`` reads ``configs/cells/realistic.yaml``)."""
    if name not in CELL_NAMES:
        raise ValueError(f"unknown cell {name!r}; allowed: {', '.join(CELL_NAMES)}")
    if name in DERIVED_CELLS:
        base, over = DERIVED_CELLS[name]
        return {**cell_values(base), **check_cell_values(over)}
    values = {p.name: p.v0 for p in CELL_PARAMETERS}
    if name in FILE_CELLS:
        path = cell_file(name)
        if not path.is_file():
            raise FileNotFoundError(f"cell {name!r} has no file {path}: write it with "
                                    "python -m benchmarks.tools.calibrate_cell --write-cell")
        data = yaml.safe_load(path.read_text())
        fitted = data.get("values") if isinstance(data, dict) else None
        if not isinstance(fitted, dict) or sorted(fitted) != sorted(PARAMETER_NAMES):
            raise ValueError(f"{path}: expected 'values' with exactly {', '.join(PARAMETER_NAMES)}")
        values.update(check_cell_values(fitted))
    return values


def variation_overrides_for(values: Mapping[str, float]) -> dict:
    """The :class:`VariationConfig` fields a cell sets: hand-eye error, friction and cup-stiffness ranges."""
    v = {**{p.name: p.v0 for p in CELL_PARAMETERS}, **check_cell_values(values)}
    mu, s = v["friction_mean"], v["cup_stiffness_scale"]
    return {"camera_bias_mm": v["hand_eye_mm"], "camera_bias_deg": v["hand_eye_deg"],
            "friction": (round(max(mu - FRICTION_HALF_WIDTH, 0.01), 6), round(mu + FRICTION_HALF_WIDTH, 6)),
            "cup_stiffness_scale": (round(0.7 * s, 6), round(1.3 * s, 6))}


def variation_for(values: Mapping[str, float], base: VariationConfig | None = None) -> VariationConfig:
    """The per-episode variation of a cell: ``base`` (default: every factor on) with the cell's ranges."""
    return replace(VariationConfig() if base is None else base, **variation_overrides_for(values))


def cell_variation(cell: str = "realistic", variation: str = "realistic",
                   overrides: Mapping | None = None) -> VariationConfig:
    """``env.variation`` (none | realistic | one factor) in cell ``cell``: the cell's ranges, then ``overrides``
    (a config's ``env.variation_overrides``) over them.

    Examples:
        >>> cell_variation("realistic-v0").friction
        (0.15, 0.3)
        >>> cell_variation("realistic-v0", "none").enabled
        ()
    """
    from fitrl.envs.variation import variation_from_name

    return variation_from_name(variation, {**variation_overrides_for(cell_values(cell)), **dict(overrides or {})})


def cell_sim_config(cell: str = "realistic", episode_mm: Mapping | None = None) -> SimConfig:
    """The :class:`SimConfig` of cell ``cell``, with ``episode_mm`` (``EpisodeConfig.from_mm`` keys; None values:
    the cell's) over its episode geometry.

    Examples:
        >>> cfg = cell_sim_config("realistic-v0", {"start_gap_mm": 0.5, "success_depth_mm": None})
        >>> round(cfg.episode.start_gap * 1e3, 6), round(cfg.episode.success_depth * 1e3, 6)
        (0.5, 3.6)
    """
    sim = sim_config_for(cell_values(cell))
    given = {k: v for k, v in dict(episode_mm or {}).items() if v is not None}
    if not given:
        return sim
    ep = EpisodeConfig.from_mm(**{"success_depth_mm": sim.episode.success_depth * 1e3,
                                  "start_gap_mm": sim.episode.start_gap * 1e3,
                                  "axial_reward_exempt": sim.episode.axial_reward_exempt, **given})
    return replace(sim, episode=ep)


def sim_config_for(values: Mapping[str, float], base: SimConfig | None = None) -> SimConfig:
    """The :class:`SimConfig` of a cell: ``base`` with the cell's episode geometry, sensor lever and friction
    hardness (``impratio``)."""
    v = {**{p.name: p.v0 for p in CELL_PARAMETERS}, **check_cell_values(values)}
    base = SimConfig() if base is None else base
    ep = replace(base.episode, start_gap=v["start_gap_mm"] / 1e3, success_depth=v["success_depth_mm"] / 1e3)
    return replace(base, episode=ep, cup=replace(base.cup, sensor_lever=v["sensor_lever_mm"] / 1e3),
                   contact=replace(base.contact, impratio=v["impratio"]))


__all__ = ["CELL_NAMES", "CELL_PARAMETERS", "CellParameter", "DERIVED_CELLS", "FILE_CELLS", "FRICTION_HALF_WIDTH",
           "PARAMETER_NAMES",
           "cell_file", "cell_sim_config", "cell_values", "cell_variation", "check_cell_values", "sim_config_for",
           "variation_for", "variation_overrides_for"]
