"""Provenance block of a result JSON (fitrl.common.provenance): keys, commit of this checkout, atomic write."""

from __future__ import annotations

import datetime as dt
import json
import os
import re
import shutil
import subprocess
import sys

import pytest

from fitrl.common.provenance import REPO_ROOT, git_commit, provenance, write_result

KEYS = {"command", "commit", "date", "cores", "python", "torch", "torchrl", "mujoco"}
SHA = re.compile(r"^[0-9a-f]{40}(-dirty)?$")


def _in_git_checkout() -> bool:
    if shutil.which("git") is None:
        return False
    r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True)
    return r.returncode == 0


def test_keys_and_values():
    p = provenance(["scripts/x.py", "--sizes", "1,8", "--note", "two words"])
    assert set(p) == KEYS
    assert p["command"] == "python scripts/x.py --sizes 1,8 --note 'two words'"
    date = dt.datetime.fromisoformat(p["date"])
    assert date.utcoffset() == dt.timedelta(0)
    assert p["cores"]["total"] == os.cpu_count()
    assert 1 <= p["cores"]["usable"] <= p["cores"]["total"]
    assert p["python"] == ".".join(map(str, sys.version_info[:3]))
    assert p["torch"] and p["mujoco"]  # installed in the project's environment
    json.dumps(p)  # plain JSON types only


def test_defaults_to_sys_argv_and_a_script_in_a_package_is_written_as_a_module(monkeypatch):
    """``python -m benchmarks.perf.run_all`` puts the module's absolute file path in ``sys.argv[0]``."""
    monkeypatch.setattr(sys, "argv", [str(REPO_ROOT / "benchmarks" / "perf" / "run_all.py"), "--result", "-"])
    assert provenance()["command"] == "python -m benchmarks.perf.run_all --result -"
    monkeypatch.setattr(sys, "argv", [str(REPO_ROOT / "fitrl" / "__main__.py"), "run"])
    assert provenance()["command"] == "python -m fitrl run"


def test_absolute_paths_are_written_relative_to_the_checkout(tmp_path):
    """Neither the command nor the result carries an absolute path of the machine that wrote it."""
    outside = tmp_path / "runs_bench" / "seed0"
    res = {"run": str(REPO_ROOT / "runs" / "seeds" / "seed0"), "runs": {str(outside): [str(outside / "a.json")]},
           "note": "3 m/s, N/A, https://example.org/x"}
    path = write_result(tmp_path / "r.json", res, argv=[str(REPO_ROOT / "benchmarks" / "perf" / "env.py"),
                                                        "--runs-dir", str(outside), f"runs_dir={outside}"])
    rel = os.path.relpath(outside, REPO_ROOT)
    on_disk = json.loads(path.read_text())
    assert on_disk["run"] == "runs/seeds/seed0" and on_disk["runs"] == {rel: [f"{rel}/a.json"]}
    assert on_disk["note"] == "3 m/s, N/A, https://example.org/x"  # no path: unchanged
    assert on_disk["provenance"]["command"] == f"python -m benchmarks.perf.env --runs-dir {rel} runs_dir={rel}"
    assert on_disk == res and not re.search(r"(?<![\w.])" + re.escape(str(tmp_path)), path.read_text())


@pytest.mark.skipif(not _in_git_checkout(), reason="not a git checkout")
def test_commit_is_this_checkouts_head():
    commit = provenance([])["commit"]
    assert SHA.match(commit), commit
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True).stdout
    assert commit.split("-")[0] == head.strip()


def test_no_commit_outside_a_checkout(tmp_path):
    assert git_commit(tmp_path) is None


def test_write_result_adds_provenance_and_writes_strict_json(tmp_path):
    path = tmp_path / "results" / "x.json"
    res = {"rate": 1.5, "bad": float("nan")}
    assert write_result(path, res, argv=["scripts/x.py"]) == path
    assert res["provenance"]["command"] == "python scripts/x.py"  # added in place
    on_disk = json.loads(path.read_text())
    assert on_disk["rate"] == 1.5 and on_disk["bad"] is None
    assert set(on_disk["provenance"]) == KEYS
    assert not list(path.parent.glob("*.tmp"))


def test_write_and_print_prints_what_it_writes(tmp_path, capsys):
    from fitrl.common.provenance import write_and_print

    path = tmp_path / "y.json"
    assert write_and_print(path, {"a": float("inf")}, argv=["x.py"]) == path
    printed = json.loads(capsys.readouterr().out)  # strict JSON: inf became null
    assert printed == json.loads(path.read_text()) and printed["a"] is None
    assert write_and_print("-", {"b": 1}, argv=["x.py"]) is None  # '-': stdout only
    assert json.loads(capsys.readouterr().out)["provenance"]["command"] == "python x.py"


def test_docstring_example():
    import doctest

    import fitrl.common.provenance as mod

    assert doctest.testmod(mod).failed == 0


def test_an_untracked_result_file_leaves_the_commit_clean_other_changes_do_not(tmp_path):
    def git(*a):
        subprocess.run(["git", *a], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    git("-c", "user.email=a@b", "-c", "user.name=a", "commit", "-q", "--allow-empty", "-m", "x")
    assert not git_commit(tmp_path).endswith("-dirty")
    (tmp_path / "benchmarks" / "results").mkdir(parents=True)
    (tmp_path / "benchmarks" / "results" / "seeds_default.json").write_text("{}")
    assert not git_commit(tmp_path).endswith("-dirty")  # another benchmark's fresh output
    (tmp_path / "benchmarks" / "new_script.py").write_text("print(1)")
    assert git_commit(tmp_path).endswith("-dirty")  # untracked code is a change
