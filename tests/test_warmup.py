"""Two-phase warm-up behaviour (fitrl.collectors.warmup): draws, re-draws per episode, the collector
path, config errors, and the physical claim behind it (a soft landing then a stiff push inserts T1)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from fitrl.transforms.agent_env import make_agent_env
from fitrl.training.config import ConfigError, load_config, validate_config
from fitrl.envs import FitRange, VariationConfig, decompose_fit_range
from fitrl.episodes.rollout import episode_seed, run_episodes
from fitrl.training.factory import make_warmup
from fitrl.collectors.schedule import CollectionPolicy
from fitrl.collectors.warmup import TwoPhaseWarmup
from fitrl.transforms.controller import FVFCController

KFZ = 2


def _obs(depth_m, steps):
    n = len(depth_m)
    return TensorDict({"step_count": torch.tensor(steps, dtype=torch.int64).reshape(n, 1),
                       ("robot", "depth_est"): torch.tensor(depth_m, dtype=torch.float32).reshape(n, 1)}, [n])


def test_phases_follow_the_observed_depth_and_stay_in_range():
    w = TwoPhaseWarmup(10, entry=(0.5, 1.0), inside=(-1.0, -0.5), switch_mm=(0.4, 1.2), noise_std=0.0,
                       generator=torch.Generator().manual_seed(0))
    a0 = w(_obs([0.0] * 64, [0] * 64))
    assert a0.shape == (64, 10)
    assert torch.all(a0[:, KFZ] >= 0.5) and torch.all(a0[:, KFZ] <= 1.0)
    assert torch.all(a0[:, [i for i in range(10) if i != KFZ]] == 0)
    deep = w(_obs([2e-3] * 64, [5] * 64))  # past every switch: the inside phase, same episode
    assert torch.all(deep[:, KFZ] <= -0.5) and torch.all(deep[:, KFZ] >= -1.0)
    switch = w._params[:, 2]
    assert torch.all((switch >= 0.4e-3) & (switch <= 1.2e-3))
    # around each slot's own switch
    below = w(_obs((switch - 1e-5).tolist(), [7] * 64))
    above = w(_obs((switch + 1e-5).tolist(), [7] * 64))
    assert torch.equal(below[:, KFZ], a0[:, KFZ]) and torch.equal(above[:, KFZ], deep[:, KFZ])


def test_parameters_are_redrawn_only_for_new_episodes():
    w = TwoPhaseWarmup(10, noise_std=0.0, generator=torch.Generator().manual_seed(1))
    w(_obs([0.0] * 4, [0] * 4))
    p = w._params.clone()
    w(_obs([0.0] * 4, [3, 3, 3, 3]))
    assert torch.equal(w._params, p)
    w(_obs([0.0] * 4, [3, 0, 3, 0]))
    assert torch.equal(w._params[[0, 2]], p[[0, 2]])
    assert not torch.equal(w._params[[1, 3]], p[[1, 3]])


def test_seeded_draws_repeat_and_noise_is_clipped():
    a = TwoPhaseWarmup(10, noise_std=5.0, generator=torch.Generator().manual_seed(3))(_obs([0.0] * 8, [0] * 8))
    b = TwoPhaseWarmup(10, noise_std=5.0, generator=torch.Generator().manual_seed(3))(_obs([0.0] * 8, [0] * 8))
    assert torch.equal(a, b)
    assert a.abs().max() <= 1.0


@pytest.mark.parametrize("kw, match", [
    ({"entry": (0.5, 1.5)}, r"entry=\[0.5, 1.5\]"),
    ({"inside": (0.0, -1.0)}, r"inside=\[0.0, -1.0\]"),
    ({"switch_mm": (-0.1, 1.0)}, r"switch_mm=\[-0.1, 1.0\]"),
    ({"entry": (True, 1.0)}, r"entry=\[True, 1.0\]"),
    ({"switch_mm": 0.8}, r"switch_mm=\[0.8\]"),
    ({"noise_std": -1.0}, r"noise_std=-1.0"),
])
def test_bad_ranges_name_the_value(kw, match):
    with pytest.raises(ValueError, match=match):
        TwoPhaseWarmup(10, **kw)


def test_needs_the_kfz_component():
    with pytest.raises(ValueError, match="action_dim=2"):
        TwoPhaseWarmup(2)


def test_collection_policy_uses_it_while_warming_up_only():
    class ZeroActor(torch.nn.Module):
        in_keys = ["observation"]

        def forward(self, td):
            td.set("action", torch.full((*td.batch_size, 10), 0.25))
            return td

    w = TwoPhaseWarmup(10, entry=(1.0, 1.0), inside=(-1.0, -1.0), switch_mm=(0.8, 0.8), noise_std=0.0)
    pol = CollectionPolicy(ZeroActor(), 10, warmup=w)
    assert set(pol.in_keys) == {"observation", "step_count", ("robot", "depth_est")}
    td = _obs([0.0, 1e-3], [0, 0]).set("observation", torch.zeros(2, 3))
    assert pol(td.clone())["action"][:, KFZ].tolist() == [1.0, -1.0]
    pol.warming_up = False
    assert torch.all(pol(td.clone())["action"] == 0.25)


def test_config_builds_it_and_rejects_bad_values():
    assert isinstance(make_warmup(load_config(), 10, torch.Generator()), TwoPhaseWarmup)  # the default
    assert make_warmup(load_config(overrides=["collection.warmup_policy=noise"]), 10, torch.Generator()) is None
    cfg = load_config(overrides=["collection.warmup_two_phase.switch_mm=[0.6,1.0]"])
    w = make_warmup(cfg, 10, torch.Generator())
    assert isinstance(w, TwoPhaseWarmup) and w.switch_m == pytest.approx((0.6e-3, 1.0e-3))
    with pytest.raises(ConfigError, match="collection.warmup_policy='oracle'"):
        validate_config(load_config(overrides=["collection.warmup_policy=oracle"]))
    with pytest.raises(ConfigError, match=r"collection.warmup_two_phase.entry=\[1.0, 0.5\]"):
        validate_config(load_config(overrides=["collection.warmup_two_phase.entry=[1.0,0.5]"]))


def test_soft_landing_then_stiff_push_inserts_the_tightest_interference_fit():
    """The claim in the module doc, measured: on T1 (f in [−0.04, −0.02] mm, realistic variation) the
    rule 'a_Fz = +1 until the depth estimate reads 0.8 mm, −1 after' inserts at least 7 of 8 episodes, faster
    than k̂ (a = 0), while staying soft all the way (a_Fz = +1, no switch) inserts fewer: the switch is what works.

    Measured in the first calibrated cell (``realistic-v1`` with its k̂, 8 episodes, seed 9): rule 7/8 in 94.9
    steps on average, k̂ 7/8 in 108.3, soft-only 5/8. (realistic-v0, 3.6 mm success depth: rule 8/8 in 101, k̂
    8/8 in 126, soft-only 0/8.) The claim does not carry to the refit cell (``realistic``, impratio 67, its k̂):
    there the same episodes give rule 4/8, k̂ 3/8, soft-only 4/8.
    """
    from fitrl.envs.cells import cell_sim_config, cell_variation
    from fitrl.transforms.controller import K_HAT_V1

    tasks = decompose_fit_range(FitRange())
    n = 8
    env = make_agent_env(tasks, n, controller=FVFCController(k_hat=K_HAT_V1, residual_fraction=0.4), vision="analytic",
                         variation=cell_variation("realistic-v1"), slot_tasks=[0] * n, seed=9,
                         config=cell_sim_config("realistic-v1"))
    rule = TwoPhaseWarmup(10, entry=(1.0, 1.0), inside=(-1.0, -1.0), switch_mm=(0.8, 0.8), noise_std=0.0)
    seeds = [episode_seed(9, 0, k) for k in range(n)]

    def two_phase(td):
        return td.set("action", rule(td))

    def k_hat(td):
        return td.set("action", torch.zeros(n, 10))

    def soft_only(td):
        a = torch.zeros(n, 10)
        a[:, 2] = 1.0  # a_Fz = +1: the entry gain, never switched
        return td.set("action", a)

    def run(policy):
        return run_episodes(env, policy, seeds, [0] * n, tasks, list(range(n)))

    r_rule, r_khat, r_soft = run(two_phase), run(k_hat), run(soft_only)
    assert np.mean([r.success for r in r_rule]) >= 7 / 8
    # measured: 94.9 against 108.3 steps around the calibrated k̂ (k_F,z 8.2e-6; the first calibrated cell's k̂,
    # 2.8e-6, 102.8 against 111.3; the v0 k̂'s 6e-6 made the gap over 10 %)
    assert np.mean([r.steps for r in r_rule]) < 0.95 * np.mean([r.steps for r in r_khat])
    # the entry gain alone (k_F,z 1.42e-5 at a = +1 around the calibrated k̂) pushes it through in 5 of 8, the rule
    # in 7 (the first calibrated cell: 4 of 8 at 8.8e-6; the v0 k̂: at most 1 of 8 at 1.2e-5)
    soft_rate = np.mean([r.success for r in r_soft])
    assert soft_rate <= 5 / 8 and soft_rate < np.mean([r.success for r in r_rule])


def test_through_the_collector_each_episode_gets_its_own_draw():
    """A stock TorchRL Collector hands the policy the reset observation (step_count 0) of every
    auto-reset slot, so each episode plays one (entry, inside) pair and the next episode a new one."""
    from fitrl.collectors.factory import make_collector

    class NoActor(torch.nn.Module):
        in_keys = ["observation"]

    tasks = decompose_fit_range(FitRange())
    env = make_agent_env(tasks, 2, vision="ground_truth", variation=VariationConfig.from_name("none"),
                         slot_tasks=[0, 3], seed=0)
    w = TwoPhaseWarmup(10, noise_std=0.0, generator=torch.Generator().manual_seed(0))
    collector = make_collector(env, CollectionPolicy(NoActor(), 10, warmup=w), 100)
    batches = []
    for i, batch in enumerate(collector):
        batches.append(batch)
        if i == 3:
            break
    collector.shutdown()
    td = torch.cat(batches, dim=1)  # [2 slots, 200 steps]
    for slot in range(2):
        steps = td["step_count"][slot].reshape(-1)
        a_fz = td["action"][slot, :, KFZ]
        starts = (steps == 0).nonzero().reshape(-1).tolist()
        assert len(starts) >= 2, starts  # at least one auto-reset inside the window
        entries = []
        for a, b in zip(starts, starts[1:] + [len(steps)]):
            values = set(a_fz[a:b].tolist())
            assert 1 <= len(values) <= 2, values  # one entry and one inside value per episode
            entries.append(a_fz[a].item())
            assert 0.5 <= entries[-1] <= 1.0
        assert len(set(entries)) == len(entries)  # re-drawn at every reset
