"""The README's composition example runs as written (so it cannot rot)."""

import re
from pathlib import Path

import torch


def test_readme_example_runs():
    text = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python example"
    scope: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), scope)
    counts = [len(scope["buffers"][j]) for j in range(4)]
    assert all(c > 0 for c in counts)
    grads = [p.grad for p in scope["critic_params"] if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
