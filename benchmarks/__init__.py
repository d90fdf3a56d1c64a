"""Benchmarks, reproductions, studies and data tools of fitrl, run from the repository root as modules.

``python -m benchmarks.<kind>.<name>`` (kinds: :mod:`benchmarks.perf`, :mod:`benchmarks.reproduce`,
:mod:`benchmarks.studies`, :mod:`benchmarks.tools`); ``benchmarks/README.md`` lists what each answers.
Every script writes its one current result, with its ``provenance``, under :data:`RESULTS`.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["RESULTS", "ROOT", "cell_suffix"]

#: the repository root (``benchmarks/`` lives directly in it)
ROOT: Path = Path(__file__).resolve().parent.parent

#: where every script writes its current result JSON (one file per script and setting)
RESULTS: Path = ROOT / "benchmarks" / "results"


def cell_suffix(cell: str) -> str:
    """The part of a result file's name that names a cell other than the default ``realistic``.

    Examples:
        >>> cell_suffix("realistic"), cell_suffix("realistic-v1")
        ('', '_v1')
    """
    return "" if cell == "realistic" else "_" + cell.removeprefix("realistic-")
