"""One process per run folder (:mod:`fitrl.common.lock`): a second writer exits 2 with one line naming
the folder and the holder's PID, and a holder killed with SIGKILL leaves nothing that blocks the next.

The holder is a small helper process that takes the lock and sleeps (no real training runs twice);
the commands run in-process through ``fitrl.cli.main``.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from fitrl.cli import main
from fitrl.common.lock import LOCK_NAME, SHARED_ENV, RunFolderLocked, check_free, hold, holder_pid, share_with_children
from fitrl.pipeline.config import load_run_config
from fitrl.pipeline.run import run_pipeline
from fitrl.pipeline.stages import STAGES

HOLD = ("import sys, time\nfrom fitrl.common.lock import hold\nwith hold(sys.argv[1]):\n"
        "    print('held', flush=True)\n    time.sleep(600)\n")
TRY = ("import sys\nfrom fitrl.common.lock import RunFolderLocked, hold\ntry:\n    with hold(sys.argv[1]):\n"
       "        print('got it')\nexcept RunFolderLocked as e:\n    print(e)\n")


def _holder(folder: Path, env: dict | None = None) -> subprocess.Popen:
    """A process that holds ``folder``'s lock until it is killed (started once it holds it)."""
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True, env=env)
    assert p.stdout.readline().strip() == "held"
    return p


@pytest.fixture
def holder():
    procs: list[subprocess.Popen] = []

    def start(folder: Path, env: dict | None = None) -> subprocess.Popen:
        procs.append(_holder(folder, env))
        return procs[-1]

    yield start
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait()


def _snapshot(folder: Path) -> dict:
    return {str(p): (p.is_dir(), p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(folder.rglob("*"))}


def _run_folder(tmp_path: Path) -> Path:
    """A folder as ``fitrl train`` leaves it before its first checkpoint (enough for every command's checks)."""
    d = tmp_path / "run"
    d.mkdir()
    (d / "config.yaml").write_text("total_steps: 32\n")
    return d


def _quick_root(tmp_path: Path) -> tuple[Path, list[str]]:
    """A ``fitrl run`` root whose every stage is recorded done (a restart of it runs nothing)."""
    over = [f"runs_dir={tmp_path}", "name=r", "jobs=1"]
    root = tmp_path / "r"
    root.mkdir()
    (root / "run_config.yaml").write_text(OmegaConf.to_yaml(load_run_config("quick", over)))
    (root / "stages.json").write_text(json.dumps({s: {"done": True, "seconds": 1.0, "peak_rss_mib": 1.0, "info": {}}
                                                  for s in STAGES}))
    return root, over


COMMANDS = {  # command -> argv for a run folder d (the `run` case gets a fitrl run root)
    "train": lambda d: ["train", "--config", "tiny", "--run-dir", str(d)],
    "train --resume": lambda d: ["train", "--resume", str(d)],
    "train --restart": lambda d: ["train", "--restart", str(d), "--config", "tiny"],
    "distill": lambda d: ["distill", str(d)],
    "report": lambda d: ["report", str(d)],
    "run-job": lambda d: ["run-job", str(d), "physics"],
}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_second_writer_exits_2_naming_the_folder_and_the_holder(command, tmp_path, holder, capsys):
    d = _run_folder(tmp_path) if command != "train" else tmp_path / "new"
    if command == "run-job":
        d, _ = _quick_root(tmp_path)
    d.mkdir(exist_ok=True)
    p = holder(d)
    before = _snapshot(tmp_path)
    capsys.readouterr()
    assert main(COMMANDS[command](d)) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and out == "", err
    argv0 = COMMANDS[command](d)[0]
    assert re.fullmatch(rf"fitrl {argv0}: error: run folder {re.escape(str(d))} is held by PID {p.pid}: .*", lines[0])
    assert _snapshot(tmp_path) == before  # nothing written, not even a lock file
    assert p.poll() is None  # the holder is untouched


def test_a_second_fitrl_run_on_a_held_root_exits_2(tmp_path, holder, capsys):
    root, over = _quick_root(tmp_path)
    p = holder(root)
    before = _snapshot(tmp_path)
    capsys.readouterr()
    assert main(["run", "--config", "quick", *over]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"fitrl run: error: run folder {root} is held by PID {p.pid}: wait for it to end, or stop it first"]
    assert _snapshot(tmp_path) == before


def test_kill_9_of_the_holder_leaves_no_lock_that_blocks(tmp_path, holder, capsys):
    d = tmp_path / "new"
    d.mkdir()
    p = holder(d)
    assert holder_pid(d) == p.pid
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    assert (d / LOCK_NAME).exists()  # the file stays behind, its flock is gone with the process
    assert holder_pid(d) is None
    check_free(d)
    assert main(["train", "--config", "tiny", "--run-dir", str(d), "total_steps=32", "eval.trials=0",
                 "checkpoint.interval=0"]) == 0
    assert json.loads(capsys.readouterr().out)["steps"] == 32 and (d / "actor.pt").exists()
    assert not (d / LOCK_NAME).exists()  # released and removed at the end


@pytest.mark.parametrize("command, next_error", [
    ("train --resume", r"holds no checkpoint"),
    ("train --restart", None),
    ("distill", r"actor_meta\.json not found"),
    ("report", r"eval/results\.json not found"),
])
def test_after_kill_9_every_command_gets_past_the_lock(command, next_error, tmp_path, holder, capsys):
    d = _run_folder(tmp_path)
    p = holder(d)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    argv = COMMANDS[command](d)
    if next_error is None:  # a restart: a real (tiny) run in the folder, the old one moved aside
        assert main(argv + ["total_steps=32", "eval.trials=0", "checkpoint.interval=0"]) == 0
        assert (d / "actor.pt").exists() and not (d / LOCK_NAME).exists()
        stale = [x for x in tmp_path.iterdir() if x.name.startswith("run.stale-")]
        assert len(stale) == 1 and not (stale[0] / LOCK_NAME).exists()
        return
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "is held by" not in err and re.search(next_error, err), err


def test_after_kill_9_fitrl_run_goes_ahead(tmp_path, holder):
    root, over = _quick_root(tmp_path)
    p = holder(root)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    res = run_pipeline("quick", over, echo=lambda m: None)
    assert list(res["stages"]) == list(STAGES) and not (root / LOCK_NAME).exists()


def test_the_lock_is_reentrant_in_one_process_and_shared_only_with_its_own_children(tmp_path):
    d = tmp_path / "root"
    d.mkdir()

    def attempt(env: dict) -> str:
        return subprocess.run([sys.executable, "-c", TRY, str(d)], capture_output=True, text=True, env=env,
                              check=True).stdout.strip()

    plain = {k: v for k, v in os.environ.items() if k != SHARED_ENV}
    with hold(d):
        with hold(d):  # fitrl run holds its root, and its report stage writes there in the same process
            assert holder_pid(d) == os.getpid()
        assert holder_pid(d) == os.getpid()  # the inner exit released nothing
        assert attempt(share_with_children([d], plain)) == "got it"  # a job process of this one
        assert attempt(plain) == f"run folder {d} is held by PID {os.getpid()}: wait for it to end, or stop it first"
        other = share_with_children([tmp_path / "elsewhere"], plain)
        assert "is held by" in attempt(other)  # sharing names the folder
        # a grandchild is not the holder's child: the shared environment does not let it in
        nested = f"import subprocess, sys\nprint(subprocess.run([sys.executable, '-c', {TRY!r}, {str(d)!r}], " \
                 "capture_output=True, text=True).stdout.strip())"
        out = subprocess.run([sys.executable, "-c", nested], capture_output=True, text=True,
                             env=share_with_children([d], plain), check=True).stdout.strip()
        assert "is held by" in out
    assert holder_pid(d) is None and not (d / LOCK_NAME).exists()
    with pytest.raises(FileNotFoundError):
        with hold(tmp_path / "nope"):
            pass


def test_locked_error_is_an_oserror_with_one_line():
    e = RunFolderLocked(Path("runs/x"), 123)
    assert isinstance(e, OSError) and str(e) == "run folder runs/x is held by PID 123: wait for it to end, or stop it first"
