"""Task selector for the next episode (paper Eq. 18, §3.3).

The paper prints

    p(T_j) = N(RB_j) / Σ_i N(RB_i)                                           (Eq. 18)

(``"proportional"``: tasks with *more* data are picked *more* often), while its text says the aim is
a balanced data set, which that formula does not give. So three modes are offered:

* ``"balanced"`` (default): the task whose buffer holds the fewest transitions, ties broken at random;
* ``"proportional"``: Eq. 18 as printed (uniform while every buffer is empty); reported as an ablation.
  Note that from empty buffers it locks onto the first task drawn (a task with N = 0 has p = 0 once
  another has data), unless the buffers are pre-filled for every task (e.g. warm-up episodes);
* ``"uniform"``: every task with probability 1/n;
* ``"difficulty"``: Eq. 18 as an allocation of env slots to subtasks at each reset (the issue's
  batched form): harder subtasks get more episodes, every task at least ``floor``:
  ``p(T_j) = floor + (1 − n·floor) · d_j / Σ_i d_i`` with ``d_j = 1 − ŝ_j``, ŝ_j an exponential
  moving average (rate ``ema``) of the success of T_j's finished training episodes
  (:meth:`TaskSelector.record`); a task without a finished episode counts as d_j = 1, and when every
  d_j is 0 the draw is uniform. ``floor`` must lie in (0, 1/n] (1/n: uniform).

Examples:
    >>> sel = TaskSelector(4, mode="balanced", seed=0)
    >>> sel.select([10, 3, 7, 3]) in (1, 3)
    True
    >>> sum(sel.selection_counts)
    1
    >>> hard = TaskSelector(2, mode="difficulty", floor=0.1, seed=0)
    >>> hard.record(0, True); hard.record(1, False)
    >>> [round(float(x), 2) for x in hard.probabilities([5, 5])]
    [0.1, 0.9]
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import torch

from fitrl.common.validate import check_int, check_number

__all__ = ["TaskSelector", "TASK_SELECTOR_MODES"]

Mode = Literal["balanced", "proportional", "uniform", "difficulty"]
TASK_SELECTOR_MODES: tuple[str, ...] = ("balanced", "proportional", "uniform", "difficulty")


class TaskSelector:
    """Picks the next episode's task from the per-task buffer counts N(RB_j) (Eq. 18).

    Args:
        num_tasks: ``n`` (>= 1).
        mode: ``"balanced"`` | ``"proportional"`` | ``"uniform"`` | ``"difficulty"``.
        seed: seeds a private ``torch.Generator`` (ignored when ``generator`` is given).
        generator: an explicit generator (its state is saved by :meth:`state_dict`).
        floor: ``difficulty``: every task's least probability, in (0, 1/n].
        ema: ``difficulty``: the success average's rate per finished episode, in (0, 1].

    Attributes:
        selection_counts: how many times each task was chosen (for logging).
    """

    def __init__(
        self,
        num_tasks: int,
        mode: Mode = "balanced",
        seed: int | None = None,
        generator: torch.Generator | None = None,
        floor: float = 0.1,
        ema: float = 0.05,
    ) -> None:
        check_int("num_tasks", num_tasks, lo=1)
        if mode not in TASK_SELECTOR_MODES:
            raise ValueError(f"unknown task selector mode {mode!r}; choose one of {TASK_SELECTOR_MODES}.")
        top = 1.0 / num_tasks
        if not (isinstance(floor, (int, float)) and 0.0 < floor <= top + 1e-12):  # False for NaN
            raise ValueError(f"floor={floor!r}: every task needs a share > 0 of the slots; expected a number in "
                             f"(0, {top:g}] (1/n for n = {num_tasks} tasks: uniform)")
        check_number("ema", ema, lo=0.0, hi=1.0, open_lo=True)
        self.num_tasks = num_tasks
        self.mode: str = mode
        self.floor, self.ema = float(floor), float(ema)
        self.success_ema: list[float] = [0.0] * num_tasks  # ŝ_j (difficulty)
        self.outcomes: list[int] = [0] * num_tasks  # finished episodes recorded per task
        if generator is None:
            generator = torch.Generator()
            generator.manual_seed(int(seed) if seed is not None else int(torch.seed() % 2**63))
        self.generator = generator
        self.selection_counts: list[int] = [0] * num_tasks

    def probabilities(self, counts: Sequence[int]) -> torch.Tensor:
        """The selection distribution ``p(T_j)`` for the given counts (float64, sums to 1)."""
        c = self._check_counts(counts)
        if self.mode == "uniform" or (self.mode == "proportional" and c.sum() == 0):
            return torch.full((self.num_tasks,), 1.0 / self.num_tasks, dtype=torch.float64)
        if self.mode == "proportional":
            return c / c.sum()
        if self.mode == "difficulty":
            s = torch.tensor(self.success_ema, dtype=torch.float64)
            d = torch.where(torch.tensor(self.outcomes) > 0, 1.0 - s, torch.ones_like(s)).clamp(min=0.0)
            if float(d.sum()) <= 0.0:
                return torch.full((self.num_tasks,), 1.0 / self.num_tasks, dtype=torch.float64)
            return self.floor + (1.0 - self.num_tasks * self.floor) * d / d.sum()
        is_min = (c == c.min()).double()  # balanced: uniform over the argmin set
        return is_min / is_min.sum()

    def select(self, counts: Sequence[int]) -> int:
        """Draws the next task id in ``[0, n)`` given ``counts[j] = N(RB_j)``."""
        p = self.probabilities(counts)
        task = int(torch.multinomial(p, 1, generator=self.generator))
        self.selection_counts[task] += 1
        return task

    __call__ = select

    def record(self, task: int, success: bool) -> None:
        """A finished training episode of ``task``: updates ŝ_task (the first one sets it)."""
        j = int(task)
        if not 0 <= j < self.num_tasks:
            raise ValueError(f"task={task!r}: expected an id in [0, {self.num_tasks})")
        x = 1.0 if success else 0.0
        self.success_ema[j] = x if self.outcomes[j] == 0 else self.success_ema[j] + self.ema * (x - self.success_ema[j])
        self.outcomes[j] += 1

    def _check_counts(self, counts: Sequence[int]) -> torch.Tensor:
        c = torch.as_tensor(list(counts), dtype=torch.float64)
        if c.shape != (self.num_tasks,):
            raise ValueError(f"expected {self.num_tasks} buffer counts, got {len(c)}: {list(counts)}.")
        if (c < 0).any():
            raise ValueError(f"buffer counts must be >= 0, got {list(counts)}.")
        return c

    def state_dict(self) -> dict[str, Any]:
        """Mode, selection counts and RNG state, for checkpoint/resume."""
        return {
            "num_tasks": self.num_tasks,
            "mode": self.mode,
            "selection_counts": list(self.selection_counts),
            "rng_state": self.generator.get_state(),
            "success_ema": list(self.success_ema),
            "outcomes": list(self.outcomes),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restores :meth:`state_dict`; the task count and mode must match."""
        if state["num_tasks"] != self.num_tasks or state["mode"] != self.mode:
            raise ValueError(
                f"checkpoint has a {state['num_tasks']}-task {state['mode']!r} selector, this one is "
                f"a {self.num_tasks}-task {self.mode!r} selector."
            )
        self.selection_counts = [int(x) for x in state["selection_counts"]]
        self.generator.set_state(state["rng_state"])
        self.success_ema = [float(x) for x in state.get("success_ema", [0.0] * self.num_tasks)]
        self.outcomes = [int(x) for x in state.get("outcomes", [0] * self.num_tasks)]

    def __repr__(self) -> str:
        return f"TaskSelector(num_tasks={self.num_tasks}, mode={self.mode!r}, selection_counts={self.selection_counts})"
