"""Loading saved replay buffers from a run folder never runs code from it (no pickle is read).

``fitrl train --resume`` and ``fitrl distill`` call :func:`load_task_buffers` on ``buffers/step_N``.
These tests plant pickle payloads (plain ``pickle`` and ``torch.save`` files whose ``__reduce__``
writes a marker file) under every name TorchRL's ``ReplayBuffer.dumps`` used and under every name
the current format uses, and check that loading either ignores or refuses them — and never runs them.
"""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from fitrl.collectors.replay import (
    buffer_counts,
    extend_by_task,
    load_task_buffers,
    make_task_buffers,
    sample_all,
    save_task_buffers,
)

N, CAP, BATCH = 3, 12, 4
META = "task_buffers.json"

# Every file name TorchRL 0.14.1's ReplayBuffer.dumps writes for one buffer (format 1 kept one
# such folder per task), plus other names a loader might plausibly open.
DUMPS_NAMES = [
    "prefetch.pkl", "transform.t", "buffer_metadata.json",
    "storage/meta.json", "storage/storage_metadata.json", "storage/other.pickle",
    "storage/observation.memmap", "storage/index.memmap", "storage/task_id.memmap",
    "storage/next/meta.json", "storage/next/other.pickle",
    "sampler/sampler_metadata.json", "sampler/metadata.json",
    "writer/metadata.json", "writer/generation.memmap",
    "rng_state/meta.json", "rng_state/rng_state.memmap", "rng_state/other.pickle",
]
TOP_NAMES = ["rng_state.pt", "prefetch.pkl", "buffers.pkl", "state.pt", "task_buffers.pkl", "meta.json",
             "other.pickle", "data.pt", "checkpoint.pt"]


class _Payload:
    """Unpickling this writes ``marker`` (what a malicious run folder would do, but harmless)."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return exec, (f"open({self.marker!r}, 'w').write('code from the run folder ran')",)


def _pickle_payload(marker: Path) -> bytes:
    return pickle.dumps(_Payload(marker))


def _torch_payload(marker: Path, tmp: Path) -> bytes:
    f = tmp / "payload.pt"
    torch.save({"state": _Payload(marker)}, f)
    data = f.read_bytes()
    f.unlink()
    return data


def _transitions(task_ids: torch.Tensor) -> TensorDict:
    b = task_ids.numel()
    obs = torch.randn(b, 5, 7)
    obs[..., 0] = task_ids.view(-1, 1).float()
    return TensorDict({
        "observation": obs,
        "action": torch.rand(b, 3) * 2 - 1,
        "task_id": task_ids.clone(),
        "next": {
            "observation": torch.randn(b, 5, 7),
            "reward": torch.randn(b, 1),
            "done": torch.rand(b, 1) < 0.3,
            "task_id": task_ids.clone(),
        },
    }, [b])


def _filled(storage: str, scratch: Path):
    rbs = make_task_buffers(N, CAP, BATCH, storage=storage, scratch_dir=scratch, seed=7)
    extend_by_task(rbs, _transitions(torch.tensor([0] * 5 + [1] * 9)))
    extend_by_task(rbs, _transitions(torch.full((5,), 1)))  # task 1 wraps its FIFO (14 > 12)
    return rbs  # task 2 stays empty


@pytest.fixture
def saved(tmp_path):
    rbs = _filled("memmap", tmp_path / "live")
    out = save_task_buffers(rbs, tmp_path / "run" / "buffers" / "step_0000000019")
    return rbs, out


def _assert_same(a, b) -> None:
    assert buffer_counts(a) == buffer_counts(b)
    for j, c in enumerate(buffer_counts(a)):
        if not c:
            continue
        x, y = a[j][:], b[j][:]
        assert set(x.keys(True, True)) == set(y.keys(True, True))
        for key in x.keys(True, True):
            assert x[key].dtype == y[key].dtype and torch.equal(x[key], y[key]), (j, key)


def _files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file())


# ------------------------------------------------------------------------------------ (a) round trip
@pytest.mark.parametrize("storage", ["memmap", "lazy"])
def test_round_trip_same_tensors_counts_and_sampling(storage, tmp_path):
    rbs = _filled(storage, tmp_path / "live")
    assert buffer_counts(rbs) == [5, CAP, 0]
    out = save_task_buffers(rbs, tmp_path / "saved")
    # no pickle and no torch.save file is written: only the JSON manifest and raw tensor bytes
    names = [p.relative_to(out).as_posix() for p in _files(out)]
    assert META in names and all(n == META or n.endswith(".bin") for n in names), names
    backs = [load_task_buffers(out, storage=kind, scratch_dir=tmp_path / f"live_{kind}") for kind in ("memmap", "lazy")]
    for back in backs:
        _assert_same(rbs, back)
        for j in range(N):  # same FIFO write position and write count
            assert back[j].writer.state_dict() == rbs[j].writer.state_dict(), j
    # writing after a load continues at the saved FIFO cursor, exactly like the original, and the
    # restored sampling RNG continues the same random stream
    more = _transitions(torch.tensor([1, 1, 0, 2]))
    for b in [rbs, *backs]:
        extend_by_task(b, more.clone())
    expected = [sample_all(rbs) for _ in range(3)]
    for back in backs:
        _assert_same(rbs, back)
        for want in expected:
            got = sample_all(back)
            assert torch.equal(got["observation"], want["observation"])
            assert torch.equal(got["index", "index"], want["index", "index"])


def test_round_trip_samples_from_loaded_buffers(tmp_path):
    rbs = make_task_buffers(N, CAP, BATCH, storage="lazy", seed=3)
    extend_by_task(rbs, _transitions(torch.arange(30) % N))
    out = save_task_buffers(rbs, tmp_path / "saved")
    back = load_task_buffers(out, batch_size_per_task=2)
    s = sample_all(back)
    assert s.shape == (N, 2) and (s["task_id"] == torch.arange(N).view(N, 1)).all()
    assert (s["observation"][..., 0, 0] == s["task_id"]).all()
    a = load_task_buffers(out, seed=11)
    b = load_task_buffers(out, seed=11)
    assert torch.equal(sample_all(a)["observation"], sample_all(b)["observation"])


# ------------------------------------------------------------------------------------ (b) payloads
def _refuse_unpickling(monkeypatch) -> None:
    """From here on, any unpickler (pickle, torch.load, numpy.load) that is called fails the test."""
    import numpy as np

    def refuse(*args, **kwargs):
        raise AssertionError("an unpickler was called while loading a run folder")

    for mod, name in ((pickle, "load"), (pickle, "loads"), (pickle, "Unpickler"), (pickle, "_Unpickler"),
                      (torch, "load"), (np, "load")):
        monkeypatch.setattr(mod, name, refuse)


@pytest.fixture
def no_unpickling(monkeypatch):
    _refuse_unpickling(monkeypatch)


def test_payload_sanity(tmp_path):
    """The planted payloads are live: unpickling them does write the marker."""
    marker = tmp_path / "marker"
    pickle.loads(_pickle_payload(marker))
    assert marker.exists()
    marker.unlink()
    f = tmp_path / "p.pt"
    f.write_bytes(_torch_payload(marker, tmp_path))
    torch.load(f, weights_only=False)
    assert marker.exists()


def test_planted_pickles_are_never_loaded(saved, tmp_path, no_unpickling):
    rbs, out = saved
    marker = tmp_path / "marker"
    payloads = [_pickle_payload(marker), _torch_payload(marker, tmp_path)]
    existing = {p.relative_to(out).as_posix() for p in _files(out)}
    planted = []
    for j in range(N):  # every TorchRL dumps name, in every task folder (also the empty task's)
        for k, name in enumerate(DUMPS_NAMES):
            planted.append(f"task_{j}/{name}")
    planted += TOP_NAMES + [f"task_{j}/leaf_{i}.pkl" for j in range(N) for i in range(3)]
    planted += [f"task_2/leaf_{i}.bin" for i in range(8)]  # data files for the empty task
    for k, rel in enumerate(planted):
        assert rel not in existing
        f = out / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(payloads[k % 2])
    back = load_task_buffers(out, scratch_dir=tmp_path / "live2")  # the planted files are ignored
    _assert_same(rbs, back)
    assert not marker.exists()


def test_each_saved_file_replaced_by_a_pickle_is_refused(saved, tmp_path, monkeypatch):
    rbs, out = saved
    marker = tmp_path / "marker"
    payloads = (_pickle_payload(marker), _torch_payload(marker, tmp_path))
    _refuse_unpickling(monkeypatch)
    files = _files(out)
    assert len(files) > 5
    for k, f in enumerate(files):
        original = f.read_bytes()
        for payload in payloads:
            f.write_bytes(payload)
            with pytest.raises(ValueError) as err:
                load_task_buffers(out, storage="lazy")
            assert str(f) in str(err.value), (f, err.value)
            assert not marker.exists(), f
        f.write_bytes(original)
    _assert_same(rbs, load_task_buffers(out, storage="lazy"))  # restored: loads again
    assert not marker.exists()


def test_old_format_is_refused_with_advice(saved, tmp_path, no_unpickling):
    _, out = saved
    marker = tmp_path / "marker"
    meta_file = out / META
    meta = json.loads(meta_file.read_text())
    meta["format"] = 1  # what fitrl wrote with TorchRL's dumps (pickled prefetch state per task)
    meta_file.write_text(json.dumps(meta))
    (out / "task_0" / "prefetch.pkl").write_bytes(_pickle_payload(marker))
    with pytest.raises(ValueError, match="format 1") as err:
        load_task_buffers(out)
    msg = str(err.value)
    assert str(meta_file) in msg and "new run" in msg and "save it again" in msg
    assert not marker.exists()
    meta["format"] = 99
    meta_file.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="format 99"):
        load_task_buffers(out)


# ------------------------------------------------------------------------------------ (c) damage
def _leaf(out: Path, j: int = 1, i: int = 0) -> Path:
    return out / f"task_{j}" / f"leaf_{i}.bin"


@pytest.mark.parametrize("damage", ["truncate", "empty", "extend", "flip", "delete", "dir"])
def test_damaged_tensor_file_names_the_file(saved, damage):
    _, out = saved
    f = _leaf(out)
    data = f.read_bytes()
    if damage == "truncate":
        f.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        f.write_bytes(b"")
    elif damage == "extend":
        f.write_bytes(data + b"\0" * 8)
    elif damage == "flip":
        f.write_bytes(bytes([data[0] ^ 0xFF]) + data[1:])
    elif damage == "delete":
        f.unlink()
    else:
        f.unlink()
        f.mkdir()
    with pytest.raises(ValueError) as err:
        load_task_buffers(out, storage="lazy")
    assert str(f) in str(err.value)
    if damage == "flip":
        assert "checksum" in str(err.value)


@pytest.mark.parametrize("edit", [
    lambda m: m.update(num_tasks="3"),
    lambda m: m.update(counts=[5, 12]),
    lambda m: m.update(capacity_per_task=0),
    lambda m: m.update(storage="pickle"),
    lambda m: m["tasks"][0]["leaves"][0].update(file="../../../etc/passwd"),
    lambda m: m["tasks"][0]["leaves"][0].update(file="prefetch.pkl"),
    lambda m: m["tasks"][0]["leaves"][0].update(dtype="object"),
    lambda m: m["tasks"][0]["leaves"][0].update(dtype=["float32"]),
    lambda m: m["tasks"][0]["leaves"][0].update(shape=[5, -1]),
    lambda m: m["tasks"][0]["leaves"][0].update(shape=[4, 5, 7]),
    lambda m: m["tasks"][0]["leaves"][0].update(nbytes=1),
    lambda m: m["tasks"][0]["leaves"][0].update(key=[]),
    lambda m: m["tasks"][0].update(cursor=CAP),
    lambda m: m["tasks"][0].update(count=4),
    lambda m: m["tasks"][0].update(leaves=[]),
    lambda m: m.update(rng={"device": "cpu", "state": "not base64!"}),
    lambda m: m.update(byteorder="middle"),
    lambda m: m.pop("tasks"),
])
def test_damaged_manifest_names_the_file(saved, edit):
    _, out = saved
    meta_file = out / META
    meta = json.loads(meta_file.read_text())
    edit(meta)
    meta_file.write_text(json.dumps(meta))
    with pytest.raises(ValueError) as err:
        load_task_buffers(out, storage="lazy")
    assert str(meta_file) in str(err.value)


@pytest.mark.parametrize("content", [b"", b"{", b"\xff\xfe garbage", b"[1, 2]", b"null"])
def test_corrupt_manifest_names_the_file(saved, content):
    _, out = saved
    (out / META).write_bytes(content)
    with pytest.raises(ValueError) as err:
        load_task_buffers(out, storage="lazy")
    assert str(out / META) in str(err.value)


def test_scratch_dir_may_not_overlap_the_saved_folder(saved, tmp_path):
    _, out = saved
    before = {p: p.read_bytes() for p in _files(out)}
    for scratch in (out, out / "inner", out.parent):
        with pytest.raises(ValueError, match="overlap"):
            load_task_buffers(out, scratch_dir=scratch)
    assert {p: p.read_bytes() for p in _files(out)} == before  # the run folder was not written to
    shutil.rmtree(tmp_path / "live", ignore_errors=True)


# ------------------------------------------------------------------------------------ (d) a whole run folder
# A tiny pipeline folder (``fitrl run`` layout): ``mtrl/`` (a configs/tiny.yaml run, its ``student/``),
# ``eval/results.json`` + ``eval/traces.npz`` and ``stages.json``. Every file in it gets a payload, one at a
# time, for each operation that opens it (found by watching ``open`` on the intact folder): resume, distill,
# evaluate, report must refuse it with an error naming it, before writing anything. The files no
# operation opens get payloads all at once and the four operations must still succeed. No unpickler may be
# called (pickle.*, torch.load without weights_only=True, np.load with allow_pickle) and the marker never
# appears.
import builtins  # noqa: E402
import io  # noqa: E402
import os  # noqa: E402
from contextlib import contextmanager  # noqa: E402

import numpy as np  # noqa: E402

TINY_STUDENT = {"extractor": "lstm", "lstm_hidden": 8, "lstm_layers": 1, "mlp_hidden": [16]}


def _quiet(*a, **k):
    return None


def _distill_quick(run: Path, out: str, teacher: str = "best") -> dict:
    from fitrl.distillation.run import distill

    return distill(run, out=out, epochs=1, batch_size=32, patience=1, network=dict(TINY_STUDENT), teacher=teacher)


def _evaluate(run: Path, method: str, which: str):
    from fitrl.envs.variation import VariationConfig
    from fitrl.evaluation.evaluate import evaluate_method
    from fitrl.episodes import policy_tasks
    from fitrl.models.saved_actor import read_meta

    tasks = policy_tasks(read_meta(run), "train")[:1 if method == "fvfc-mtrl-pd" else None]
    return evaluate_method(method, tasks, 1, 0, VariationConfig.none(), vision="ground_truth", run_dir=str(run),
                           which=which, keep_traces=True)


@pytest.fixture(scope="module")
def no_wandb():
    with pytest.MonkeyPatch.context() as m:  # conftest's offline wandb costs seconds per logger here
        m.setenv("WANDB_MODE", "disabled")
        yield


@pytest.fixture(scope="module")
def pipeline_folder(tmp_path_factory, no_wandb):
    from fitrl.common.io import json_safe, write_json_atomic
    from fitrl.training.run import run_train

    root = tmp_path_factory.mktemp("pipeline") / "tiny-pipeline"
    mtrl = root / "mtrl"
    run_train(["total_steps=48", "eval.interval=48", "checkpoint.interval=48"], config="tiny", run_dir=str(mtrl),
              echo=_quiet)
    _distill_quick(mtrl, "student")
    cells, recs = _evaluate(mtrl / "student", "fvfc-mtrl-pd", "best")
    (root / "eval").mkdir()
    res = {"subtasks": [c.row() for c in cells], "groups": [], "sweep": [], "trials": 1, "seed": 0,
           "variation": "none", "vision": "ground_truth", "group_fits_mm": {}, "missing": []}
    write_json_atomic(root / "eval" / "results.json", json_safe(res))
    np.savez_compressed(root / "eval" / "traces.npz", **{f"fig9/{r.task}/fvfc-mtrl-pd/force": r.trace["force"]
                                                         for r in recs})
    write_json_atomic(root / "stages.json", {"train": {"done": True, "seconds": 1.0, "peak_rss_mib": 1.0}})
    return root


def _operations(root: Path) -> dict:
    """name -> callable: each reads the pipeline folder the way its command does."""
    from fitrl.models.saved_actor import load_actor
    from fitrl.report.build import write_report
    from fitrl.training.run import run_train

    mtrl, counter = root / "mtrl", iter(range(10**6))
    return {
        "resume": lambda: run_train([], resume=str(mtrl), echo=_quiet),
        "distill": lambda: _distill_quick(mtrl, f"student_new{next(counter)}"),
        "distill --teacher final": lambda: _distill_quick(mtrl, f"student_new{next(counter)}", "final"),
        "evaluate fvfc-mtrl": lambda: _evaluate(mtrl, "fvfc-mtrl", "best"),
        "evaluate student --which final": lambda: _evaluate(mtrl / "student", "fvfc-mtrl-pd", "final"),
        # the other two weights files through the loader evaluate_method calls first (a rollout reads no file)
        "evaluate's load_actor(mtrl, final)": lambda: load_actor(mtrl, "final"),
        "evaluate's load_actor(student, best)": lambda: load_actor(mtrl / "student", "best"),
        "report": lambda: write_report(root),
    }


@contextmanager
def _guarded(monkeypatch, hits: list[str]):
    """Unpicklers fail (and are recorded); torch.load / np.load pass only in their safe modes."""
    real_torch_load, real_np_load = torch.load, np.load

    def refuse(name):
        def f(*a, **k):
            hits.append(name)
            raise AssertionError(f"{name} called while reading a run folder")
        return f

    def torch_load(*a, **k):
        if k.get("weights_only") is not True:
            return refuse("torch.load(weights_only=False)")()
        return real_torch_load(*a, **k)

    def np_load(*a, **k):
        if k.get("allow_pickle"):
            return refuse("np.load(allow_pickle=True)")()
        return real_np_load(*a, **k)

    with monkeypatch.context() as m:
        for name in ("load", "loads", "Unpickler", "_Unpickler"):
            m.setattr(pickle, name, refuse(f"pickle.{name}"))
        m.setattr(torch, "load", torch_load)
        m.setattr(np, "load", np_load)
        yield


@contextmanager
def _watch_reads(root: Path, seen: set):
    """Record every file under ``root`` opened for reading through ``open`` / ``io.open``."""
    real = builtins.open
    top = str(root.resolve())

    def spy(file, mode="r", *a, **k):
        if isinstance(file, (str, os.PathLike)) and not any(c in mode for c in "wax+"):
            p = os.path.realpath(os.fspath(file))
            if p.startswith(top + os.sep) and os.path.isfile(p):
                seen.add(Path(p).relative_to(top).as_posix())
        return real(file, mode, *a, **k)

    builtins.open = io.open = spy
    try:
        yield
    finally:
        builtins.open = io.open = real


def _folder_state(root: Path, skip: str | None = None) -> dict:
    return {p.relative_to(root).as_posix(): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")
            if p.is_file() and p.relative_to(root).as_posix() != skip}


@pytest.fixture(scope="module")
def reads_per_operation(pipeline_folder, tmp_path_factory):
    """Which files each operation opens, on an intact copy (each operation also succeeds there)."""
    mp = pytest.MonkeyPatch()
    hits: list[str] = []
    out = {}
    try:
        for name in _operations(pipeline_folder):
            work = tmp_path_factory.mktemp("clean") / pipeline_folder.name
            shutil.copytree(pipeline_folder, work)
            seen: set = set()
            with _guarded(mp, hits), _watch_reads(work, seen):
                _operations(work)[name]()
            out[name] = {f for f in seen if (pipeline_folder / f).is_file()}  # not what the operation wrote itself
    finally:
        mp.undo()
    assert hits == []
    return out


def test_every_operation_reads_what_it_should(reads_per_operation):
    r = reads_per_operation
    assert {"mtrl/config.yaml", "mtrl/checkpoints/last.pt", "mtrl/actor_meta.json", "mtrl/logs/eval.jsonl"} <= r["resume"]
    assert any(f.startswith("mtrl/buffers/") and f.endswith(".bin") for f in r["resume"])
    assert sum(f.endswith(".csv") for f in r["resume"]) >= 10  # every training CSV (trimmed on resume)
    assert {"mtrl/actor_meta.json", "mtrl/actor_best.pt"} <= r["distill"] and "mtrl/actor.pt" in r["distill --teacher final"]
    assert r["evaluate fvfc-mtrl"] == {"mtrl/actor_meta.json", "mtrl/actor_best.pt"}
    assert r["evaluate student --which final"] == {"mtrl/student/actor_meta.json", "mtrl/student/actor.pt"}
    assert r["evaluate's load_actor(mtrl, final)"] == {"mtrl/actor_meta.json", "mtrl/actor.pt"}
    assert {"eval/results.json", "eval/traces.npz", "mtrl/logs/eval.jsonl", "mtrl/student/distill.json",
            "stages.json", "mtrl/summary.json"} <= r["report"]


def test_a_payload_in_any_file_an_operation_reads_is_refused_naming_it(pipeline_folder, reads_per_operation,
                                                                      tmp_path, monkeypatch):
    work = tmp_path / pipeline_folder.name
    shutil.copytree(pipeline_folder, work)
    marker = tmp_path / "marker"
    payloads = [_pickle_payload(marker), _torch_payload(marker, tmp_path)]
    ops = _operations(work)
    hits: list[str] = []
    files = sorted({f for seen in reads_per_operation.values() for f in seen})
    tried = 0
    with _guarded(monkeypatch, hits):
        for k, rel in enumerate(files):
            f = work / rel
            original, st = f.read_bytes(), f.stat()
            kinds = payloads if rel.endswith(".pt") else [payloads[k % 2]]
            for name, seen in reads_per_operation.items():
                if rel not in seen:
                    continue
                for payload in kinds:
                    f.write_bytes(payload)
                    before = _folder_state(work, skip=rel)
                    try:
                        ops[name]()
                        raise AssertionError(f"{name} accepted a payload in {rel}")
                    except ValueError as e:
                        err = e
                    assert str(f) in str(err), (name, rel, str(err))
                    assert _folder_state(work, skip=rel) == before, (name, rel)  # refused before writing
                    assert not marker.exists(), (name, rel)
                    tried += 1
            f.write_bytes(original)
            os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert hits == [] and not marker.exists()
    assert tried >= len(files)


def test_payloads_in_every_file_no_operation_reads_are_ignored(pipeline_folder, reads_per_operation, tmp_path,
                                                               monkeypatch):
    work = tmp_path / pipeline_folder.name
    shutil.copytree(pipeline_folder, work)
    marker = tmp_path / "marker"
    payloads = [_pickle_payload(marker), _torch_payload(marker, tmp_path)]
    read = {f for seen in reads_per_operation.values() for f in seen}
    unread = sorted(p.relative_to(work).as_posix() for p in work.rglob("*") if p.is_file()
                    and p.relative_to(work).as_posix() not in read)
    # what is written for people and other tools, never read back by these four (the report reads
    # summary.json for Table 3's budget column)
    assert {"mtrl/run.json", "mtrl/checkpoints/best.pt"} <= set(unread)
    for k, rel in enumerate(unread):
        (work / rel).write_bytes(payloads[k % 2])
    hits: list[str] = []
    with _guarded(monkeypatch, hits):
        for name, op in _operations(work).items():
            op()
    assert hits == [] and not marker.exists()
