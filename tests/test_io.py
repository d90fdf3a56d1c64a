"""Strict JSON out of ``fitrl.common.io``: NaN/Inf of python and numpy become null, numpy values plain."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from fitrl.common.io import json_safe, write_json_atomic


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), np.float64("nan"), np.float32("nan"),
                                 np.float32("inf"), np.float16("-inf"), torch.tensor(float("nan"))])
def test_json_safe_turns_every_non_finite_float_into_none(bad):
    out = json_safe({"a": bad, "b": [1.5, bad], "c": (bad,)})
    assert out == {"a": None, "b": [1.5, None], "c": [None]}
    json.dumps(out, allow_nan=False)  # strict JSON: raises on a NaN left in


def test_json_safe_makes_numpy_values_plain():
    out = json_safe({"f": np.float32(0.5), "i": np.int64(3), "b": np.bool_(True),
                     "arr": np.array([[1.0, np.nan], [np.inf, 2.0]]), "t": torch.tensor([1, 2])})
    assert out == {"f": 0.5, "i": 3, "b": True, "arr": [[1.0, None], [None, 2.0]], "t": [1, 2]}
    assert type(out["f"]) is float and type(out["i"]) is int and type(out["b"]) is bool


def test_written_json_is_strict(tmp_path):
    f = write_json_atomic(tmp_path / "r.json", {"x": np.float32("nan"), "y": [np.float64("inf"), np.int32(2)]})
    text = f.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"x": None, "y": [None, 2]}


def test_a_value_json_safe_cannot_clean_is_refused_and_nothing_written(tmp_path):
    class Weird:  # json.dumps falls back to float(): NaN, which strict JSON refuses
        def __float__(self) -> float:
            return float("nan")

    with pytest.raises(ValueError, match="JSON compliant"):
        write_json_atomic(tmp_path / "w.json", {"w": Weird()})
    assert list(tmp_path.iterdir()) == []
