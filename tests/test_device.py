"""The ``device`` key (the learner's device; the env and collection stay on the CPU), tested on the CPU.

Without a GPU the copying path is exercised with :class:`~fitrl.training.device.CpuMirror` forced to copy
(``always=True``): the collector and the evaluations then run CPU copies synced from the learner after each
round of updates, as on ``cuda``; a run must give exactly the numbers of the run without copies.
"""

from __future__ import annotations

import functools
import re
import warnings
from collections import OrderedDict

import pytest
import torch

import fitrl.training.build as build_mod
from fitrl.cli import main
from fitrl.training.build import build_trainer
from fitrl.training.checkpoint import check_compatible, load_checkpoint, to_cpu
from fitrl.training.config import (
    ConfigError,
    config_hash,
    learner_device,
    load_config,
    to_container,
    validate_config,
)
from fitrl.training.device import CpuMirror
from fitrl.training.factory import make_loss, make_networks, make_updater
from fitrl.training.run import run_train

QUIET = {"echo": lambda *a, **k: None}
SHORT = ["total_steps=96", "eval.interval=96", "checkpoint.interval=96", "actor_average.tau=0.05",
         "eval.online_too=true"]


def test_device_values_and_auto(monkeypatch):
    assert load_config("tiny").device == "auto"  # configs/default.yaml
    for value in ("cpu", "auto"):
        validate_config(load_config("tiny", [f"device={value}"]))
    with pytest.raises(ConfigError, match=re.escape("device='gpu': expected one of cpu, cuda, auto")):
        load_config("tiny", ["device=gpu"])
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert learner_device("auto") == learner_device("cpu") == torch.device("cpu")
    with pytest.raises(ConfigError, match=r"device='cuda': .*; use device=cpu or device=auto"):
        validate_config(load_config("tiny", ["device=cuda"]))
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)  # resolution only: nothing is allocated
    assert learner_device("auto") == learner_device("cuda") == torch.device("cuda")
    assert learner_device("cpu") == torch.device("cpu")


def test_cuda_without_cuda_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    run = tmp_path / "r"
    capsys.readouterr()
    assert main(["train", "--config", "tiny", "--run-dir", str(run), "device=cuda"]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1 and lines[0].startswith("fitrl train: error: device='cuda'"), err
    assert list(tmp_path.iterdir()) == []


def test_device_is_run_control():
    """A run may resume on another device: ``device`` is not part of the config hash."""
    cpu, auto = (to_container(load_config("tiny", [f"device={d}"])) for d in ("cpu", "auto"))
    assert config_hash(cpu) == config_hash(auto)
    check_compatible({"fitrl_version": __import__("fitrl").__version__, "config_hash": config_hash(cpu)}, auto)


def test_learner_on_its_device_collection_and_evaluation_on_cpu_copies(tmp_path, monkeypatch):
    monkeypatch.setattr(build_mod, "CpuMirror", functools.partial(CpuMirror, always=True))
    cfg = load_config("tiny", ["device=cpu", "actor_average.tau=0.05", "eval.online_too=true"])
    (tmp_path / "b").mkdir()
    t = build_trainer(cfg, tmp_path / "b")
    try:
        assert t.device == torch.device("cpu")
        assert all(p.device == t.device for p in t.loss.parameters())
        assert all(p.device == t.device for p in t.actor.parameters())
        learner = {id(p) for p in t.loss.parameters()} | {id(p) for p in t.actor.parameters()}
        for cpu in (t.policy.actor, t.eval_actor, t.online_evaluator.actor):
            assert all(p.device.type == "cpu" and id(p) not in learner for p in cpu.parameters())
        assert t.eval_actor is not t.policy.actor  # the average's copy, not the online actor's
        with torch.no_grad():
            for p in t.actor.parameters():
                p.add_(1.0)
        assert not all(torch.equal(a, b) for a, b in zip(t.policy.actor.parameters(), t.actor.parameters()))
        t.mirror.sync()
        assert all(torch.equal(a, b) for a, b in zip(t.policy.actor.parameters(), t.actor.parameters()))
    finally:
        t.logger.close()


def test_without_copies_the_collector_runs_the_learner(tmp_path):
    (tmp_path / "b").mkdir()
    t = build_trainer(load_config("tiny", ["device=cpu"]), tmp_path / "b")
    try:
        assert t.policy.actor is t.actor and t.eval_actor is t.actor and not t.mirror.copies
    finally:
        t.logger.close()


def test_copied_cpu_actors_give_the_same_run(tmp_path, monkeypatch):
    """device=cpu through synced CPU copies (the cuda path's plumbing) == device=auto on this CPU machine."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    plain = run_train([*SHORT, "device=auto"], config="tiny", run_dir=str(tmp_path / "plain"), **QUIET)
    with monkeypatch.context() as m:
        m.setattr(build_mod, "CpuMirror", functools.partial(CpuMirror, always=True))
        copied = run_train([*SHORT, "device=cpu"], config="tiny", run_dir=str(tmp_path / "copied"), **QUIET)
    assert plain["updates"] == copied["updates"] > 0
    assert plain["episodes"] == copied["episodes"] and plain["alpha"] == copied["alpha"]
    assert plain["final_eval"] == copied["final_eval"]
    for f in ("actor.pt", "actor_best.pt"):
        a = torch.load(tmp_path / "plain" / f, weights_only=True)
        b = torch.load(tmp_path / "copied" / f, weights_only=True)
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), f
    la, lb = load_checkpoint(tmp_path / "plain")["loss"], load_checkpoint(tmp_path / "copied")["loss"]
    assert all(torch.equal(la[k], lb[k]) for k in la)
    # the copied run resumes (device is run control) and carries on from its checkpoint
    again = run_train(["total_steps=144"], resume=str(tmp_path / "copied"), **QUIET)
    assert again["steps"] == 144 and again["updates"] > copied["updates"]


def test_checkpoint_state_is_moved_to_cpu_and_loads_back():
    cfg = load_config("tiny")
    actor, qs = make_networks(cfg, (5, 40), 10)
    loss = make_loss(cfg, actor, qs, 2)
    sd = loss.state_dict()
    back = to_cpu({"loss": sd, "list": [torch.ones(2)], "n": 3})
    assert isinstance(back["loss"], OrderedDict) and back["loss"]._metadata == sd._metadata
    assert back["n"] == 3 and all(v.device.type == "cpu" for v in back["loss"].values())
    loss.load_state_dict(back["loss"])


def test_updater_rng_from_another_device_type_warns_and_restarts():
    """A CUDA generator's state (16 bytes) does not fit a CPU generator: resumed with a warning, never silently."""
    cfg = load_config("tiny")
    actor, qs = make_networks(cfg, (5, 40), 10)
    upd = make_updater(cfg, make_loss(cfg, actor, qs, 2), seed=4)
    state = upd.state_dict()
    state["pcgrad_rng"] = torch.zeros(16, dtype=torch.uint8)
    state["updates"] = 7
    with pytest.warns(RuntimeWarning, match=r"PCGrad task-order RNG is from another device type.*\(7\)"):
        upd.load_state_dict(state)
    assert upd.updates == 7 and upd.generator.initial_seed() == 4 + 7
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        upd.load_state_dict(upd.state_dict())  # its own state: no warning
