"""benchmarks/perf/ab.py: interleaved A/B blocks, per-pair ratios, median and inter-quartile range."""

from __future__ import annotations

import doctest
import statistics
import time

import pytest

from benchmarks.perf import ab


class FakeClock:
    """A clock that only moves when a fake workload 'works' (deterministic timings)."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _work(clock: FakeClock, log: list, name: str, seconds_per_unit, units: int = 10):
    def block() -> float:
        log.append(name)
        clock.t += units * seconds_per_unit()
        return units

    return block


def test_known_ratio_two_and_order_with_a_fake_clock():
    clock, log = FakeClock(), []
    drift = [1 + 0.1 * i for i in range(10)]  # the machine slows from x1.0 to x1.9, pair by pair

    def per_unit(base):
        return lambda: base * drift[(len(log) - 1) // 2]  # the pair this block belongs to

    blocks = {"A": _work(clock, log, "A", per_unit(1e-3)), "B": _work(clock, log, "B", per_unit(2e-3))}
    res = ab.interleave(blocks, pairs=9, warmup=1, clock=clock)  # B: twice as long per unit as A
    assert log == res.order == ["A", "B"] * 10  # alternating, warm-up pair first
    assert res.pairs == 9
    st = res.ratio_stats("A", "B")
    assert st["ratio_median"] == pytest.approx(2.0) and st["pairs"] == 9
    assert st["ratio_iqr"] == pytest.approx([2.0, 2.0])  # the drift cancels pair by pair
    # the rates themselves drift: A's spread is wide, the warm-up pair (x1.0) is left out
    a = res.side("A", digits=6)
    assert max(a["per_pair"]) == pytest.approx(1 / (1e-3 * 1.1))
    assert a["iqr"][1] - a["iqr"][0] > 50
    assert a["mean"] == pytest.approx(a["units"] / a["seconds"], rel=1e-3)


def test_three_sides_round_robin_and_ratio_spread():
    clock, log = FakeClock(), []
    speeds = {"x": [1.0, 2.0, 3.0, 4.0, 5.0], "y": [1.0] * 5, "z": [2.0] * 5}
    it = {k: iter(v) for k, v in speeds.items()}
    blocks = {k: _work(clock, log, k, (lambda k=k: 1.0 / next(it[k])), units=1) for k in speeds}
    res = ab.interleave(blocks, pairs=5, warmup=0, clock=clock)
    assert res.order == ["x", "y", "z"] * 5
    st = res.ratio_stats("x", "z")  # 0.5, 1, 1.5, 2, 2.5
    assert st["ratio_median"] == pytest.approx(1.5)
    assert st["ratio_iqr"] == pytest.approx([1.0, 2.0])  # inclusive quartiles of the five values
    assert res.side("x")["median"] == pytest.approx(3.0)


def test_real_clock_times_each_block_and_drops_the_warmup():
    """The default clock is the real one: each kept block took at least its sleep (a lower bound that
    load cannot break; speed ratios on a real clock belong in the benchmarks, not here)."""
    res = ab.interleave({"A": lambda: (time.sleep(0.004), 1.0)[1], "B": lambda: (time.sleep(0.008), 2.0)[1]},
                        pairs=10, warmup=1)
    assert res.order == ["A", "B"] * 11
    assert len(res.seconds["A"]) == len(res.seconds["B"]) == 10  # the warm-up pair is not kept
    assert min(res.seconds["A"]) >= 0.004 and min(res.seconds["B"]) >= 0.008
    assert res.units["B"] == [2.0] * 10
    rates = [(1 / a) / (2 / b) for a, b in zip(res.seconds["A"], res.seconds["B"])]
    assert res.ratio("A", "B") == pytest.approx(rates)


def test_spread_matches_statistics():
    vals = [3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0]
    s = ab.spread(vals)
    q = statistics.quantiles(vals, n=4, method="inclusive")
    assert s == {"median": statistics.median(vals), "iqr": [q[0], q[2]]}
    assert ab.spread([7.0]) == {"median": 7.0, "iqr": [7.0, 7.0]}


def test_for_seconds_and_repeat_blocks():
    clock = FakeClock()

    def step():
        clock.t += 0.3
        return 2.0

    assert ab.for_seconds(step, 1.0, clock=clock)() == 8.0  # 4 steps reach 1.2 s >= 1 s
    assert ab.repeat(lambda: 3.0, 4)() == 12.0


def test_bad_input_names_the_value():
    with pytest.raises(ValueError, match=r"pairs=0: expected an integer >= 1"):
        ab.interleave({"a": lambda: 1.0}, pairs=0)
    with pytest.raises(ValueError, match=r"warmup=-1"):
        ab.interleave({"a": lambda: 1.0}, pairs=1, warmup=-1)
    with pytest.raises(ValueError, match="at least one side"):
        ab.interleave({}, pairs=1)
    with pytest.raises(ValueError, match=r"block 'a': units=0.0"):
        ab.interleave({"a": lambda: 0.0}, pairs=1)
    with pytest.raises(ValueError, match=r"seconds=0: expected a number in \(0, inf\]"):
        ab.for_seconds(lambda: 1.0, 0)
    with pytest.raises(ValueError, match=r"values=\[\]"):
        ab.spread([])


def test_module_doctest():
    assert doctest.testmod(ab).failed == 0
