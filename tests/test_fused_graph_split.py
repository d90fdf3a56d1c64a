"""``benchmarks/perf/fused_graph_split.py``: its input checks and the pieces that need no compiled graph."""

from __future__ import annotations

import types

import pytest
import torch

from benchmarks.perf import fused_graph_split as fgs


@pytest.mark.parametrize("flag, value", [("--inputs", "fresh"), ("--malloc", "off"), ("--blocks", "0")])
def test_bad_flags_are_refused_naming_the_value(flag: str, value: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        fgs.main([flag, value, "--result", "-"])
    assert value in capsys.readouterr().err


def test_matmul_flops_counts_each_extern_matmul_from_its_shapes() -> None:
    """A stand-in for an Inductor module: one bmm, one addmm; FLOPs 2·M·K·N each, the real kernels restored."""
    real = types.SimpleNamespace(bmm=lambda a, b, out=None: torch.bmm(a, b, out=out),
                                 addmm=lambda c, a, b, out=None: torch.addmm(c, a, b, out=out),
                                 mm=torch.mm, baddbmm=torch.baddbmm)
    mod = types.ModuleType("fake_graph")
    mod.extern_kernels = real

    def call(args: list) -> None:
        x, w, c, a, b = args
        mod.extern_kernels.bmm(x, w)
        mod.extern_kernels.addmm(c, a, b)

    mod.call = call
    args = [torch.ones(3, 4, 5), torch.ones(3, 5, 6), torch.ones(7), torch.ones(2, 8), torch.ones(8, 7)]
    assert fgs._matmul_flops(mod, args) == 2 * 3 * 4 * 5 * 6 + 2 * 2 * 8 * 7
    assert mod.extern_kernels is real


def test_quiet_malloc_reports_what_it_set() -> None:
    out = fgs._quiet_malloc()
    assert out is None or "M_MMAP_THRESHOLD" in out
