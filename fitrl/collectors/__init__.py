"""Collectors: per-task replay buffers (§3.3) and the Eq. 18 task selector."""

from fitrl.collectors.replay import (
    buffer_counts,
    bytes_per_transition,
    extend_by_task,
    load_task_buffers,
    make_task_buffers,
    sample_all,
    save_task_buffers,
)
from fitrl.collectors.task_selector import TASK_SELECTOR_MODES, TaskSelector

__all__ = [
    "TASK_SELECTOR_MODES",
    "TaskSelector",
    "buffer_counts",
    "bytes_per_transition",
    "extend_by_task",
    "load_task_buffers",
    "make_task_buffers",
    "sample_all",
    "save_task_buffers",
]
