"""benchmarks/ as a reader finds it: packages by kind, run as modules, one result per script and setting.

Every ``benchmarks/**/*.py`` imports its siblings as packages (no ``sys.path`` edits) and imports as
``benchmarks.<kind>.<name>``; every result JSON under ``benchmarks/results/`` has a ``provenance`` block;
no result is a commit-tagged copy (older results live in git history); ``benchmarks/README.md`` names
every script by its module command.
"""

from __future__ import annotations

import importlib
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
KINDS = ("perf", "reproduce", "studies", "tools")
SOURCES = sorted(BENCH.rglob("*.py"))
SCRIPTS = sorted(p for p in SOURCES if p.name != "__init__.py")
RESULT_FILES = sorted((BENCH / "results").glob("*.json"))
#: modules that are helpers of the others, not scripts with a command line
HELPERS = {"benchmarks.perf.ab"}


def _module(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts)


def test_scripts_live_in_the_four_kind_packages():
    assert SCRIPTS, "no benchmark scripts found"
    for kind in KINDS:
        assert (BENCH / kind / "__init__.py").is_file(), kind
    assert (BENCH / "__init__.py").is_file()
    stray = [str(p.relative_to(ROOT)) for p in SCRIPTS if p.parent.name not in KINDS or p.parent.parent != BENCH]
    assert not stray, f"scripts outside benchmarks/<kind>/ ({', '.join(KINDS)}): {stray}"


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(BENCH)))
def test_no_sys_path_edits(path):
    assert "sys.path" not in path.read_text(), f"{path.relative_to(ROOT)}: import siblings as packages"


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: str(p.relative_to(BENCH)))
def test_every_script_imports_as_a_module(path):
    mod = importlib.import_module(_module(path))
    if mod.__name__ not in HELPERS:
        assert callable(getattr(mod, "main", None)), f"{mod.__name__}: no main() for python -m"


@pytest.mark.parametrize("path", RESULT_FILES, ids=lambda p: p.name)
def test_every_result_has_provenance(path):
    result = json.loads(path.read_text())
    prov = result.get("provenance") if isinstance(result, dict) else None
    assert isinstance(prov, dict), f"{path.name}: no provenance block"
    assert {"command", "commit", "date"} <= set(prov), f"{path.name}: provenance lacks command/commit/date"
    if prov.get("reconstructed"):  # written before the provenance writer: filled from git history
        assert re.fullmatch(r"[0-9a-f]{40}", prov["commit"]) and prov.get("note"), path.name
    else:
        assert prov["command"], f"{path.name}: empty command"


def test_no_commit_tagged_copies():
    """``bench_all_77cdd30.json`` beside ``bench_all.json``: the older copy belongs to git history."""
    tagged = [p.name for p in RESULT_FILES if re.search(r"_[0-9a-f]{7}\.json$", p.name)]
    assert not tagged, f"commit-tagged result copies (git history keeps them): {tagged}"


def test_readme_names_every_script_by_its_module_command():
    readme = (BENCH / "README.md").read_text()
    missing = [m for m in map(_module, SCRIPTS) if m not in HELPERS and f"python -m {m}" not in readme]
    assert not missing, f"benchmarks/README.md lacks: {missing}"
