"""The constant baselines' tuned gains, per simulated cell: FVFC-CP's k̂ and FBCC's gains.

A constant controller's gains are tuned in one cell (``benchmarks/tools/gain_search.py``, the same seeded search
for both methods), so each cell carries its own:

- the default cell ``realistic``: k̂ is :data:`~fitrl.transforms.controller.DEFAULT_K_HAT` (in code: it is also
  the learned methods' prior, Eq. 14) and FBCC's gains are ``configs/gains/fbcc.yaml``;
- another cell: ``configs/gains/<cell>/<baseline>.yaml`` (``fvfc-cp.yaml``, ``fbcc.yaml``), written from that
  cell's search result by ``python -m benchmarks.tools.gain_search --gains-from RESULT --cell <cell>``;
- a derived probe (:data:`~fitrl.envs.cells.DERIVED_CELLS`, e.g. ``realistic-hard-friction``) uses its base
  cell's gains, as it was measured with them; a cell with no search of its own (``realistic-v0``) the default
  cell's.

Every gains file holds ``gains: {name: value}`` and the search budget that produced them (``search:
{evaluated_sets, trials_per_set, ...}``), and is found like the training configs: ``$FITRL_CONFIG_DIR``, else the
repository's ``configs/``, else the copy shipped in the wheel.

Examples:
    >>> from fitrl.transforms.controller import DEFAULT_K_HAT, K_HAT_V1
    >>> bool(torch.equal(tuned_gains("fvfc-cp"), DEFAULT_K_HAT))
    True
    >>> bool(torch.allclose(tuned_gains("fvfc-cp", "realistic-v1"), K_HAT_V1))
    True
    >>> gains_cell("fbcc", "realistic-hard-friction")
    'realistic-v1'
"""

from __future__ import annotations

from pathlib import Path

import torch
import yaml

from fitrl.common.paths import config_dir as _config_dir
from fitrl.envs.cells import CELL_NAMES, DERIVED_CELLS
from fitrl.transforms.controller import DEFAULT_K_HAT, check_gains
from fitrl.transforms.fbcc import FBCC_GAIN_NAMES, check_fbcc_gains
from fitrl.transforms.gains import GAIN_NAMES

__all__ = ["DEFAULT_CELL", "TUNED_BASELINES", "gains_cell", "gains_file", "load_gains_file", "tuned_gains"]

#: the cell whose gains live at the top of ``configs/gains/`` (and, for FVFC-CP, in code)
DEFAULT_CELL = "realistic"
#: Constant baselines whose gains a seeded search tunes, and the names of those gains.
TUNED_BASELINES = {"fvfc-cp": GAIN_NAMES, "fbcc": FBCC_GAIN_NAMES}


def _check_baseline(baseline: str) -> None:
    if baseline not in TUNED_BASELINES:
        raise ValueError(f"baseline={baseline!r}: no tuned gains are defined for it; tuned baselines: "
                         f"{', '.join(TUNED_BASELINES)}")


def _check_cell(cell: str) -> None:
    if cell not in CELL_NAMES:
        raise ValueError(f"unknown cell {cell!r}; allowed: {', '.join(CELL_NAMES)}")


def gains_file(baseline: str, cell: str = DEFAULT_CELL) -> Path:
    """``<configs>/gains/<baseline>.yaml`` for the default cell, else ``<configs>/gains/<cell>/<baseline>.yaml``
    (the file need not exist)."""
    _check_cell(cell)
    root = _config_dir() / "gains"
    return root / f"{baseline}.yaml" if cell == DEFAULT_CELL else root / cell / f"{baseline}.yaml"


def gains_cell(baseline: str, cell: str = DEFAULT_CELL) -> str:
    """The cell whose tuned gains ``baseline`` uses in ``cell``: ``cell`` itself where it has them, a derived
    probe's base cell, else the default cell (module doc)."""
    _check_baseline(baseline)
    _check_cell(cell)
    while cell in DERIVED_CELLS:
        cell = DERIVED_CELLS[cell][0]
    if cell != DEFAULT_CELL and not gains_file(baseline, cell).is_file():
        return DEFAULT_CELL
    return cell


def load_gains_file(baseline: str, cell: str = DEFAULT_CELL) -> dict:
    """The parsed gains file of ``baseline`` in ``cell`` (no fallback); a clear error naming it when there is none."""
    _check_baseline(baseline)
    path = gains_file(baseline, cell)
    if not path.is_file():
        raise FileNotFoundError(f"baseline={baseline!r} has no tuned gains file {path}: write it with "
                                f"python -m benchmarks.tools.gain_search --method {baseline} --write-gains")
    data = yaml.safe_load(path.read_text())
    names = TUNED_BASELINES[baseline]
    gains = data.get("gains") if isinstance(data, dict) else None
    if not isinstance(gains, dict) or sorted(gains) != sorted(names):
        raise ValueError(f"{path}: expected 'gains' with exactly {', '.join(names)}, got "
                         f"{sorted(gains) if isinstance(gains, dict) else gains!r}")
    return data


def tuned_gains(baseline: str, cell: str = DEFAULT_CELL) -> torch.Tensor:
    """The tuned constant gains of ``baseline`` in ``cell`` (:func:`gains_cell`), checked against their bounds."""
    src = gains_cell(baseline, cell)
    if baseline == "fvfc-cp" and src == DEFAULT_CELL:
        return DEFAULT_K_HAT.clone()
    data = load_gains_file(baseline, src)
    g = torch.tensor([float(data["gains"][n]) for n in TUNED_BASELINES[baseline]], dtype=torch.float32)
    name = f"{gains_file(baseline, src)} gains"
    return check_gains(g, name) if baseline == "fvfc-cp" else check_fbcc_gains(g, name)
