"""`fitrl train` on configs/tiny.yaml: a few hundred steps, checkpoint round trip, bad inputs (< 60 s)."""

from __future__ import annotations

import itertools
import json
import math
import re
from pathlib import Path

import pytest
import torch

import fitrl
from fitrl.cli import main as cli_main
from fitrl.training.config import ConfigError, load_config, load_saved_config
from fitrl.episodes import actor_policy, make_policy_env
from fitrl.models.saved_actor import load_actor
from fitrl.cli.train import run_train
from fitrl.training.checkpoint import load_checkpoint

QUIET = {"echo": lambda *a, **k: None}


def _csv(run: Path, name: str) -> list[tuple[float, float]]:
    f = run / "logs" / run.name / "scalars" / f"{name}.csv"
    assert f.exists(), f"missing {f}"
    return [tuple(map(float, r.split(","))) for r in f.read_text().splitlines() if r]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("runs") / "tiny"
    summary = run_train([], config="tiny", run_dir=str(run), **QUIET)
    return run, summary


def test_tiny_run_logs_and_saves(tiny_run):
    run, s = tiny_run
    assert s["steps"] == 240 and s["updates"] > 40
    # buffers fill per task, every transition stored once
    assert all(c > 0 for c in s["buffer_counts"]) and sum(s["buffer_counts"]) == 240
    # losses finite, PCGrad stats and speed logged
    for name in ("loss/actor", "loss/critic", "loss/alpha", "loss/critic_T1", "alpha/T2",
                 "pcgrad/conflict_critic", "speed/env_steps_per_s", "buffer/T1", "eval/success_T1"):
        vals = [v for _, v in _csv(run, name)]
        assert vals and all(math.isfinite(v) for v in vals), name
    conflict = [v for _, v in _csv(run, "pcgrad/conflict_critic")]
    assert all(0.0 <= v <= 1.0 for v in conflict)
    # files of the run folder
    for f in ("config.yaml", "run.json", "checkpoints/last.pt", "checkpoints/best.pt", "actor.pt",
              "actor_best.pt", "actor_meta.json", "summary.json", "logs/eval.jsonl"):
        assert (run / f).exists(), f
    ck = load_checkpoint(run)
    assert ck["step"] == 240 and ck["buffer_counts"] == s["buffer_counts"]
    assert ck["fitrl_version"] == fitrl.__version__
    assert (run / ck["buffers_dir"] / "task_buffers.json").exists()
    assert len(list((run / "buffers").glob("step_*"))) == 1  # older saves pruned


def test_alpha_falls_from_alpha_init_at_lr_alpha_while_entropy_exceeds_target(tiny_run):
    """Eq. 21: ∂J_α/∂log α_j = H_j − H̄. The tiny run's policy entropy (≈ 6.4 nats) stays far above
    H̄ = −dim(a) = −10, so Adam moves every log α_j down by ≈ lr_alpha per update (measured: 0.0156
    after 52 updates at 3e-4, i.e. α 0.0100 → 0.00985)."""
    run, s = tiny_run
    cfg = load_saved_config(run / "config.yaml")
    a0, lr, n_upd = float(cfg.loss.alpha_init), float(cfg.loss.lr_alpha), s["updates"]
    assert cfg.loss.target_entropy == "auto"
    target = -float(json.loads((run / "actor_meta.json").read_text())["action_dim"])
    entropy = [v for _, v in _csv(run, "loss/entropy")]
    assert entropy and min(entropy) > target + 1.0  # the gradient sign is the same at every update …
    assert len(s["alpha"]) == 2
    for j, a in enumerate(s["alpha"]):  # … so every α_j falls, by one Adam step (≈ lr) per update
        fall = math.log(a0) - math.log(a)
        assert 0.8 * n_upd * lr < fall < 1.1 * n_upd * lr, (j, a, fall, n_upd * lr)
        logged = [v for _, v in _csv(run, f"alpha/T{j + 1}")]
        assert all(b < x for x, b in zip([a0, *logged], logged)), logged  # monotone from alpha_init


def _fresh_loss(run: Path, state: dict):
    """The run's MTSAC loss module (actor, twin critics, targets, α) with the weights of ``state``."""
    from fitrl.training.factory import make_loss, make_networks

    cfg = load_saved_config(run / "config.yaml")
    meta = json.loads((run / "actor_meta.json").read_text())
    actor, qs = make_networks(cfg, meta["obs_shape"], meta["action_dim"])
    loss = make_loss(cfg, actor, qs, meta["num_tasks"])
    loss.load_state_dict(state)
    return loss


def test_tiny_run_learns_critic_and_actor_on_a_fixed_batch(tiny_run, tmp_path):
    """Against the same run's initial weights (a run with the same seed stopped before any update),
    on one fixed batch of the run's own replay data: (1) the critic TD loss (Eq. 19) falls (measured in the
    calibrated cell 2.158 vs 2.219, −2.7 %, a TD loss 8× the first calibrated cell's, where it fell 0.249 vs
    0.273, −9 %, other seeds −6 … −42 %); (2) under the trained critic, the trained actor's
    deterministic action has a higher min-Q than the initial actor's on every state (measured
    400/400; +0.026 on average, Q values ≈ 0.03)."""
    import warnings

    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from fitrl.collectors import load_task_buffers, sample_all

    run, _ = tiny_run
    s0 = run_train(["total_steps=32", "eval.trials=0", "checkpoint.interval=0"], config="tiny",
                   run_dir=str(tmp_path / "init"), **QUIET)
    assert s0["updates"] == 0  # 32 < warmup_steps: the initial weights
    ck, ck0 = load_checkpoint(run), load_checkpoint(tmp_path / "init")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no target network updater": not needed here
        trained, initial = _fresh_loss(run, ck["loss"]), _fresh_loss(run, ck0["loss"])
        bufs = load_task_buffers(run / ck["buffers_dir"], scratch_dir=tmp_path / "rb", seed=0)
        batch = sample_all(bufs, 200).reshape(-1)  # 200 transitions of each task
        with torch.no_grad():
            def critic_loss(loss) -> float:  # averaged over the sampled next actions a'
                vals = []
                for sd in range(4):
                    torch.manual_seed(sd)
                    vals.append(float(loss(batch.clone())["loss_qvalue"]))
                return sum(vals) / len(vals)

            lq, lq0 = critic_loss(trained), critic_loss(initial)
            assert lq < 0.99 * lq0, (lq, lq0)

            obs = batch["observation"]

            def action(loss):
                with set_exploration_type(ExplorationType.DETERMINISTIC), \
                        loss.actor_network_params.to_module(loss.actor_network):
                    return loss.actor_network(TensorDict({"observation": obs}, [len(obs)]))["action"]

            def min_q(a):  # under the trained twin critics
                qs = []
                for p in trained.qvalue_network_params.unbind(0):
                    with p.to_module(trained.qvalue_network):
                        td = TensorDict({"observation": obs, "action": a}, [len(obs)])
                        qs.append(trained.qvalue_network(td)["state_action_value"].reshape(-1))
                return torch.stack(qs).min(0).values

            q_new, q_old = min_q(action(trained)), min_q(action(initial))
    better = (q_new > q_old).float().mean()
    assert better >= 0.9 and (q_new - q_old).mean() > 0, (better, (q_new - q_old).mean())


def test_saved_actor_loads_and_acts(tiny_run):
    run, s = tiny_run
    actor, meta = load_actor(run, "final")
    ck = load_checkpoint(run)
    sd = actor.state_dict()
    for k, v in ck["loss"].items():
        if k.startswith("actor_network_params."):
            assert torch.equal(sd[k.removeprefix("actor_network_params.")], v)
    assert meta["train_tasks"] == ["T1", "T2"] and meta["task_encoding"]
    env = make_policy_env(meta, num_envs=2, seed=0)
    td = actor_policy(actor, meta)(env.reset())
    assert td["action"].shape == (2, meta["action_dim"]) and td["action"].abs().max() <= 1
    td2 = actor_policy(actor, meta)(env.reset())  # deterministic given the same observation
    assert torch.equal(actor_policy(actor, meta)(td2.clone())["action"], td2["action"])
    # actor_best.pt holds the actor of the best evaluation (checkpoints/best.pt), at the step recorded
    best, meta = load_actor(run, "best")
    best_ck = load_checkpoint(run, "best")
    assert meta["weights"]["best"]["step"] == best_ck["step"] == s["best"]["step"]
    bsd = best.state_dict()
    saved = {k.removeprefix("actor_network_params."): v for k, v in best_ck["loss"].items()
             if k.startswith("actor_network_params.")}
    assert saved and saved.keys() == bsd.keys()
    assert all(torch.equal(bsd[k], v) for k, v in saved.items())


def test_resume_continues_after_a_kill(tiny_run, tmp_path):
    import shutil

    src, _ = tiny_run
    run = tmp_path / "tiny"
    shutil.copytree(src, run)
    before = load_checkpoint(run)
    # a kill mid-checkpoint leaves half-written files: they must be ignored
    (run / "checkpoints" / "last.pt.tmp").write_bytes(b"garbage")
    (run / "buffers" / ".tmp_step_0000000999").mkdir()
    s = run_train(["total_steps=400"], resume=str(run), **QUIET)
    assert s["steps"] == 400 and s["updates"] > before["updates"]
    assert sum(s["buffer_counts"]) == 400  # the 240 restored + 160 new, none lost
    assert not (run / "buffers" / ".tmp_step_0000000999").exists()
    after = load_checkpoint(run)
    assert after["resumes"] == 1 and after["step"] == 400
    steps = [json.loads(x)["step"] for x in (run / "logs" / "eval.jsonl").read_text().splitlines()]
    assert steps == sorted(set(steps)) and steps[-1] == 400


def test_sequential_collection_warms_up_every_task_then_balances(tmp_path, monkeypatch):
    """One robot: no update until warmup_steps *and* every task buffer holds data; every episode's task
    (warm-up and balanced selectors) is one whose buffer holds the fewest transitions, so the buffers
    end within one episode (≤ T_max = 150 transitions) of each other (measured: 181 vs 179)."""
    from fitrl.collectors import TaskSelector

    picks: list[tuple[list[int], int]] = []
    select = TaskSelector.select

    def spy(self, counts):
        task = select(self, counts)
        picks.append((list(counts), task))
        return task

    monkeypatch.setattr(TaskSelector, "select", spy)
    run = tmp_path / "seq"
    # warmup_steps=10 < the first episode (31 steps): warm-up must outlast it until T2 has data
    s = run_train(["collection.mode=sequential", "total_steps=360", "warmup_steps=10", "eval.trials=0",
                   "checkpoint.interval=0"], config="tiny", run_dir=str(run), **QUIET)
    counts = {t: dict(_csv(run, f"buffer/{t}")) for t in ("T1", "T2")}
    updates = dict(_csv(run, "train/updates"))
    warm = [st for st in updates if st < 10 or min(counts["T1"][st], counts["T2"][st]) == 0]
    assert any(st >= 10 for st in warm)  # this run does exercise "until every buffer has data"
    assert all(updates[st] == 0 for st in warm) and s["updates"] > 0
    # every pick saw the live buffer counts (growing, one episode at a time) and took a least-filled task
    assert len(picks) >= 4 and picks[0][0] == [0, 0]
    seen = [sum(c) for c, _ in picks]
    assert all(b > a for a, b in itertools.pairwise(seen)) and seen[-1] < 360
    assert all(c[task] == min(c) for c, task in picks), picks
    n1, n2 = s["buffer_counts"]
    assert n1 + n2 == 360 and abs(n1 - n2) <= 150
    assert not (run / "checkpoints" / "best.pt").exists()  # no evaluation ran


def test_eval_at_start_logs_the_untrained_actor(tmp_path):
    run = tmp_path / "at_start"
    run_train(["eval.at_start=true", "eval.interval=0", "checkpoint.interval=0", "total_steps=96"],
              config="tiny", run_dir=str(run), **QUIET)
    steps = [json.loads(x)["step"] for x in (run / "logs" / "eval.jsonl").read_text().splitlines()]
    assert steps == [0, 96]


def test_actor_average_is_evaluated_kept_and_resumed(tmp_path):
    run = tmp_path / "avg"
    common = ["actor_average.tau=0.05", "eval.online_too=true", "eval.interval=96", "checkpoint.interval=96"]
    run_train([*common, "total_steps=96"], config="tiny", run_dir=str(run), **QUIET)
    ck = load_checkpoint(run)
    assert ck["actor_average"]["updates"] == ck["updates"] > 0
    avg = {k[len("module."):]: v for k, v in ck["actor_average"]["averaged"].items() if k.startswith("module.")}
    kept = torch.load(run / "actor.pt", weights_only=True)  # the exported actor is the average …
    assert all(torch.equal(kept[k], v) for k, v in avg.items())
    online = [v for k, v in ck["loss"].items() if k.startswith("actor_network_params.")]
    assert len(online) == len(kept)  # … which lags the online actor
    assert any(not torch.equal(a, b) for a, b in zip(kept.values(), online))
    ev = [json.loads(x)["step"] for x in (run / "logs" / "eval_online.jsonl").read_text().splitlines()]
    assert ev == [96]
    assert [v for _, v in _csv(run, "eval_online/success_T1")]
    run_train(["total_steps=192"], resume=str(run), **QUIET)  # the average carries on
    ck2 = load_checkpoint(run)
    assert ck2["actor_average"]["updates"] == ck2["updates"] > ck["updates"]


@pytest.mark.parametrize("override, match", [
    ("algo=ppo", "algo='ppo'"),
    ("tasks=[T1,T9]", "unknown task"),
    ("selector.mode=greedy", "selector.mode"),
    ("network.batch_per_task=2000", "exceeds buffer.capacity_per_task"),
    ("nope=1", "unknown config key 'nope'"),
    ("loss.nope=1", "unknown config key 'loss.nope'"),
    ("actor_average.tau=1.5", "actor_average.tau=1.5"),
    ("network.critic_layer_norm=maybe", "network.critic_layer_norm='maybe'"),
    ("eval.online_too=3", "eval.online_too=3"),
    ("eval.select=best", "eval.select='best': expected one of mean, worst_task"),
    ("eval.select_untrained=sometimes", "eval.select_untrained='sometimes': expected true or false"),
    ("loss.adam_kernel=fast", "loss.adam_kernel='fast': expected one of auto, fused, per_parameter"),
])
def test_bad_config_is_a_clear_error(tmp_path, override, match):
    run = tmp_path / "bad"
    with pytest.raises(ConfigError, match=match):
        run_train([override], config="tiny", run_dir=str(run), **QUIET)
    assert not run.exists()


def test_bad_runs_and_resumes(tiny_run, tmp_path, monkeypatch):
    run, _ = tiny_run
    cfg_text = (run / "config.yaml").read_text()
    last = (run / "checkpoints" / "last.pt").read_bytes()
    with pytest.raises(ConfigError, match="already exists"):
        run_train([], config="tiny", run_dir=str(run), **QUIET)
    with pytest.raises(ConfigError, match="another config"):
        run_train(["loss.gamma=0.9"], resume=str(run), **QUIET)
    written_by = fitrl.__version__
    monkeypatch.setattr(fitrl, "__version__", "9.9.9")
    with pytest.raises(ConfigError, match=f"fitrl {re.escape(written_by)}, this is fitrl 9.9.9"):
        run_train([], resume=str(run), **QUIET)
    monkeypatch.undo()
    # nothing of the run was overwritten
    assert (run / "config.yaml").read_text() == cfg_text
    assert (run / "checkpoints" / "last.pt").read_bytes() == last
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "config.yaml").write_text((run / "config.yaml").read_text())
    with pytest.raises(ConfigError, match="no checkpoint"):
        run_train([], resume=str(empty), **QUIET)
    with pytest.raises(ConfigError, match="unknown config"):
        load_config("no-such-config")


def test_cli_reports_bad_input(tmp_path, capsys):
    assert cli_main(["train", "--config", "tiny", "--run-dir", str(tmp_path / "x"), "nope=1"]) == 2
    assert "unknown config key 'nope'" in capsys.readouterr().err


def test_buffers_with_an_empty_task_round_trip(tmp_path):
    """A checkpoint taken before every task has data (sequential warm-up) saves and reloads."""
    from tensordict import TensorDict

    from fitrl.collectors import buffer_counts, extend_by_task, load_task_buffers, make_task_buffers, save_task_buffers

    rbs = make_task_buffers(3, 10, 2, storage="memmap", scratch_dir=tmp_path / "live", seed=0)
    extend_by_task(rbs, TensorDict({"observation": torch.randn(4, 5, 3), "task_id": torch.tensor([0, 0, 2, 0])}, [4]))
    save_task_buffers(rbs, tmp_path / "saved")
    back = load_task_buffers(tmp_path / "saved", scratch_dir=tmp_path / "live2")
    assert buffer_counts(back) == [3, 0, 1]


def test_gain_profile_benchmark_reads_a_run(tiny_run, monkeypatch):
    """The benchmark's k_F,z column is Eq. 14's residual map of the actor's own actions, binned by the
    true depth: k_Fz = k̂_Fz + a_Fz · r · (hi − lo)/2 (r = residual_fraction, Table 2 bounds), so it lies
    in k̂_Fz ± r(hi − lo)/2 = [0, 1.2e-5] (measured ≈ 7.2e-6, a_Fz ≈ 0.2) and moves off k̂_Fz."""
    import sys

    import numpy as np

    from fitrl.transforms.controller import GAIN_HIGH, GAIN_LOW, GAIN_NAMES

    from benchmarks.studies import gain_profile

    kz = GAIN_NAMES.index("k_Fz")
    seen = []  # (live, depth_mm, a_Fz) per policy call, recorded from what the benchmark's policy sees
    make_policy = gain_profile.actor_policy

    def recording_policy(actor, meta):
        pol = make_policy(actor, meta)
        done = [None]

        def call(td):
            d = td.get("done", None)
            d = torch.zeros(td.batch_size, dtype=torch.bool) if d is None else d.reshape(-1)
            done[0] = d if done[0] is None else done[0] | d
            out = pol(td)
            seen.append((~done[0], td["privileged", "depth"].reshape(-1) * 1e3, out["action"][:, kz]))
            return out
        return call

    monkeypatch.setattr(gain_profile, "actor_policy", recording_policy)
    run, _ = tiny_run
    res = gain_profile.profile(str(run), "final", "T1", episodes=2, seed=0)
    assert sum(v["count"] for v in res["outcomes"].values()) == 2
    ctrl = json.loads((run / "actor_meta.json").read_text())["controller"]
    assert ctrl["action_map"] == "residual"
    k_hat, r = ctrl["k_hat"][kz], ctrl["residual_fraction"]
    lo, hi = float(GAIN_LOW[kz]), float(GAIN_HIGH[kz])
    half = r * 0.5 * (hi - lo)
    k_lo, k_hi = max(lo, k_hat - half), min(hi, k_hat + half)
    assert (k_lo, k_hi) == pytest.approx((0.0, 1.16657e-5), rel=1e-3)  # the range configs/default.yaml documents
    got: dict[tuple, list[float]] = {}
    for v in res["outcomes"].values():
        assert v["by_depth"]
        for b in v["by_depth"]:
            assert b["steps"] > 0 and k_lo <= b["k_Fz"] <= k_hi, b
            assert b["k_Fz"] != pytest.approx(k_hat, rel=1e-3)  # the actor's action, not k-hat
            assert b["equilibrium_force_n"] == pytest.approx(5e-5 / b["k_Fz"])  # F_z* = -dz_ref / k_Fz
            acc = got.setdefault(tuple(b["depth_mm"]), [0, 0.0])
            acc[0] += b["steps"]
            acc[1] += b["steps"] * b["k_Fz"]
    # recompute the per-depth-bin step counts and mean k_Fz from the recorded actions (all outcomes pooled)
    want: dict[tuple, list[float]] = {}
    for live, depth, a in seen:
        k = np.clip(k_hat + np.clip(a.numpy(), -1, 1) * half, lo, hi)
        for lo_mm, hi_mm in zip(gain_profile.DEPTH_BINS_MM[:-1], gain_profile.DEPTH_BINS_MM[1:]):
            m = live.numpy() & (depth.numpy() >= lo_mm) & (depth.numpy() < hi_mm)
            if m.any():
                acc = want.setdefault((lo_mm, hi_mm), [0, 0.0])
                acc[0] += int(m.sum())
                acc[1] += float(k[m].sum())
    assert got.keys() == want.keys()
    for key, (n, ksum) in want.items():
        assert got[key][0] == n and got[key][1] == pytest.approx(ksum, rel=1e-4), key


def test_worst_task_selection_ranks_the_weakest_task_first():
    """eval.select: worst_task picks an even evaluation over a higher mean with one weak task."""
    from fitrl.training.trainer import selection_key

    uneven = {"tasks": {"T1": {"success": 0.85}, "T2": {"success": 1.0}}, "mean_success": 0.925, "mean_reward": 9.0}
    even = {"tasks": {"T1": {"success": 0.9}, "T2": {"success": 0.9}}, "mean_success": 0.9, "mean_reward": 8.0}
    assert selection_key(uneven, "mean") > selection_key(even, "mean")
    assert selection_key(even, "worst_task") > selection_key(uneven, "worst_task")
    with pytest.raises(ValueError, match="eval.select='best'"):
        selection_key(even, "best")


def test_worst_task_selection_keeps_its_key_in_the_run(tmp_path):
    run = tmp_path / "sel"
    s = run_train(["eval.select=worst_task"], config="tiny", run_dir=str(run), **QUIET)
    evals = [json.loads(x) for x in (run / "logs" / "eval.jsonl").read_text().splitlines()]
    from fitrl.training.trainer import selection_key

    best = max(evals, key=lambda r: selection_key(r, "worst_task"))  # the first of equals is kept
    assert load_checkpoint(run, "best")["step"] == best["step"]
    assert s["best"]["step"] == best["step"]


def test_a_trained_actor_replaces_an_untrained_best():
    """eval.select_untrained=false: the warm-up's untrained actor is best only until a trained one is evaluated."""
    from fitrl.training.trainer import beats_best

    empty = {"score": None, "reward": None, "step": None}
    untrained = {"score": 0.96, "reward": 9.0, "key": [0.96, 9.0], "trained": False}
    trained = {"score": 0.90, "reward": 8.0, "key": [0.90, 8.0], "trained": True}
    assert beats_best((0.5, 1.0), False, empty)
    assert beats_best((0.90, 8.0), True, untrained)  # lower score, but trained
    assert not beats_best((0.90, 8.0), True, untrained, select_untrained=True)  # the rule before
    assert not beats_best((0.99, 9.9), False, trained)  # an untrained actor never displaces a trained one
    assert beats_best((0.97, 1.0), False, untrained)  # among untrained ones (eval.at_start), the key decides
    assert not beats_best((0.90, 8.0), True, trained)  # a tie keeps the earlier
    old_run = {"score": 0.9, "reward": 8.0}  # a best kept before these keys: trained, key (score, reward)
    assert beats_best((0.95, 0.0), True, old_run) and not beats_best((0.99, 0.0), False, old_run)


def test_the_untrained_start_is_not_kept_as_best(tmp_path):
    """With eval.at_start the untrained actor is evaluated first; the best is a trained one."""
    run = tmp_path / "start"
    s = run_train(["eval.at_start=true"], config="tiny", run_dir=str(run), **QUIET)
    evals = [json.loads(x) for x in (run / "logs" / "eval.jsonl").read_text().splitlines()]
    assert evals[0]["step"] == 0 and evals[0]["updates"] == 0
    assert s["best"]["step"] > 0 and s["best"]["trained"] is True
    trained = [e for e in evals if e["updates"] > 0]
    best = max(trained, key=lambda r: (r["mean_success"], r["mean_reward"]))  # the first of equals
    assert s["best"]["step"] == best["step"] == load_checkpoint(run, "best")["step"]


def test_gain_profile_runs_batch_groups_only_for_task_agnostic_actors(tiny_run):
    """A multi-task actor needs a task id, which a batch group of Table 6 does not have: refused, naming
    the tasks it can run."""
    from benchmarks.studies import gain_profile

    run, _ = tiny_run
    with pytest.raises(SystemExit, match=r"--task 'G7': expected one of \['T1', 'T2'"):
        gain_profile.profile(str(run), "final", "G7", episodes=2, seed=0)
