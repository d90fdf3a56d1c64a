"""The evaluation stage runs each of the protocol's episodes once: the episode count per method, planned
(``planned_episodes``, what ``fitrl run`` orders its evaluation jobs by) and run (``evaluate_part``),
equals the protocol's arithmetic at the default run config.

No episode is simulated: ``evaluate_method`` is replaced by a fake that records what it is asked for
and returns one stand-in cell per task and one stand-in record per episode.
"""

from __future__ import annotations

from collections import Counter
from types import SimpleNamespace

import numpy as np
import pytest

from fitrl.evaluation import suite
from fitrl.pipeline.config import load_run_config, training_runs

# 50 trials x 4 subtasks (E1-E4), 1 trace episode on T2 and T3 (Fig. 9), 50 x 8 groups (Table 6),
# 5 x 8 groups with traces (Fig. 10, the student), 30 trials x 11 fits (the sweep)
PROTOCOL = {"fbcc": 200 + 2 + 400, "fvfc-cp": 200 + 2 + 400 + 330, "fvfc-mtrl": 200,
            "fvfc-mtrl-pd": 200 + 2 + 400 + 40 + 330, "dr": 200 + 2 + 400 + 330,
            "mdrl": 2 * (2 * 50 + 1) + 400}  # T1 run on T1, T2 (+T2 trace), T4 run on T3, T4 (+T3 trace)
ROWS = {"fbcc": (4, 8, 0), "fvfc-cp": (4, 8, 11), "fvfc-mtrl": (4, 0, 0), "fvfc-mtrl-pd": (4, 8, 11),
        "dr": (4, 8, 11), "mdrl": (4, 8, 0)}


def test_planned_episodes_are_the_protocol_at_the_default_config():
    cfg = load_run_config("default")
    runs = list(training_runs(cfg))
    assert {m: suite.planned_episodes(cfg.evaluate, m, runs) for m in PROTOCOL} == PROTOCOL
    assert suite.planned_episodes(cfg.evaluate, "mdrl", ["mtrl"]) == 0  # no MDRL run: nothing to evaluate
    assert suite.planned_episodes(cfg.evaluate, "fvfc-mtrl-pd", ["dr"]) == 0  # no MTRL: no student


@pytest.fixture
def fake_root(tmp_path, monkeypatch):
    """A run root whose learned runs all have (empty) actor files, and a fake ``evaluate_method``."""
    for d in ("mtrl", "mtrl/student", "dr", "mdrl-T1", "mdrl-T4"):
        (tmp_path / d).mkdir(parents=True)
        (tmp_path / d / "actor.pt").write_bytes(b"")
        (tmp_path / d / "actor_meta.json").write_text("{}")
    monkeypatch.setattr(suite, "read_meta", lambda d: {})
    calls: list[tuple] = []

    def fake(method, tasks, trials, *, seed, variation, vision, run_dir=None, keep_traces=False, groups=None,
             config=None, cell=None):
        assert (cell is None) == (run_dir is not None), (method, cell)  # a constant method is given its cell
        calls.append((method, run_dir, tuple(t.name for t in tasks), trials, keep_traces))
        recs = [SimpleNamespace(task=t.name, trial=k, trace={"force": np.zeros((3, 6)), "depth": np.zeros(3)}
                                if keep_traces else None) for t in tasks for k in range(trials)]
        cells = [SimpleNamespace(task=t.name, row=lambda t=t, j=j: {"method": method, "task": t.name, "trials": trials,
                                                                    **({"group": groups[j]} if groups else {})})
                 for j, t in enumerate(tasks)]
        return cells, recs

    monkeypatch.setattr(suite, "evaluate_method", fake)
    return tmp_path, calls


def test_each_method_runs_its_planned_episodes_once(fake_root):
    root, calls = fake_root
    cfg = load_run_config("default").evaluate
    assert list(suite.available_runs(root)) == ["fbcc", "fvfc-cp", "fvfc-mtrl", "fvfc-mtrl-pd", "dr", "mdrl"]
    for method, episodes in PROTOCOL.items():
        calls.clear()
        part = suite.evaluate_part(root, cfg, method, echo=lambda m: None)
        assert sum(len(c[2]) * c[3] for c in calls) == episodes, method
        assert not [c for c, n in Counter(calls).items() if n > 1], method  # no call made twice
        assert tuple(len(part[s]) for s in suite.SECTIONS) == ROWS[method], method
    assert sum(PROTOCOL.values()) == 4240


def test_traces_come_from_the_trace_calls_only(fake_root):
    root, calls = fake_root
    part = suite.evaluate_part(root, load_run_config("default").evaluate, "fvfc-mtrl-pd", echo=lambda m: None)
    assert sorted(part["traces"]) == sorted([f"fig9/{t}/fvfc-mtrl-pd/{k}" for t in ("T2", "T3") for k in ("force", "depth")]
                                            + [f"fig10/G{i}/{k}" for i in range(1, 9) for k in ("force", "depth")])
    assert part["traces"]["fig10/G1/force"].shape == (5, 3, 6)
    assert [c[3] for c in calls if c[4]] == [1, 5]  # Fig. 9: 1 trial; Fig. 10: 5 per group
