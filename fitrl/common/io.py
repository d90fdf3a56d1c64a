"""Atomic file writes and strict JSON: a kill mid-write never leaves half a file.

Every writer goes through a temporary file in the same folder, is flushed to disk and then
``os.replace``-d onto the target, so a reader sees either the old file or the new one.

Examples:
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "r.json"
    >>> write_json_atomic(p, {"x": float("nan")}) == p
    True
    >>> p.read_text().split()
    ['{', '"x":', 'null', '}']
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import IO, Any, Callable

__all__ = ["atomic_write", "first_bad_jsonl_line", "json_safe", "save_torch_atomic", "write_json_atomic", "write_text_atomic"]


def atomic_write(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> Path:
    """Call ``write(f)`` on ``path.tmp`` opened for binary writing, fsync, then replace ``path``."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) atomically."""
    return atomic_write(path, lambda f: f.write(text.encode()))


def json_safe(obj: Any) -> Any:
    """``obj`` as plain strict-JSON values, recursively: NaN/±Inf (python or numpy) become ``None``;
    numpy scalars and arrays (and tensors) become python numbers and lists, tuples lists."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "dtype") and hasattr(obj, "tolist"):  # numpy scalar / array, torch tensor
        return json_safe(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json_atomic(path: str | os.PathLike, obj: Any, indent: int = 1) -> Path:
    """Write ``obj`` as strict JSON (:func:`json_safe`: NaN/Inf become ``null``) atomically; a value that
    is still not strict JSON is a ``ValueError`` and nothing is written."""
    return write_text_atomic(path, json.dumps(json_safe(obj), indent=indent, default=float, allow_nan=False))


def save_torch_atomic(obj: Any, path: str | os.PathLike) -> Path:
    """``torch.save`` atomically (load it back with ``torch.load(..., weights_only=True)``)."""
    import torch

    return atomic_write(path, lambda f: torch.save(obj, f))


def read_json_object(path: str | os.PathLike, advice: str, error: type[Exception] = ValueError) -> dict:
    """A JSON object from ``path`` (UTF-8, JSON only: nothing is unpickled); anything else raises
    ``error`` naming the file and ``advice`` (what to do about it)."""
    f = Path(path)
    try:
        text = f.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{f} is not a text file (damaged?): {advice}") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{f} is not a JSON object ({str(e).splitlines()[0]}): {advice}") from None
    if not isinstance(obj, dict):
        raise error(f"{f} holds a JSON {type(obj).__name__}, not an object: {advice}")
    return obj


def first_bad_jsonl_line(text: str) -> int | None:
    """1-based number of the first line of JSON-lines ``text`` that is neither blank nor a JSON object."""
    for k, line in enumerate(text.splitlines(), 1):
        try:
            ok = not line.strip() or isinstance(json.loads(line), dict)
        except json.JSONDecodeError:
            ok = False
        if not ok:
            return k
    return None
