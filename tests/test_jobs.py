"""fitrl.common.jobs: the DAG runner behind ``fitrl run`` with ``jobs >= 2``.

Each job here is a short Python process that writes its start and end times; the tests read them back.
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

import pytest

from fitrl.common import jobs as J
from fitrl.common.jobs import Job, JobsFailed, clamp_parallel, last_progress_line, run_jobs

STAMP = ("import json, sys, time; t0 = time.time(); time.sleep(float(sys.argv[2])); "
         "json.dump({'start': t0, 'end': time.time()}, open(sys.argv[1], 'w')); print('finished', sys.argv[1])")


def _sleep_job(d: Path, name: str, seconds: float, deps=()) -> Job:
    return Job(name, (sys.executable, "-c", STAMP, str(d / f"{name}.json"), str(seconds)), tuple(deps), d / f"{name}.log")


def _times(d: Path, name: str) -> tuple[float, float]:
    t = json.loads((d / f"{name}.json").read_text())
    return t["start"], t["end"]


@pytest.fixture
def two_cores(monkeypatch):
    monkeypatch.setattr(J, "usable_cores", lambda: 2)


def test_dependencies_run_first_and_logs_are_separate(tmp_path, two_cores):
    jobs = [_sleep_job(tmp_path, "c", 0.1, deps=("a", "b")), _sleep_job(tmp_path, "a", 0.3),
            _sleep_job(tmp_path, "b", 0.1)]
    seen = []
    res = run_jobs(jobs, 2, echo=lambda m: None, progress=False, poll_s=0.02, on_finish=lambda r: seen.append(r.name))
    assert {n: r.status for n, r in res.items()} == {"a": "done", "b": "done", "c": "done"}
    assert _times(tmp_path, "c")[0] >= max(_times(tmp_path, "a")[1], _times(tmp_path, "b")[1])
    assert seen[-1] == "c" and sorted(seen) == ["a", "b", "c"]
    for n in "abc":  # each job's output in its own log
        assert f"finished {tmp_path / f'{n}.json'}" in (tmp_path / f"{n}.log").read_text()
        assert res[n].returncode == 0 and res[n].seconds > 0


def test_two_jobs_run_at_once_and_never_more(tmp_path, two_cores):
    jobs = [_sleep_job(tmp_path, f"s{i}", 0.6) for i in range(4)]
    run_jobs(jobs, 2, echo=lambda m: None, progress=False, poll_s=0.02)
    spans = [_times(tmp_path, f"s{i}") for i in range(4)]
    events = sorted([(s, 1) for s, _ in spans] + [(e, -1) for _, e in spans], key=lambda x: (x[0], x[1]))
    live, most = 0, 0
    for _, step in events:
        live += step
        most = max(most, live)
    assert most == 2  # two jobs overlapped (run in parallel), and never three


def test_a_failure_skips_its_dependents_and_names_its_log(tmp_path, two_cores):
    bad = Job("bad", (sys.executable, "-c", "import sys; print('boom', file=sys.stderr); sys.exit(3)"),
              log=tmp_path / "bad.log")
    jobs = [bad, _sleep_job(tmp_path, "after", 0.0, deps=("bad",)),
            _sleep_job(tmp_path, "after2", 0.0, deps=("after",)), _sleep_job(tmp_path, "other", 0.3)]
    lines = []
    with pytest.raises(JobsFailed) as e:
        run_jobs(jobs, 2, echo=lines.append, progress=False, poll_s=0.02)
    msg = str(e.value)
    assert "'bad' failed (exit 3)" in msg and str(tmp_path / "bad.log") in msg and "after, after2" in msg
    st = {n: r.status for n, r in e.value.results.items()}
    assert st == {"bad": "failed", "after": "skipped", "after2": "skipped", "other": "done"}
    assert (tmp_path / "other.json").exists() and not (tmp_path / "after.json").exists()
    assert "boom" in (tmp_path / "bad.log").read_text()
    assert any(m.startswith("FAILED bad") for m in lines)


def test_a_program_that_cannot_start_is_a_failed_job(tmp_path, two_cores):
    with pytest.raises(JobsFailed, match="'x' failed .did not start.; its log: .*x.log"):
        run_jobs([Job("x", ("/nonexistent/program",), log=tmp_path / "x.log")], 1, echo=lambda m: None,
                 progress=False)


def test_more_jobs_than_cores_is_clamped_with_a_message():
    said = []
    assert clamp_parallel(5, said.append, cores=2) == 2
    assert said == ["max_parallel=5 > 2 usable cores: running at most 2 jobs at once"]
    said.clear()
    assert clamp_parallel(2, said.append, cores=2) == 2 and said == []
    assert clamp_parallel(3, said.append, cores=1, name="jobs") == 1
    assert said == ["jobs=3 > 1 usable core: running at most 1 job at once"]


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_max_parallel_below_one_or_not_an_int_is_an_error(bad, tmp_path):
    with pytest.raises(ValueError, match=f"max_parallel={bad!r}: expected an integer >= 1"):
        run_jobs([_sleep_job(tmp_path, "a", 0.0)], bad, echo=lambda m: None, progress=False)


def test_bad_job_lists_are_errors(tmp_path):
    a, b = _sleep_job(tmp_path, "a", 0, deps=("b",)), _sleep_job(tmp_path, "b", 0, deps=("a",))
    with pytest.raises(ValueError, match="cycle: a -> b -> a"):
        run_jobs([a, b], 1, echo=lambda m: None, progress=False)
    with pytest.raises(ValueError, match="unknown job"):
        run_jobs([_sleep_job(tmp_path, "a", 0, deps=("zz",))], 1, echo=lambda m: None, progress=False)
    with pytest.raises(ValueError, match="unique"):
        run_jobs([_sleep_job(tmp_path, "a", 0), _sleep_job(tmp_path, "a", 0)], 1, echo=lambda m: None, progress=False)


def test_done_jobs_are_not_run_but_satisfy_dependencies(tmp_path):
    res = run_jobs([_sleep_job(tmp_path, "b", 0.0, deps=("a",))], 1, done=["a"], echo=lambda m: None, progress=False)
    assert res["b"].status == "done" and "a" not in res and not (tmp_path / "a.json").exists()


def test_jobs_get_one_thread_each(tmp_path):
    probe = "import os; print(os.environ['OMP_NUM_THREADS'], os.environ['MKL_NUM_THREADS'], os.environ['X'])"
    run_jobs([Job("t", (sys.executable, "-c", probe), log=tmp_path / "t.log", env={"X": "x"})], 1,
             echo=lambda m: None, progress=False)
    assert (tmp_path / "t.log").read_text().splitlines()[-1] == "1 1 x"


def test_progress_shows_each_running_job_with_its_last_log_line(tmp_path, two_cores):
    bar = ("import sys, time\nfor i in range(3):\n    sys.stderr.write(f'\\rstep {i}/3'); sys.stderr.flush()\n"
           "time.sleep(1.0)\n")
    lines = []
    run_jobs([Job(n, (sys.executable, "-c", bar), log=tmp_path / f"{n}.log") for n in ("p1", "p2")], 2,
             echo=lines.append, progress=False, poll_s=0.05, heartbeat_s=0.3)
    beats = [m for m in lines if m.startswith("  running")]
    for n in ("p1", "p2"):
        assert any(n in m and m.endswith("step 2/3") for m in beats), beats
    assert last_progress_line(tmp_path / "p1.log") == "step 2/3"
    assert last_progress_line(tmp_path / "missing.log") == ""
    (tmp_path / "new.log").write_text(f"{J.HEADER}new 2026-01-01 00:00:00: python -c ...\n")
    assert last_progress_line(tmp_path / "new.log") == ""  # started, nothing printed yet


def test_terminal_progress_has_a_line_per_running_job(tmp_path, two_cores):
    import io

    bar = "import sys, time; sys.stderr.write('\\rloss 0.5'); sys.stderr.flush(); time.sleep(0.8)"
    out = io.StringIO()
    run_jobs([Job(n, (sys.executable, "-c", bar), log=tmp_path / f"{n}.log") for n in ("q1", "q2")], 2,
             echo=lambda m: None, progress=True, stream=out, poll_s=0.05)
    text = re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", out.getvalue())
    for n in ("q1", "q2"):
        assert any(n in seg and seg.rstrip().endswith("loss 0.5") for seg in text.split("\r")), text[-500:]
    assert "jobs: 100%" in text and "done   q1" in text


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_jobs_end_when_the_runner_is_killed(tmp_path):
    """A runner killed with SIGKILL leaves no job running (a restart must not meet an orphan)."""
    import os
    import signal
    import subprocess

    script = (f"import sys; sys.path.insert(0, {str(Path(J.__file__).parents[2])!r}); "
              "from fitrl.common.jobs import Job, run_jobs; "
              f"run_jobs([Job('long', (sys.executable, '-c', 'import os, time; print(os.getpid(), flush=True); "
              f"time.sleep(60)'), log=__import__('pathlib').Path({str(tmp_path / 'long.log')!r}))], 1, "
              "echo=lambda m: None, progress=False)")
    runner = subprocess.Popen([sys.executable, "-c", script])
    log = tmp_path / "long.log"
    deadline = time.time() + 120  # a generous wait for the job to start, not a speed bound
    while time.time() < deadline and not (log.exists() and len(log.read_text().splitlines()) >= 2):
        time.sleep(0.1)
    pid = int(log.read_text().splitlines()[1])
    runner.send_signal(signal.SIGKILL)
    runner.wait()
    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        os.kill(pid, signal.SIGKILL)
        pytest.fail("the job outlived its runner")
