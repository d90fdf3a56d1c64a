"""MDRL after [16] (fitrl.transforms.mdrl): SAC on FBCC's gains, the k_V = 0 variant, config and evaluation."""

from __future__ import annotations

import json

import pytest
import torch

from fitrl.cli import main as cli_main
from fitrl.cli.train import run_train
from fitrl.envs.tasks import FitRange, decompose_fit_range
from fitrl.envs.variation import VariationConfig
from fitrl.episodes import controller_from_meta, make_policy_env
from fitrl.evaluation import evaluate as evaluate_module
from fitrl.evaluation import suite
from fitrl.models.saved_actor import read_meta
from fitrl.pipeline.config import load_run_config
from fitrl.training.config import ConfigError, load_config, validate_config
from fitrl.training.factory import controller_settings, make_env, make_task_setup
from fitrl.transforms.agent_env import make_agent_env
from fitrl.transforms.controller import DEFAULT_K_HAT, FVFCController
from fitrl.transforms.fbcc import FBCC_HIGH, FBCC_LOW, FBCCController
from fitrl.transforms.mdrl import FBCCGainController, fbcc_gains_from_action, mdrl_controller_of, state_gains
from fitrl.transforms.methods import method_spec, tuned_gains

QUIET = {"echo": lambda *a, **k: None}
SUBTASKS = decompose_fit_range(FitRange())


def _env(overrides, n=3, seed=0):
    cfg = load_config("tiny", ["algo=mdrl", "task=T4", *overrides])
    validate_config(cfg)
    setup = make_task_setup(cfg)
    return cfg, setup, make_env(cfg, setup, num_envs=n, seed=seed)


def test_the_mdrl_action_maps_into_fbccs_gain_box():
    """a = 0: the tuned FBCC gains exactly; a = ±1: k̂ ± r·half-range clipped into FBCC_LOW/HIGH; the env
    applies them (the state's k_{t−1} slot is state_gains of what was applied)."""
    cfg, _, env = _env([])
    k_hat = tuned_gains("fbcc")
    r = float(cfg.controller.residual_fraction)
    ctrl = next(t for t in env.transform if isinstance(t, FBCCGainController))
    assert env.action_spec.shape[-1] == 9 and ctrl.mode == "fbcc_rl" and torch.equal(ctrl.k_hat, k_hat)
    a = torch.stack([torch.zeros(9), torch.ones(9), -torch.ones(9)])
    expected = torch.stack([k_hat, (k_hat + r * 0.5 * (FBCC_HIGH - FBCC_LOW)).clamp(FBCC_LOW, FBCC_HIGH),
                            (k_hat - r * 0.5 * (FBCC_HIGH - FBCC_LOW)).clamp(FBCC_LOW, FBCC_HIGH)])
    k = ctrl.gains(a)
    assert torch.equal(k[0], k_hat)
    torch.testing.assert_close(k, expected)
    assert bool(((k >= FBCC_LOW) & (k <= FBCC_HIGH)).all())
    clipped = (k[1] == FBCC_HIGH) | (k[2] == FBCC_LOW)
    assert bool(clipped.any()) and not bool(clipped.all())  # some ±1 clip, some do not
    td = env.reset()
    assert torch.equal(td["controller", "gains"], state_gains(k_hat).expand(3, 10))
    td["action"] = a
    out = env.step(td)
    torch.testing.assert_close(out["next", "controller", "gains"], state_gains(expected))
    # the bounds map: a = ±1 at the box's edges
    b = fbcc_gains_from_action(torch.stack([torch.ones(9), -torch.ones(9)]), k_hat, "bounds")
    torch.testing.assert_close(b, torch.stack([FBCC_HIGH, FBCC_LOW]))


def test_a_zero_action_is_the_constant_fbcc_baseline():
    """With a = 0 MDRL's controller is FBCC with its tuned gains: the same increments, the same episode."""
    _, _, env = _env([], n=2, seed=3)
    base = make_agent_env([SUBTASKS[3]], 2, controller=FVFCController(mode="fbcc", k_hat=tuned_gains("fbcc")),
                          vision="ground_truth", variation=VariationConfig.none(), task_encoding=False, seed=3,
                          config=env.base_env.config)
    ta, tb = env.reset(), base.reset()
    for _ in range(6):
        ta["action"], tb["action"] = torch.zeros(2, 9), torch.zeros(2, 1)
        ta, tb = env.step(ta), base.step(tb)
        for key in (("robot", "flange_disp"), ("force", "wrench_p"), "reward"):  # the same increments applied
            torch.testing.assert_close(ta["next", key], tb["next", key])
        assert float(ta["next", "robot", "flange_disp"].abs().max()) > 0
        ta, tb = ta["next"], tb["next"]


def test_the_kv0_variant_still_builds():
    cfg, setup, env = _env(["mdrl.controller=fvfc_kv0"])
    s = controller_settings(cfg, setup)
    assert s["mode"] == "mdrl" and s["mdrl_controller"] == "fvfc_kv0" and len(s["k_hat"]) == 10
    assert env.action_spec.shape[-1] == 6
    ctrl = next(t for t in env.transform if isinstance(t, FVFCController))
    assert ctrl.mode == "mdrl" and torch.equal(ctrl.k_hat[6:], torch.zeros(4))
    # an old run's meta (no mdrl_controller, mode mdrl) rebuilds the k_V = 0 FVFC as before
    old = {"mode": "mdrl", "k_hat": torch.cat([DEFAULT_K_HAT[:6], torch.zeros(4)]).tolist(),
           "action_map": "residual", "residual_fraction": 0.4}
    c = controller_from_meta({"controller": old})
    assert type(c) is FVFCController and c.mode == "mdrl" and c.action_dim == 6
    assert mdrl_controller_of(old) == "fvfc_kv0" and mdrl_controller_of(s) == "fvfc_kv0"
    with pytest.raises(ValueError, match=r"controller\.mode='fvfc' is no MDRL controller"):
        mdrl_controller_of({"mode": "fvfc"})
    new = controller_from_meta({"controller": controller_settings(*_env([])[:2])})
    assert type(new) is FBCCGainController and new.action_dim == 9
    assert type(FVFCController(mode="fbcc", k_hat=tuned_gains("fbcc"))) is FBCCController  # the constant baseline


@pytest.mark.parametrize("override,match", [
    (["mdrl.controller=fvfc"], r"^mdrl\.controller='fvfc': expected one of fbcc, fvfc_kv0"),
    (["controller.k_hat=[1.4e-6,1.4e-6,6e-6,-0.017,-0.017,0.031,0.06,0.06,0.018,0.018]"],
     r"controller\.k_hat sets FVFC gains, which algo=mdrl with mdrl\.controller=fbcc does not use"),
])
def test_a_bad_mdrl_config_is_a_one_line_error(override, match):
    with pytest.raises(ConfigError, match=match) as e:
        validate_config(load_config("tiny", ["algo=mdrl", *override]))
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match=r"mdrl\.controller='x': expected one of fbcc, fvfc_kv0"):
        method_spec("mdrl", mdrl_controller="x")
    with pytest.raises(ValueError, match="residual_fraction must be in"):
        FBCCGainController(tuned_gains("fbcc"), residual_fraction=0.0)


@pytest.fixture(scope="module")
def tiny_mdrl_run(tmp_path_factory):
    """A tiny ``fitrl train algo=mdrl task=T4`` (the default mdrl.controller), in a pipeline-like root."""
    run = tmp_path_factory.mktemp("pipeline") / "mdrl-T4"
    run_train(["algo=mdrl", "task=T4", "total_steps=64", "warmup_steps=32", "eval.interval=0",
               "checkpoint.interval=0"], config="tiny", run_dir=str(run), **QUIET)
    return run


def test_a_tiny_mdrl_run_records_fbcc_and_evaluates(tiny_mdrl_run, capsys):
    """The run's meta names FBCC's learned controller; ``fitrl evaluate --method mdrl --run`` evaluates it."""
    run = tiny_mdrl_run
    meta = read_meta(run)
    assert meta["method"] == "mdrl" and meta["action_dim"] == 9
    assert meta["controller"]["mdrl_controller"] == "fbcc" and meta["controller"]["mode"] == "fbcc_rl"
    assert mdrl_controller_of(meta["controller"]) == "fbcc"
    torch.testing.assert_close(torch.tensor(meta["controller"]["k_hat"]), tuned_gains("fbcc"))
    assert cli_main(["evaluate", "--method", "mdrl", "--run", str(run), "--tasks", "T4", "--trials", "1",
                     "--variation", "none", "--vision", "ground_truth", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert [(r["method"], r["task"]) for r in rows] == [("mdrl", "T4")]


def test_the_suite_evaluates_mdrl_with_the_runs_controller(tiny_mdrl_run, monkeypatch):
    """The pipeline's suite (``mdrl-T4`` on T3, T4) rebuilds the controller the run recorded."""
    built = []

    def spy(meta, *a, **k):  # the env the suite builds for the run's actor
        env = make_policy_env(meta, *a, **k)
        built.append(next(t for t in env.transform if isinstance(t, (FVFCController, FBCCController))))
        return env

    monkeypatch.setattr(evaluate_module, "make_policy_env", spy)
    cfg = load_run_config("quick", ["evaluate.trials=1", "evaluate.groups=false", "evaluate.sweep_points=0"]).evaluate
    part = suite.evaluate_part(tiny_mdrl_run.parent, cfg, "mdrl", echo=lambda *a: None)
    assert [(r["method"], r["task"]) for r in part["subtasks"]] == [("mdrl", "T3"), ("mdrl", "T4")]
    assert built and all(type(c) is FBCCGainController for c in built)
