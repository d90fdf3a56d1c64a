"""Multi-task collection: slot-to-subtask schedule and the Eq. 18 task selector, the warm-up behaviour,
the collection policy, and per-task replay buffers (§3.3)."""

from fitrl.collectors.replay import (
    buffer_counts,
    bytes_per_transition,
    extend_by_task,
    load_task_buffers,
    make_task_buffers,
    sample_all,
    save_task_buffers,
)
from fitrl.collectors.factory import make_collector
from fitrl.collectors.schedule import CollectionPolicy, TaskSchedule
from fitrl.collectors.task_selector import TASK_SELECTOR_MODES, TaskSelector
from fitrl.collectors.warmup import WARMUP_POLICIES, TwoPhaseWarmup

__all__ = [
    "CollectionPolicy",
    "TaskSchedule",
    "TwoPhaseWarmup",
    "WARMUP_POLICIES",
    "TASK_SELECTOR_MODES",
    "TaskSelector",
    "buffer_counts",
    "bytes_per_transition",
    "extend_by_task",
    "load_task_buffers",
    "make_collector",
    "make_task_buffers",
    "sample_all",
    "save_task_buffers",
]
