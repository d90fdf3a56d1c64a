"""Task one-hot encoding (Eqs. 16–17) and its inverse (Eq. 23)."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import (
    Bounded,
    Categorical,
    Composite,
    LazyTensorStorage,
    TensorDictReplayBuffer,
    Unbounded,
)
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.envs.utils import check_env_specs

from fitrl.transforms.task_encoding import (
    TaskEncoding,
    TaskStrip,
    decode_task_id,
    encode_task,
    strip_task_encoding,
)

N_TASKS = 3


class _DummyTaskEnv(EnvBase):
    """Batched env [3] emitting a [3, 5, 4] frame stack and a per-env task id."""

    def __init__(self, batch: int = 3, m: int = 5, d: int = 4, bounded: bool = False) -> None:
        super().__init__(batch_size=torch.Size([batch]))
        self.m, self.d = m, d
        obs_spec = Bounded(-2.0, 2.0, shape=(batch, m, d)) if bounded else Unbounded(shape=(batch, m, d))
        self.observation_spec = Composite(
            observation=obs_spec,
            task_id=Categorical(N_TASKS, shape=(batch,), dtype=torch.int64),
            shape=(batch,),
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(batch, 2))
        self.reward_spec = Unbounded(shape=(batch, 1))
        self._tasks = torch.arange(batch) % N_TASKS

    def _obs(self) -> torch.Tensor:
        return torch.randn(*self.batch_size, self.m, self.d).clamp(-2.0, 2.0)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        return TensorDict(
            {
                "observation": self._obs(),
                "task_id": self._tasks.clone(),
                "done": torch.zeros(*self.batch_size, 1, dtype=torch.bool),
                "terminated": torch.zeros(*self.batch_size, 1, dtype=torch.bool),
            },
            self.batch_size,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        return TensorDict(
            {
                "observation": self._obs(),
                "task_id": self._tasks.clone(),
                "reward": tensordict["action"].sum(-1, keepdim=True),
                "done": torch.zeros(*self.batch_size, 1, dtype=torch.bool),
                "terminated": torch.zeros(*self.batch_size, 1, dtype=torch.bool),
            },
            self.batch_size,
        )

    def _set_seed(self, seed: int | None) -> None:
        torch.manual_seed(seed if seed is not None else 0)


def test_exact_layout_hand_made() -> None:
    obs = torch.arange(2 * 2 * 2, dtype=torch.float32).reshape(2, 2, 2)  # B=2, m=2, D=2
    enc = encode_task(obs, torch.tensor([1, 0]), num_tasks=3)
    expected = torch.tensor(
        [
            [[0, 1, 0, 1, 0], [2, 3, 0, 1, 0]],
            [[4, 5, 1, 0, 0], [6, 7, 1, 0, 0]],
        ],
        dtype=torch.float32,
    )
    assert torch.equal(enc, expected)
    # flattening gives the paper's interleaved [s̄_{t-1}, c, s̄_t, c]
    assert enc[0].flatten().tolist() == [0, 1, 0, 1, 0, 2, 3, 0, 1, 0]


def test_strip_encode_identity_and_decode() -> None:
    obs = torch.randn(4, 7, 5, 6, dtype=torch.float64)
    tid = torch.randint(0, N_TASKS, (4, 7))
    enc = encode_task(obs, tid.unsqueeze(-1), N_TASKS)  # [*B, 1] accepted
    assert enc.shape == (4, 7, 5, 6 + N_TASKS) and enc.dtype == torch.float64
    assert torch.equal(strip_task_encoding(enc, N_TASKS, validate=True), obs)
    assert torch.equal(decode_task_id(enc, N_TASKS), tid)


def test_errors() -> None:
    obs = torch.zeros(2, 5, 4)
    with pytest.raises(ValueError, match=r"outside the allowed range \[0, 3\)"):
        encode_task(obs, torch.tensor([0, 3]), 3)
    with pytest.raises(ValueError, match="outside"):
        encode_task(obs, torch.tensor([-1, 0]), 3)
    with pytest.raises(ValueError, match="num_tasks"):
        encode_task(obs, torch.tensor([0, 0]), 0)
    with pytest.raises(ValueError, match="num_tasks"):
        TaskEncoding(0)
    with pytest.raises(ValueError, match="D=5"):
        encode_task(obs, torch.tensor([0, 0]), 3, frame_dim=5)
    with pytest.raises(ValueError, match="last dimension"):
        strip_task_encoding(torch.zeros(2, 5, 3), 3)
    with pytest.raises(ValueError, match="does not match"):
        encode_task(obs, torch.tensor([0, 1, 2]), 3)
    with pytest.raises(TypeError, match="integer"):
        encode_task(obs, torch.tensor([0.0, 1.0]), 3)
    with pytest.raises(ValueError, match="one-hot"):
        strip_task_encoding(torch.zeros(2, 5, 7), 3, validate=True)


def test_env_specs_reset_and_step() -> None:
    env = TransformedEnv(_DummyTaskEnv(), TaskEncoding(N_TASKS))
    assert env.observation_spec["observation"].shape == (3, 5, 4 + N_TASKS)
    check_env_specs(env, seed=0)
    td = env.reset()
    assert td["observation"].shape == (3, 5, 4 + N_TASKS)
    assert torch.equal(decode_task_id(td["observation"], N_TASKS), torch.tensor([0, 1, 2]))
    roll = env.rollout(3)
    assert roll["next", "observation"].shape == (3, 3, 5, 4 + N_TASKS)
    assert torch.equal(
        roll["next", "observation"][..., -N_TASKS:],
        torch.eye(N_TASKS)[roll["task_id"]].unsqueeze(-2).expand(3, 3, 5, N_TASKS),
    )


def test_env_strip_restores_base_and_bounded_spec() -> None:
    base = _DummyTaskEnv(bounded=True)
    env = TransformedEnv(base, TaskEncoding(N_TASKS, out_key="obs_enc"))
    env.append_transform(TaskStrip(N_TASKS, in_key="obs_enc", out_key="obs_stripped", validate=True))
    spec = env.observation_spec
    assert spec["obs_enc"].shape == (3, 5, 7) and isinstance(spec["obs_enc"], Bounded)
    assert torch.equal(spec["obs_enc"].space.high[..., -N_TASKS:], torch.ones(3, 5, N_TASKS))
    assert spec["obs_stripped"].shape == (3, 5, 4)
    check_env_specs(env, seed=0)
    td = env.reset()
    assert torch.equal(td["obs_stripped"], td["observation"])


def test_replay_buffer_encode_on_sample_and_strip() -> None:
    b = 6
    raw = TensorDict(
        {
            "observation": torch.randn(b, 5, 4),
            "task_id": torch.arange(b) % N_TASKS,
            ("next", "observation"): torch.randn(b, 5, 4),
        },
        [b],
    )
    # buffer stores s_t, encodes on sample
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(10), transform=TaskEncoding(N_TASKS), batch_size=4)
    rb.extend(raw)
    s = rb.sample()
    assert s["observation"].shape == (4, 5, 7) and s["next", "observation"].shape == (4, 5, 7)
    assert torch.equal(decode_task_id(s["next", "observation"], N_TASKS), s["task_id"])
    # invert_on_write: stores stripped, re-encodes on sample; caller's data untouched
    enc = raw.clone()
    enc["observation"] = encode_task(raw["observation"], raw["task_id"], N_TASKS)
    enc["next", "observation"] = encode_task(raw["next", "observation"], raw["task_id"], N_TASKS)
    rb2 = TensorDictReplayBuffer(
        storage=LazyTensorStorage(10), transform=TaskEncoding(N_TASKS, invert_on_write=True), batch_size=4
    )
    before = enc["next", "observation"].clone()
    rb2.extend(enc)
    assert torch.equal(enc["next", "observation"], before)
    assert rb2.storage[:]["observation"].shape == (b, 5, 4)
    assert torch.equal(rb2.storage[:]["next", "observation"], raw["next", "observation"])
    s2 = rb2.sample()
    assert s2["observation"].shape == (4, 5, 7)
    # buffer holding encoded data, TaskStrip on sample (distillation view)
    rb3 = TensorDictReplayBuffer(storage=LazyTensorStorage(10), transform=TaskStrip(N_TASKS), batch_size=4)
    rb3.extend(enc)
    s3 = rb3.sample()
    assert s3["observation"].shape == (4, 5, 4) and s3["next", "observation"].shape == (4, 5, 4)
    idx = s3["index"]
    assert torch.equal(s3["observation"], raw["observation"][idx])


def test_collector_fills_task_buffers_through_encoding() -> None:
    """TaskEncoding env -> Collector(replay_buffer=task ensemble): encoded states land in their task's buffer."""
    from torchrl.collectors import Collector

    from fitrl.collectors.replay import buffer_counts, make_task_buffers, sample_all

    env = TransformedEnv(_DummyTaskEnv(), TaskEncoding(N_TASKS))
    rbs = make_task_buffers(N_TASKS, 100, 4, storage="lazy", seed=0)
    col = Collector(env, policy=None, frames_per_batch=12, total_frames=24, replay_buffer=rbs)
    for _ in col:
        pass
    col.shutdown()
    assert buffer_counts(rbs) == [8, 8, 8]
    s = sample_all(rbs)
    assert s["observation"].shape == (N_TASKS, 4, 5, 4 + N_TASKS)
    assert torch.equal(decode_task_id(s["observation"], N_TASKS), s["task_id"])
    assert torch.equal(decode_task_id(s["next", "observation"], N_TASKS), s["task_id"])
