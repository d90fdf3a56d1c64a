"""Task selector, Eq. 18 and the balanced / uniform alternatives."""

from __future__ import annotations

import pytest
import torch

from fitrl.collectors.task_selector import TaskSelector
from fitrl.training.config import ConfigError, load_config, validate_config


def test_proportional_matches_counts() -> None:
    counts = [100, 300, 600, 0]
    sel = TaskSelector(4, mode="proportional", seed=0)
    draws = torch.tensor([sel.select(counts) for _ in range(4000)])
    freq = torch.bincount(draws, minlength=4).double() / 4000
    p = torch.tensor([0.1, 0.3, 0.6, 0.0], dtype=torch.float64)
    # 4 sigma binomial bands
    sigma = (p * (1 - p) / 4000).sqrt()
    assert ((freq - p).abs() <= 4 * sigma + 1e-12).all(), freq
    assert sel.selection_counts == torch.bincount(draws, minlength=4).tolist()
    # all-empty buffers: uniform
    assert torch.allclose(sel.probabilities([0, 0, 0, 0]), torch.full((4,), 0.25, dtype=torch.float64))


def test_balanced_picks_argmin_with_random_ties() -> None:
    sel = TaskSelector(4, mode="balanced", seed=1)
    assert all(sel.select([5, 2, 9, 3]) == 1 for _ in range(50))
    tie = {sel.select([4, 1, 1, 7]) for _ in range(200)}
    assert tie == {1, 2}
    # simulated collection stays balanced: after k*n episodes of equal length, all counts equal
    counts = [0, 0, 0, 0]
    for _ in range(40):
        counts[sel.select(counts)] += 150
    assert counts == [1500] * 4


def test_uniform_and_determinism() -> None:
    a = TaskSelector(3, mode="uniform", seed=7)
    b = TaskSelector(3, mode="uniform", seed=7)
    sa = [a.select([0, 10, 1000]) for _ in range(300)]
    assert sa == [b.select([0, 10, 1000]) for _ in range(300)]
    assert set(sa) == {0, 1, 2}


def test_state_round_trip() -> None:
    sel = TaskSelector(4, mode="proportional", seed=3)
    for _ in range(10):
        sel.select([1, 2, 3, 4])
    state = sel.state_dict()
    ahead = [sel.select([1, 2, 3, 4]) for _ in range(20)]
    other = TaskSelector(4, mode="proportional", seed=999)
    other.load_state_dict(state)
    assert other.selection_counts == state["selection_counts"]
    assert [other.select([1, 2, 3, 4]) for _ in range(20)] == ahead
    with pytest.raises(ValueError, match="balanced"):
        TaskSelector(4, mode="balanced").load_state_dict(state)


def test_errors() -> None:
    with pytest.raises(ValueError, match="unknown task selector mode 'greedy'"):
        TaskSelector(4, mode="greedy")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="num_tasks"):
        TaskSelector(0)
    sel = TaskSelector(4, seed=0)
    with pytest.raises(ValueError, match="expected 4 buffer counts"):
        sel.select([1, 2, 3])
    with pytest.raises(ValueError, match=">= 0"):
        sel.select([1, -2, 3, 4])


def test_difficulty_gives_harder_subtasks_more_slots_with_a_floor() -> None:
    sel = TaskSelector(4, mode="difficulty", floor=0.1, ema=0.5, seed=0)
    assert torch.allclose(sel.probabilities([0] * 4), torch.full((4,), 0.25, dtype=torch.float64))  # nothing seen
    for j, s in ((0, False), (1, True), (2, True), (3, True)):
        sel.record(j, s)
    p = sel.probabilities([10] * 4)
    assert p[0] == pytest.approx(0.1 + 0.6) and p[1:].tolist() == pytest.approx([0.1] * 3)  # floor holds
    sel.record(0, True)  # ŝ_0 = 0.5 (ema 0.5)
    assert sel.success_ema[0] == pytest.approx(0.5) and sel.outcomes == [2, 1, 1, 1]
    assert sel.probabilities([10] * 4)[0] == pytest.approx(0.7)  # the only task with d > 0
    sel.record(0, True)
    sel.record(0, True)
    assert float(sel.probabilities([10] * 4).sum()) == pytest.approx(1.0)
    every = TaskSelector(2, mode="difficulty", seed=0)
    every.record(0, True), every.record(1, True)
    assert every.probabilities([1, 1]).tolist() == [0.5, 0.5]  # all solved: uniform
    draws = torch.bincount(torch.tensor([sel.select([1] * 4) for _ in range(2000)]), minlength=4)
    assert draws[0] > draws[1:].max() and draws.min() > 0


def test_difficulty_state_round_trip_and_bad_floors() -> None:
    sel = TaskSelector(3, mode="difficulty", seed=1)
    sel.record(2, True)
    other = TaskSelector(3, mode="difficulty", seed=5)
    other.load_state_dict(sel.state_dict())
    assert (other.success_ema, other.outcomes) == (sel.success_ema, sel.outcomes)
    for bad in (0.0, -0.1, 0.5, float("nan")):
        with pytest.raises(ValueError, match=r"floor=.*expected a number in \(0, 0.333333\]"):
            TaskSelector(3, mode="difficulty", floor=bad)
    with pytest.raises(ValueError, match="ema=0"):
        TaskSelector(3, ema=0)
    with pytest.raises(ValueError, match=r"task=3: expected an id in \[0, 3\)"):
        sel.record(3, True)


@pytest.mark.parametrize("overrides, pattern", [
    (["selector.floor=0"], r"selector\.floor=0(\.0)?: expected a number in \(0\.0, 0\.25\]"),
    (["selector.floor=0.3"], r"selector\.floor=0\.3"),
    (["selector.ema=0"], r"selector\.ema=0"),
    (["selector.mode=difficulty"], r"set collection\.parallel_tasks=selector"),
])
def test_selector_allocation_config_is_checked(overrides, pattern):
    with pytest.raises(ConfigError, match=pattern):
        validate_config(load_config(overrides=overrides))
    validate_config(load_config(overrides=["selector.mode=difficulty", "collection.parallel_tasks=selector"]))
