"""Provenance of a result file: which command, at which commit, when, on how many cores.

The project's rule: every number in ``README.md`` or ``docs/`` comes from a JSON under
``benchmarks/results/`` that a committed script wrote, and that JSON says how it was made. A script
builds its result dict as before and hands it to :func:`write_result`, which adds a ``"provenance"``
block and writes the file atomically (a kill mid-write never leaves half a file)::

    {"command": "python -m benchmarks.perf.env --sizes 1,8", "commit": "<40 hex>[-dirty]",
     "date": "2026-12-16T09:30:00+00:00", "cores": {"total": 2, "usable": 2},
     "python": "3.12.3", "torch": "2.13.0", "torchrl": "...", "mujoco": "..."}

``commit`` is ``git rev-parse HEAD`` of the checkout this file lives in, with ``-dirty`` appended when
``git status --porcelain`` lists anything (modified, staged or untracked files) other than untracked
result files under ``benchmarks/results/`` (a sibling benchmark's fresh output is not a code change),
and ``None`` outside a git checkout (or without git). ``cores.total`` is ``os.cpu_count()``, ``cores.usable`` the CPUs this
process may run on (``os.sched_getaffinity``). Package versions come from the installed metadata
(``importlib.metadata``), so nothing heavy is imported; ``None`` where a package is not installed.

Only the standard library and its sibling :mod:`fitrl.common.io` are imported (no torch, nothing else
of fitrl).

Examples:
    >>> import json, tempfile, pathlib
    >>> from fitrl.common.provenance import provenance, write_result
    >>> sorted(provenance(["scripts/x.py", "--n", "a b"]))[:4]
    ['command', 'commit', 'cores', 'date']
    >>> provenance(["scripts/x.py", "--n", "a b"])["command"]
    "python scripts/x.py --n 'a b'"
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "results" / "x.json"
    >>> res = {"steps_per_s": 1234.5}
    >>> write_result(p, res, argv=["benchmarks/x.py"]) == p
    True
    >>> sorted(json.loads(p.read_text()))        # the result's keys, plus "provenance"
    ['provenance', 'steps_per_s']
    >>> "provenance" in res                      # added in place, so the caller can print the same dict
    True

A benchmark script ends with ``write_and_print(args.result, out)``: the file (unless ``--result -``)
and the same JSON, provenance included, on stdout.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import re
import shlex
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any, Sequence

from fitrl.common.io import (
    json_safe,
    write_json_atomic,
)

__all__ = ["REPO_ROOT", "add_provenance", "git_commit", "provenance", "relative_paths", "write_and_print",
           "write_result"]

#: the checkout this package lives in (``fitrl/common/provenance.py`` -> its grandparent's parent)
REPO_ROOT = Path(__file__).resolve().parents[2]

_PACKAGES = ("torch", "torchrl", "mujoco")


def _git(*args: str, cwd: Path) -> str | None:
    """stdout of ``git args`` in ``cwd`` (stripped), ``None`` if git fails or is missing.

    ``--no-optional-locks``: ``git status`` must not take the index lock (it would otherwise refresh
    the index on the side, which collides with a concurrent ``git`` in the same checkout)."""
    try:
        r = subprocess.run(["git", "--no-optional-locks", *args], cwd=cwd, capture_output=True, text=True,
                           timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def git_commit(root: str | os.PathLike | None = None) -> str | None:
    """``git rev-parse HEAD`` of ``root`` (default: this checkout), ``+ "-dirty"`` if
    ``git status --porcelain`` is non-empty; ``None`` if ``root`` is not in a git checkout."""
    root = Path(root) if root is not None else REPO_ROOT
    sha = _git("rev-parse", "HEAD", cwd=root)
    if not sha:
        return None
    status = _git("status", "--porcelain", "--untracked-files=all", cwd=root)
    changes = [ln for ln in (status or "").splitlines() if not _is_new_result(ln)]
    return sha + "-dirty" if changes else sha  # status None (git failed): report the sha alone


#: untracked files here are other benchmarks' fresh results, not code: they leave a commit clean
RESULTS_DIR = "benchmarks/results/"


def _is_new_result(porcelain_line: str) -> bool:
    """``?? benchmarks/results/<file>.json``: an untracked result file (``git status --porcelain``).

    Examples:
        >>> _is_new_result("?? benchmarks/results/seeds_default.json"), _is_new_result(" M fitrl/envs/peg_env.py")
        (True, False)
    """
    return (porcelain_line.startswith("?? ") and porcelain_line[3:].startswith(RESULTS_DIR)
            and porcelain_line.endswith(".json") and "/" not in porcelain_line[3 + len(RESULTS_DIR):])


def _module(script: Path) -> str | None:
    """``benchmarks.perf.env`` for ``benchmarks/perf/env.py`` (relative to the checkout) when every folder
    on the way is a package (has ``__init__.py``), so the script runs as ``python -m``; else ``None``."""
    parts = script.with_suffix("").parts
    if not parts or any(not (REPO_ROOT.joinpath(*parts[:i]) / "__init__.py").is_file() for i in range(1, len(parts))):
        return None
    return ".".join(parts[:-1] if parts[-1] == "__main__" else parts) if len(parts) > 1 else None


def _command(argv: Sequence[str]) -> str:
    """Shell-quoted command line, pasteable from the repo root: a script (``*.py``) inside the checkout
    is written ``python -m <module>`` when it lies in a package (``python -m benchmarks.perf.env``), else
    ``python <path relative to the checkout>``; absolute paths among the arguments become relative
    (:func:`relative_paths`)."""
    argv = [str(a) for a in argv]
    if argv and argv[0].endswith(".py"):
        script = Path(argv[0])
        module = None
        try:
            script = script.resolve().relative_to(REPO_ROOT)
            module = _module(script)
        except (OSError, ValueError):
            pass
        argv = ["python", *(["-m", module] if module else [str(script)]), *argv[1:]]
    return relative_paths(shlex.join(argv))


#: an absolute path inside a string: "/" not preceded by a word character, ".", ":", "/", "~" or "-"
_ABS_PATH = re.compile(r"(?<![\w.:/~-])/[^\s\"'`,;:()\[\]{}<>=|]+")


def _relative(match: re.Match, root: Path) -> str:
    token = match.group(0)
    top = token.split("/")[1]
    if not top or not Path("/", top).is_dir():  # "/s" in "steps /s" is no path: its top folder must exist
        return token
    return os.path.relpath(token, root)


def relative_paths(obj: Any, root: str | os.PathLike | None = None) -> Any:
    """``obj`` (str, or dicts / lists / tuples of them, keys included) with every absolute path rewritten
    relative to ``root`` (default: this checkout), ``..`` where it lies outside: a result never carries
    the absolute paths of the machine that wrote it. An absolute path is a ``/``-token whose top folder
    exists here (``/work``, ``/tmp``, ...); other strings are returned unchanged.

    >>> relative_paths({"run": "/tmp/x/runs/a", "cmd": "--out /tmp/y.json --rate 3 m/s"}, root="/tmp/x")
    {'run': 'runs/a', 'cmd': '--out ../y.json --rate 3 m/s'}
    """
    base = Path(root) if root is not None else REPO_ROOT
    if isinstance(obj, str):
        return _ABS_PATH.sub(lambda m: _relative(m, base), obj) if "/" in obj else obj
    if isinstance(obj, dict):
        return {relative_paths(k, base): relative_paths(v, base) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(relative_paths(v, base) for v in obj)
    return obj


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _usable_cores() -> int | None:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on every platform (macOS, Windows)
        return os.cpu_count()


def provenance(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """How a result is being made: command line, git commit, UTC date, cores, Python and package versions.

    ``argv`` defaults to ``sys.argv``."""
    return {
        "command": _command(sys.argv if argv is None else argv),
        "commit": git_commit(),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "cores": {"total": os.cpu_count(), "usable": _usable_cores()},
        "python": platform.python_version(),
        **{name: _version(name) for name in _PACKAGES},
    }


def add_provenance(result: dict, argv: Sequence[str] | None = None) -> dict:
    """Set ``result["provenance"] = provenance(argv)`` and rewrite absolute paths in ``result`` relative to
    the checkout (:func:`relative_paths`), in place; returns ``result``: for a script that prints its
    result without writing a file."""
    result["provenance"] = provenance(argv)
    portable = relative_paths(result)
    result.clear()
    result.update(portable)
    return result


def write_result(path: str | os.PathLike, result: dict, argv: Sequence[str] | None = None) -> Path:
    """Add ``"provenance"`` to ``result`` (in place, replacing any earlier one; absolute paths made
    relative, :func:`add_provenance`) and write it as strict JSON (NaN/Inf -> ``null``) atomically to
    ``path``, creating its folder; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    add_provenance(result, argv)
    return write_json_atomic(path, result)


def write_and_print(path: str | os.PathLike | None, result: dict, indent: int | None = 1,
                    argv: Sequence[str] | None = None) -> Path | None:
    """What a benchmark script ends with: :func:`write_result` to ``path`` (``None`` or ``"-"``: no file,
    only the provenance is added), then print ``result`` as strict JSON on stdout (the one stdout line
    or block the script prints). Returns the path written, or ``None``."""
    if path is None or str(path) == "-":
        add_provenance(result, argv)
        out = None
    else:
        out = write_result(path, result, argv)
    print(json.dumps(json_safe(result), indent=indent, default=float, allow_nan=False), flush=True)
    return out
