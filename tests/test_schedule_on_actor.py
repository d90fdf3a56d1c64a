"""benchmarks/studies/schedule_on_actor.py: the swap replaces only k_F,z, by depth, and bad input is refused."""

import pytest
import torch

from fitrl.transforms.controller import DEFAULT_K_HAT, GAIN_HIGH, GAIN_LOW
from tensordict import TensorDict

from benchmarks.studies import schedule_on_actor as swap


def test_only_k_fz_is_replaced_soft_above_and_stiff_below_the_switch():
    def actor(td):
        td.set("action", torch.full((3, 10), 0.25))
        return td
    td = TensorDict({("robot", "depth_est"): torch.tensor([[0.2e-3], [0.89e-3], [1.5e-3]])}, batch_size=[3])
    # the top of the 0.4 residual range around k̂ (a = +1) above the switch, its stiff end (a = -1) below it
    half = 0.4 * 0.5 * float(GAIN_HIGH[2] - GAIN_LOW[2])
    top = float(DEFAULT_K_HAT[2]) + half
    a = swap.with_kfz_schedule(actor, 0.9, 0.4, entry=top)(td)["action"]
    assert torch.allclose(a[:, swap.KFZ], torch.tensor([1.0, 1.0, -1.0]), atol=1e-5)
    others = [i for i in range(10) if i != swap.KFZ]
    assert torch.all(a[:, others] == 0.25)


@pytest.mark.parametrize("argv, message", [
    (["--run", "x", "--trials", "0"], "--trials 0: expected >= 1"),
    (["--run", "x", "--switch-mm", "0"], "--switch-mm 0 outside (0, "),
    (["--run", "/nonexistent/run"], "run folder /nonexistent/run does not exist"),
])
def test_bad_input_is_refused_with_the_value(argv, message):
    with pytest.raises(SystemExit) as e:
        swap.main([*argv, "--result", "-"])
    assert message in str(e.value)


def test_a_teacher_is_refused_before_any_episode(tmp_path):
    (tmp_path / "actor_meta.json").write_text('{"format": 1, "method": "fvfc-mtrl", "task_encoding": true}')
    with pytest.raises(SystemExit) as e:
        swap.main(["--run", str(tmp_path), "--result", "-"])
    assert "holds a task-encoded actor ('fvfc-mtrl', a teacher)" in str(e.value)
