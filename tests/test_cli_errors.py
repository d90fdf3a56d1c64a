"""Every expected CLI error: exit code 2, one line ``fitrl CMD: error: …`` naming the file or value and
what to do, and nothing written or overwritten (file list, sizes and mtimes before == after).

``fitrl.cli.main`` runs in-process; one tiny run (48 steps, one evaluation, one checkpoint) is the
real run folder the error cases damage copies of.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
import torch

from fitrl.cli import build_parser, main
from fitrl.training.run import run_train

QUIET = {"echo": lambda *a, **k: None}


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("cli") / "tiny"
    run_train(["total_steps=48", "eval.interval=48", "checkpoint.interval=48"], config="tiny", run_dir=str(d), **QUIET)
    return d


@pytest.fixture
def copy(run, tmp_path):
    def make(name: str = "tiny") -> Path:
        dst = tmp_path / "c" / name
        shutil.copytree(run, dst)
        return dst
    return make


def snapshot(*folders: Path) -> dict:
    """Every path under ``folders`` with size and mtime (a written, added or removed file shows)."""
    out = {}
    for folder in folders:
        if folder.exists():
            for p in sorted(folder.rglob("*")):
                st = p.stat()
                out[str(p)] = (p.is_dir(), 0 if p.is_dir() else st.st_size, st.st_mtime_ns)
    return out


def fails(argv: list[str], pattern: str, capsys, *watch: Path) -> str:
    """Run ``fitrl argv``: exit 2, stderr one line matching ``pattern``, ``watch`` folders untouched."""
    before = snapshot(*watch)
    capsys.readouterr()
    assert main(argv) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"fitrl {argv[0]}: error: "), lines[0]
    assert re.search(pattern, lines[0]), (pattern, lines[0])
    assert out == ""
    assert snapshot(*watch) == before, "the failed command wrote to the folder"
    return lines[0]


def _truncate(f: Path) -> None:
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])


# ------------------------------------------------------------------------------ train
def test_truncated_checkpoint_names_the_file_and_the_way_on(copy, capsys):
    d = copy()
    _truncate(d / "checkpoints" / "last.pt")
    msg = fails(["train", "--resume", str(d)], re.escape(str(d / "checkpoints" / "last.pt"))
                + r" is damaged \(truncated\?\).*--restart " + re.escape(str(d)), capsys, d.parent)
    assert "best.pt holds the networks only" in msg


def test_pickled_checkpoint_is_refused_unread(copy, capsys, tmp_path):
    d = copy()
    marker = tmp_path / "marker"
    torch.save({"format": 1, "x": _Payload(marker)}, d / "checkpoints" / "last.pt")
    fails(["train", "--resume", str(d)], r"last\.pt holds more than tensors.*refused unread", capsys, d.parent)
    assert not marker.exists()


def test_killed_before_the_first_checkpoint_offers_restart(tmp_path, capsys):
    d = tmp_path / "killed"
    d.mkdir()
    (d / "config.yaml").write_text("total_steps: 32\n")  # what new_run leaves before the first checkpoint
    fails(["train", "--resume", str(d)], r"holds no checkpoint.*`fitrl train --restart " + re.escape(str(d)),
          capsys, tmp_path)
    fails(["train", "--config", "tiny", "--run-dir", str(d)],
          r"already exists and holds no checkpoint.*`fitrl train --restart " + re.escape(str(d)), capsys, tmp_path)


def test_restart_moves_the_folder_aside_and_starts_again(tmp_path, capsys):
    d = tmp_path / "r"
    d.mkdir()
    (d / "config.yaml").write_text("total_steps: 32\n")
    (d / "notes.txt").write_text("kept")
    assert main(["train", "--restart", str(d), "--config", "tiny", "total_steps=32", "eval.trials=0",
                 "checkpoint.interval=0"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["steps"] == 32 and (d / "actor.pt").exists()
    stale = [p for p in tmp_path.iterdir() if p.name.startswith("r.stale-")]
    assert len(stale) == 1 and (stale[0] / "notes.txt").read_text() == "kept"  # moved, not deleted


@pytest.mark.parametrize("argv, pattern", [
    (["train", "--restart", "{tmp}/nope"], r"--restart .*nope: no such run folder"),
    (["train", "--restart", "{tmp}/x", "--resume", "{tmp}/x"], r"--restart .* names the run folder: drop --resume"),
    (["train", "--resume", "{tmp}/nope"], r"run folder .*nope does not exist"),
    (["train", "--resume", "{tmp}"], r"is not a run folder \(no config\.yaml\)"),
])
def test_bad_train_folders(argv, pattern, tmp_path, capsys):
    (tmp_path / "x").mkdir()
    fails([a.format(tmp=tmp_path) for a in argv], pattern, capsys, tmp_path)


def test_restart_validates_the_config_before_moving_anything(copy, capsys):
    d = copy()
    fails(["train", "--restart", str(d), "nope=1"], r"unknown config key 'nope'", capsys, d.parent)
    (d / "config.yaml").write_bytes(b"\x80\x04 not yaml")
    fails(["train", "--restart", str(d)], re.escape(str(d / "config.yaml")) + r" is not a readable fitrl config.*"
          r"--config NAME", capsys, d.parent)


@pytest.mark.parametrize("damage, pattern", [
    ("csv", r"scalars/.*\.csv: row .* is not 'step,value'"),
    ("jsonl", r"eval\.jsonl: line 2 is not a JSON object"),
    ("binary", r"eval\.jsonl is not a text file"),
    ("meta", r"actor_meta\.json is not a (JSON object|text file)"),
    ("config", r"config\.yaml is not a readable fitrl config"),
])
def test_damaged_text_files_stop_a_resume_before_it_writes(damage, pattern, copy, capsys):
    d = copy()
    f = {"csv": next((d / "logs").rglob("*.csv")), "jsonl": d / "logs" / "eval.jsonl", "binary": d / "logs" / "eval.jsonl",
         "meta": d / "actor_meta.json", "config": d / "config.yaml"}[damage]
    f.write_bytes({"csv": b"1,2\nnot a row\n", "jsonl": b'{"step": 1}\n[1]\n'}.get(damage, b"\x80\x04garbage"))
    msg = fails(["train", "--resume", str(d)], pattern, capsys, d.parent)
    assert str(f) in msg and ("--restart" in msg or "put back" in msg)


# ------------------------------------------------------------------------------ evaluate
def test_evaluate_folder_without_an_actor(tmp_path, capsys):
    fails(["evaluate", "--method", "fvfc-mtrl", "--run", str(tmp_path), "--trials", "1"],
          r"actor_meta\.json not found: .* holds no trained actor \(train one with `fitrl train`", capsys, tmp_path)
    fails(["evaluate", "--method", "fvfc-mtrl", "--run", str(tmp_path / "nope"), "--trials", "1"],
          r"run folder .*nope does not exist", capsys, tmp_path)


@pytest.mark.parametrize("which, file, other", [("best", "actor_best.pt", "final"), ("final", "actor.pt", "best")])
def test_evaluate_truncated_weights_name_the_file_and_the_other_weights(which, file, other, copy, capsys):
    d = copy()
    _truncate(d / file)
    fails(["evaluate", "--method", "fvfc-mtrl", "--run", str(d), "--which", which, "--tasks", "T1,T2", "--trials", "1"],
          re.escape(str(d / file)) + rf" is damaged \(truncated\?\).*--which {other}", capsys, d.parent)


def test_evaluate_damaged_meta(copy, capsys):
    d = copy()
    (d / "actor_meta.json").write_text("[1, 2]")
    fails(["evaluate", "--method", "fvfc-mtrl", "--run", str(d), "--tasks", "T1,T2", "--trials", "1"],
          r"actor_meta\.json holds a JSON list, not an object", capsys, d.parent)


# ------------------------------------------------------------------------------ report
def test_report_without_results(tmp_path, capsys):
    fails(["report", str(tmp_path)], r"eval/results\.json not found: run the evaluate stage first", capsys, tmp_path)
    fails(["report", str(tmp_path / "nope")], r"nope does not exist: give the `fitrl run` folder", capsys, tmp_path)
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "results.json").write_bytes(b"\x80\x04 pickle")
    fails(["report", str(tmp_path)], r"results\.json is not a JSON file", capsys, tmp_path)
    (tmp_path / "eval" / "results.json").write_text('{"subtasks": []}')
    fails(["report", str(tmp_path)], r"results\.json is not an evaluate-stage result \(no groups", capsys, tmp_path)


# ------------------------------------------------------------------------------ distill
def test_distill_refused_out_folders(copy, capsys, tmp_path):
    d = copy()
    (d / "student").mkdir()
    (d / "student" / "actor.pt").write_bytes(b"x")
    fails(["distill", str(d)], r"--out student: .*student already exists and holds a student from an earlier "
          r"`fitrl distill` \(the teacher run .* is untouched\): pass another --out NAME", capsys, d.parent)
    (d / "other").mkdir()
    (d / "other" / "a.txt").write_text("x")
    fails(["distill", str(d), "--out", "other"], r"other already exists and holds files", capsys, d.parent)
    fails(["distill", str(d), "--out", ""], r"--out='': expected a folder name", capsys, d.parent)
    fails(["distill", str(d), "--out", "."], r"the teacher run folder .* itself", capsys, d.parent)
    fails(["distill", str(d), "--out", ".."], r"itself or a folder above it", capsys, d.parent)


@pytest.mark.parametrize("flag, value, pattern", [
    ("--epochs", "0", r"--epochs=0: expected an integer >= 1"),
    ("--batch-size", "-1", r"--batch-size=-1: expected an integer >= 1"),
    ("--lr", "nan", r"--lr=nan: expected a number in \(0\.0, inf\]"),
    ("--patience", "0", r"--patience=0"),
    ("--dagger-rounds", "-1", r"--dagger-rounds=-1"),
    ("--dagger-episodes", "0", r"--dagger-episodes=0"),
    ("--max-samples", "1", r"--max-samples=1: expected an integer >= 2"),
])
def test_distill_bad_numbers(flag, value, pattern, copy, capsys):
    d = copy()
    fails(["distill", str(d), flag, value], pattern, capsys, d.parent)


def test_distill_a_student_or_a_folder_without_actor(copy, capsys, tmp_path):
    d = copy()
    meta = json.loads((d / "actor_meta.json").read_text())
    meta.update(algo="distilled", method="fvfc-mtrl-pd", teacher_run="runs/teacher")
    (d / "actor_meta.json").write_text(json.dumps(meta))
    fails(["distill", str(d)], r"holds a distilled student, not an MTRL teacher: give the MTRL run folder "
          r"\(runs/teacher\)", capsys, d.parent)
    fails(["distill", str(tmp_path / "nope")], r"run folder .*nope does not exist", capsys, tmp_path)


def test_distill_json_is_the_only_stdout_and_out_is_resolved_against_the_run(copy, capsys, tmp_path, monkeypatch):
    d = copy()
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    capsys.readouterr()
    assert main(["distill", str(d), "--out", "stu", "--epochs", "1", "--batch-size", "64", "--patience", "1",
                 "--json"]) == 0
    out = capsys.readouterr().out
    summary = json.loads(out)  # nothing but the JSON (no torchrl INFO lines)
    assert Path(summary["student_dir"]) == d / "stu" and (d / "stu" / "actor.pt").exists()
    assert not (cwd / "stu").exists()
    assert "resolved against RUN_DIR" in build_parser()._subparsers._group_actions[0].choices["distill"].format_help()
    fails(["distill", str(d), "--out", "stu"], r"stu already exists and holds a student", capsys, d.parent)


# ------------------------------------------------------------------------------ physics --fits
@pytest.mark.parametrize("argv", [["--fits", "-0.02,-0.03"], ["--fits=-0.02,-0.03"]])
def test_negative_fit_lists_parse(argv):
    assert build_parser().parse_args(["physics", *argv]).fits == [-0.02, -0.03]
    assert build_parser().parse_args(["physics", "--fits", "-0.02", "--json"]).fits == [-0.02]


@pytest.mark.parametrize("value, pattern", [(",", r"expected at least one fit amount in mm"),
                                            ("a,b", r"expected comma-separated numbers \(mm\)")])
def test_bad_fit_lists(value, pattern, capsys):
    with pytest.raises(SystemExit) as e:
        main(["physics", f"--fits={value}"])
    assert e.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("fitrl physics: error: argument --fits:") and re.search(pattern, last)


class _Payload:
    """Unpickling this writes ``marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return exec, (f"open({self.marker!r}, 'w').write('ran')",)


# ------------------------------------------------------------------------------ argparse: one line, no usage block
@pytest.mark.parametrize("argv, pattern", [
    (["distill", "runs/x", "--seed", "abc"], r"argument --seed: invalid int value: 'abc'"),
    (["physics", "--fits="], r"argument --fits: '': expected at least one fit amount in mm"),
    (["evaluate", "--backend", "nosuch"], r"argument --backend: invalid choice: 'nosuch' \(choose from 'local', 'ray'\)"),
    (["train", "--resume"], r"argument --resume: expected one argument"),
    (["report"], r"the following arguments are required: run_dir"),
])
def test_argument_errors_are_one_line(argv, pattern, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1, err  # no usage block before the error
    assert lines[0].startswith(f"fitrl {argv[0]}: error: ") and re.search(pattern, lines[0]), lines[0]


def test_help_still_shows_the_usage(capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", "--help"])
    assert e.value.code == 0 and "usage: fitrl run" in capsys.readouterr().out


# ------------------------------------------------------------------------------ --config files that are not YAML
BAD_YAML = {
    "syntax": ("seed: 1\nphysics: [1, 2\njobs: 1\n", r"did not find expected ',' or '\]' .* \(line 3\)"),
    # a "billion laughs" file: 10^6 nodes from a few lines, past OmegaConf's alias-expansion cap
    "aliases": ("a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{n}: &{n} [{', '.join([f'*{p}'] * 10)}]\n" for p, n in zip("abcde", "bcdef")),
        r"YAML node expansion exceeds the configured limit of \d+: its anchors / aliases expand to too many "
        r"nodes \(line 1\)"),
    "binary": (b"\x80\x04 pickle", r"not UTF-8 text"),
    "list": ("- seed\n- jobs\n", r"expected a mapping of key: value lines, got a YAML list"),
}


@pytest.mark.parametrize("command", ["train", "run"])
@pytest.mark.parametrize("kind", list(BAD_YAML))
def test_config_files_that_are_not_yaml_mappings(command, kind, tmp_path, capsys, monkeypatch):
    text, pattern = BAD_YAML[kind]
    f = tmp_path / "bad.yaml"
    f.write_bytes(text if isinstance(text, bytes) else text.encode())
    monkeypatch.chdir(tmp_path)  # runs/ would appear here
    fails([command, "--config", str(f)], rf"config file {re.escape(str(f))}: {pattern}", capsys, tmp_path)


# ------------------------------------------------------------------------------ fitrl run: the run-config schema
@pytest.mark.parametrize("override, pattern", [
    ("evaluate.trails=5", r"unknown config key 'evaluate\.trails' \(from the overrides\); see configs/run/default\.yaml"),
    ("jobs=two", r"jobs='two': expected an integer >= 1"),
    ("baselines.dr.enabled=maybe", r"baselines\.dr\.enabled='maybe': expected true or false"),
    ("distill.lr=0", r"distill\.lr=0: expected a number in \(0\.0, inf\]"),
    ("evaluate.trials=0", r"evaluate\.trials=0: expected an integer >= 1"),
    ("evaluate.vision=photo", r"evaluate\.vision='photo': expected one of analytic, rendered, ground_truth"),
    ("evaluate.variation=fog", r"evaluate\.variation='fog': expected one of none, realistic, friction, "),
])
def test_run_config_errors(override, pattern, tmp_path, capsys):
    fails(["run", "--config", "quick", f"runs_dir={tmp_path}", override], pattern, capsys, tmp_path)
