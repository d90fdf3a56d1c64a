"""``controller.law``: MTRL (and STRL, DR) learning the residual on FBCC's gains instead of the FVFC's.

Beyond the paper (issue 32's robust recipe): the same SAC, the same state and reward, the action a
residual on FBCC's nine gains around its tuned set (:class:`~fitrl.transforms.mdrl.FBCCGainController`,
MDRL's controller). The teacher records the law in ``actor_meta.json``, so the student, the evaluation and
the pipeline rebuild it; ``fvfc`` (the default) leaves every run as before.
"""

from __future__ import annotations

import pytest
import torch

from fitrl.envs.variation import VariationConfig
from fitrl.episodes import controller_from_meta, policy_tasks
from fitrl.evaluation.evaluate import evaluate_method
from fitrl.models.saved_actor import read_meta
from fitrl.training.config import ConfigError, load_config, validate_config
from fitrl.training.factory import controller_settings, make_env, make_task_setup
from fitrl.transforms.mdrl import FBCCGainController
from fitrl.transforms.methods import method_spec, tuned_gains

QUIET = {"echo": lambda *a, **k: None}
TINY_STUDENT = {"extractor": "lstm", "lstm_hidden": 8, "lstm_layers": 1, "mlp_hidden": [16]}


def test_the_default_law_is_the_fvfc_and_records_nothing_new():
    cfg = load_config("tiny", [])
    validate_config(cfg)
    assert cfg.controller.law == "fvfc"
    s = controller_settings(cfg, make_task_setup(cfg))
    assert s["mode"] == "fvfc" and "law" not in s and len(s["k_hat"]) == 10


@pytest.mark.parametrize("algo,method,encoded", [("mtsac", "fvfc-mtrl", True), ("dr", "dr", False),
                                                 ("sac", "fvfc-strl", False)])
def test_the_fbcc_law_drives_fbccs_gains_for_every_learned_fvfc_method(algo, method, encoded):
    """The env's controller is FBCC's with per-step gains around the tuned set; a = 0 is that set."""
    cfg = load_config("tiny", [f"algo={algo}", "controller.law=fbcc"])
    validate_config(cfg)
    setup = make_task_setup(cfg)
    s = controller_settings(cfg, setup)
    assert s["mode"] == "fbcc_rl" and s["law"] == "fbcc"
    torch.testing.assert_close(torch.tensor(s["k_hat"]), tuned_gains("fbcc"))
    env = make_env(cfg, setup, num_envs=2, seed=0)
    ctrl = next(t for t in env.transform if isinstance(t, FBCCGainController))
    assert env.action_spec.shape[-1] == 9
    assert torch.equal(ctrl.gains(torch.zeros(1, 9))[0], tuned_gains("fbcc"))
    spec = method_spec(method, law="fbcc")
    assert (spec.controller_mode, spec.task_encoding, spec.learned) == ("fbcc_rl", encoded, True)
    assert type(controller_from_meta({"controller": s})) is FBCCGainController


def test_the_law_leaves_the_constant_baselines_and_mdrl_alone():
    assert method_spec("fvfc-cp", law="fbcc").controller_mode == "constant"
    assert method_spec("fbcc", law="fbcc").controller_mode == "fbcc"
    assert method_spec("mdrl", law="fbcc", mdrl_controller="fvfc_kv0").controller_mode == "mdrl"


@pytest.mark.parametrize("override,match", [
    (["controller.law=pd"], r"controller\.law"),
    (["controller.law=fbcc", "algo=mdrl"], r"controller\.law='fbcc' applies to mtsac, sac and dr; algo=mdrl"),
    (["controller.law=fbcc", "controller.k_hat=[1.4e-6,1.4e-6,6e-6,-0.017,-0.017,0.031,0.06,0.06,0.018,0.018]"],
     r"controller\.k_hat sets FVFC gains, which controller\.law='fbcc' does not use"),
])
def test_a_bad_law_is_a_one_line_error(override, match):
    with pytest.raises(ConfigError, match=match) as e:
        validate_config(load_config("tiny", override))
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match=r"^law='pd': expected one of fvfc, fbcc$"):
        method_spec("fvfc-mtrl", law="pd")


@pytest.fixture(scope="module")
def fbcc_law_teacher(tmp_path_factory):
    """A tiny ``fitrl train controller.law=fbcc`` (MTSAC on T1, T2) and a buffer-only student of it."""
    from fitrl.distillation.run import distill
    from fitrl.training.run import run_train

    with pytest.MonkeyPatch.context() as m:
        m.setenv("WANDB_MODE", "disabled")
        run = tmp_path_factory.mktemp("law") / "mtrl"
        run_train(["controller.law=fbcc", "total_steps=48", "warmup_steps=32", "eval.interval=0",
                   "checkpoint.interval=0"], config="tiny", run_dir=str(run), **QUIET)
        distill(run, out="student", epochs=1, batch_size=32, patience=1, network=dict(TINY_STUDENT))
    return run


@pytest.mark.parametrize("method", ["fvfc-mtrl", "fvfc-mtrl-pd"])
def test_teacher_and_student_on_the_fbcc_law_record_and_evaluate_it(fbcc_law_teacher, method):
    run = fbcc_law_teacher
    folder = run if method == "fvfc-mtrl" else run / "student"
    meta = read_meta(folder)
    assert meta["action_dim"] == 9
    assert (meta["controller"]["mode"], meta["controller"]["law"]) == ("fbcc_rl", "fbcc")
    tasks = policy_tasks(read_meta(run), "train")[:1 if method == "fvfc-mtrl-pd" else None]
    rows, _ = evaluate_method(method, tasks, 1, 0, VariationConfig.none(), vision="ground_truth",
                              run_dir=str(folder))
    assert [r.task for r in rows] == [t.name for t in tasks]
    assert all(0.0 <= r.success_rate <= 1.0 for r in rows)
