"""Interleaved A/B timing: ratios with spreads instead of one noisy block per side.

Every side is set up once, in the same process; then the sides run in alternating short blocks,
``A B A B …`` (``A B C A B C …`` with more sides), so slow drifts of the machine (another job, thermal
state, the allocator) hit every side alike. One *pair* is one block of every side; the first
``warmup`` pairs are run and discarded. Each block returns the work units it did (control steps,
updates); the helper times it, so a block's rate is ``units / seconds``. The ratio of two sides is
taken per pair (``rate_A / rate_B`` of the same pair) and summarised by its median and inter-quartile
range (quartiles: ``statistics.quantiles(method="inclusive")``, i.e. linear interpolation)::

    >>> import itertools
    >>> t = itertools.count()                   # a fake clock: every reading is one second later
    >>> clock = lambda: float(next(t))
    >>> res = interleave({"a": lambda: 2.0, "b": lambda: 1.0}, pairs=3, warmup=1, clock=clock)
    >>> res.order                               # warm-up pair included
    ['a', 'b', 'a', 'b', 'a', 'b', 'a', 'b']
    >>> res.rates["a"], res.rates["b"]          # units / s of the 3 measured pairs
    ([2.0, 2.0, 2.0], [1.0, 1.0, 1.0])
    >>> res.ratio_stats("a", "b")
    {'ratio_median': 2.0, 'ratio_iqr': [2.0, 2.0], 'pairs': 3, 'per_pair': [2.0, 2.0, 2.0]}

Used by :mod:`benchmarks.perf.env`, :mod:`benchmarks.perf.learner` and :mod:`benchmarks.perf.ray_collection`; imports nothing but the standard library and
:mod:`fitrl.common.validate` (benchmarks may import fitrl, fitrl never imports benchmarks).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from fitrl.common.validate import check_int, check_number

__all__ = ["ABResult", "Block", "for_seconds", "interleave", "repeat", "spread"]

#: one block of work: runs it and returns how many units (steps, updates) it did
Block = Callable[[], float]


def spread(values: Sequence[float], digits: int | None = None) -> dict:
    """``{"median", "iqr": [q25, q75]}`` of ``values`` (one value: all three equal).

    ``digits``: round the three numbers (``None``: as computed)."""
    vals = [float(v) for v in values]
    if not vals:
        raise ValueError("values=[]: expected at least one value")
    if len(vals) == 1:
        q25 = med = q75 = vals[0]
    else:
        q25, med, q75 = statistics.quantiles(vals, n=4, method="inclusive")
    r = (lambda x: x) if digits is None else (lambda x: round(x, digits))
    return {"median": r(med), "iqr": [r(q25), r(q75)]}


def for_seconds(step: Callable[[], float], seconds: float, clock: Callable[[], float] = time.perf_counter) -> Block:
    """A block that repeats ``step()`` (which returns its units) until ``seconds`` have passed (at
    least once) and returns the units done."""
    check_number("seconds", seconds, lo=0, open_lo=True)

    def block() -> float:
        units, t0 = 0.0, clock()
        while True:
            units += step()
            if clock() - t0 >= seconds:
                return units

    return block


def repeat(step: Callable[[], float], times: int) -> Block:
    """A block that calls ``step()`` ``times`` times and returns the units done."""
    check_int("times", times, lo=1)

    def block() -> float:
        return float(sum(step() for _ in range(times)))

    return block


@dataclass
class ABResult:
    """What :func:`interleave` measured: per side the units, seconds and rate of each measured pair
    (warm-up pairs left out), and the order every block ran in (warm-up included)."""

    names: tuple[str, ...]
    warmup: int
    units: dict[str, list[float]] = field(default_factory=dict)
    seconds: dict[str, list[float]] = field(default_factory=dict)
    order: list[str] = field(default_factory=list)

    @property
    def pairs(self) -> int:
        return len(self.units[self.names[0]])

    @property
    def rates(self) -> dict[str, list[float]]:
        return {k: [u / s for u, s in zip(self.units[k], self.seconds[k])] for k in self.names}

    def side(self, name: str, digits: int = 1) -> dict:
        """One side's rate: ``median``, ``iqr`` ([q25, q75]) over the pairs, ``mean`` (all units / all
        seconds), ``units`` and ``seconds`` in total, and the rate of each pair (``per_pair``)."""
        rates = self.rates[name]
        units, secs = sum(self.units[name]), sum(self.seconds[name])
        return {**spread(rates, digits), "mean": round(units / secs, digits), "units": units,
                "seconds": round(secs, 4), "per_pair": [round(r, digits) for r in rates]}

    def ratio(self, num: str, den: str) -> list[float]:
        """``rate[num] / rate[den]`` of each measured pair."""
        a, b = self.rates[num], self.rates[den]
        return [x / y for x, y in zip(a, b)]

    def ratio_stats(self, num: str, den: str, digits: int = 3) -> dict:
        """``{"ratio_median", "ratio_iqr": [q25, q75], "pairs", "per_pair"}`` of ``num / den``."""
        r = self.ratio(num, den)
        s = spread(r, digits)
        return {"ratio_median": s["median"], "ratio_iqr": s["iqr"], "pairs": len(r),
                "per_pair": [round(x, digits) for x in r]}


def interleave(blocks: Mapping[str, Block], pairs: int, warmup: int = 1,
               clock: Callable[[], float] = time.perf_counter) -> ABResult:
    """Run ``warmup + pairs`` rounds of one block per side, in the mapping's order each round
    (``A B A B …``); time each block with ``clock``; keep the last ``pairs`` rounds.

    A block must do some work (units > 0) in a measurable time (> 0 s), else ``ValueError``."""
    names = tuple(blocks)
    if not names:
        raise ValueError("blocks={}: expected at least one side")
    check_int("pairs", pairs, lo=1)
    check_int("warmup", warmup, lo=0)
    res = ABResult(names, warmup, {k: [] for k in names}, {k: [] for k in names})
    for i in range(warmup + pairs):
        for name in names:
            res.order.append(name)
            t0 = clock()
            units = float(blocks[name]())
            dt = clock() - t0
            if not units > 0 or not dt > 0:
                raise ValueError(f"block {name!r}: units={units}, seconds={dt}: expected both > 0")
            if i >= warmup:
                res.units[name].append(units)
                res.seconds[name].append(dt)
    return res
