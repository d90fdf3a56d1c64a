"""What a job process of ``fitrl run`` pays for: only its own command module, and the MuJoCo threads it is given."""

from __future__ import annotations

import subprocess
import sys

import pytest

from fitrl.envs import batch_sim


def test_a_named_command_imports_only_its_module():
    code = ("import sys; from fitrl.cli import build_parser, COMMANDS;"
            "a = build_parser(['report', 'runs/x']).parse_args(['report', 'runs/x']);"
            "print(sorted(m for m in COMMANDS.values() if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['fitrl.cli.report']"


def test_no_command_or_a_typo_builds_every_parser(capsys):
    from fitrl.cli import COMMANDS, build_parser

    choices = build_parser()._subparsers._group_actions[0].choices
    assert set(choices) == set(COMMANDS)
    assert choices["train"].format_help().count("--config") >= 1  # the real parser, not a placeholder
    with pytest.raises(SystemExit):
        build_parser(["trian"]).parse_args(["trian"])
    assert "invalid choice: 'trian'" in capsys.readouterr().err


def test_sim_threads_come_from_the_environment(monkeypatch):
    monkeypatch.setenv(batch_sim.SIM_THREADS_ENV, "1")
    assert batch_sim.default_threads() == 1
    monkeypatch.delenv(batch_sim.SIM_THREADS_ENV)
    assert 1 <= batch_sim.default_threads() <= 2
    for bad in ("0", "two"):
        monkeypatch.setenv(batch_sim.SIM_THREADS_ENV, bad)
        with pytest.raises(ValueError, match=f"FITRL_SIM_THREADS='{bad}': expected an integer >= 1"):
            batch_sim.default_threads()


def test_run_job_sets_the_threads_for_its_process(monkeypatch):
    from fitrl.cli.run_job import limit_sim_threads

    monkeypatch.setenv(batch_sim.SIM_THREADS_ENV, "2")  # so that the test's end restores this process's value
    limit_sim_threads(1)
    assert batch_sim.default_threads() == 1
    with pytest.raises(ValueError, match="--sim-threads=0"):
        limit_sim_threads(0)
