"""The README's composition example runs as written, and its env key tables match the specs (so neither can rot)."""

import ast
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


def _key_tables(text: str) -> list[list[tuple[str, str]]]:
    """The README's env key tables: per table, (first cell, shape cell) of every row."""
    section = text.split("## The env's keys", 1)[1].split("\n## ", 1)[0]
    tables, rows = [], []
    for line in section.splitlines() + [""]:
        if line.startswith("| ") and not line.startswith("| key |"):
            cells = [c.strip() for c in line.strip("|").split(" | ")]
            rows.append((cells[0], cells[1]))
        elif rows:
            tables.append(rows)
            rows = []
    return tables


def test_readme_key_tables_match_the_specs():
    from fitrl.envs import FitRange, PegInHoleEnv, decompose_fit_range
    from fitrl.transforms.agent_env import make_agent_env

    text = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    tasks = decompose_fit_range(FitRange(), n=4)
    n = 3
    envs = [PegInHoleEnv(tasks, num_envs=n, seed=0), make_agent_env(tasks, num_envs=n, seed=0)]
    tables = _key_tables(text)
    assert len(tables) == len(envs)
    checked = 0
    for env, rows in zip(envs, tables):
        specs = {**dict(env.observation_spec.items(True, True)), **dict(env.full_reward_spec.items(True, True)),
                 **dict(env.full_done_spec.items(True, True)), "action": env.action_spec}
        for cell, shape in rows:
            want = tuple(n if s.strip() == "N" else int(s) for s in shape.strip("`[]").split(","))
            keys = ["action"] if cell == "action" else [
                ast.literal_eval(k) for k in re.findall(r'`(\("[^`]*"\)|"[^"`]+")`', cell)]
            assert keys, f"no key in README row {cell!r}"
            for key in keys:
                assert key in specs, f"README names {key!r}, not in the env's specs"
                assert tuple(specs[key].shape) == want, f"{key!r}: README {want}, spec {tuple(specs[key].shape)}"
                checked += 1
        env.close()
    assert checked >= 20
