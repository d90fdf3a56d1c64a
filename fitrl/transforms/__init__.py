"""Transforms: task one-hot encoding (Eqs. 16–17) and its inverse (Eq. 23)."""

from fitrl.transforms.task_encoding import (
    TaskEncoding,
    TaskStrip,
    decode_task_id,
    encode_task,
    strip_task_encoding,
)

__all__ = ["TaskEncoding", "TaskStrip", "decode_task_id", "encode_task", "strip_task_encoding"]
