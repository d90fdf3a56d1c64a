"""The repository is self-contained: nothing cites a file outside it, no result records a local path.

Two checks:

* every source, config and doc file (``fitrl/``, ``configs/``, ``docs/``, ``examples/``,
  ``benchmarks/``: ``*.py``, ``*.md``, ``*.yaml``, ``*.yml``; and ``README.md``) cites only what a
  clone or a ``pip install`` has. The method and the simulator facts are in ``docs/method.md`` and
  ``docs/simulator.md``; the paper is cited by section and equation number. Named here as outside
  files: the build notes ``METHOD.md``, ``SIMULATOR.md``, ``ARCHITECTURE.md``, ``TORCHRL.md``,
  ``LEARNING.md``, ``RAY.md``, ``CALIBRATION-SOURCES.md`` and any ``../shared`` path;
* no JSON under ``benchmarks/results/`` holds an absolute filesystem path (``/work/…``, ``/tmp/…``,
  ``/home/…``, …) in any key or string value, a command line included: a result names run folders
  and files relative to the repository.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCANNED_DIRS = ("fitrl", "configs", "docs", "examples", "benchmarks")
SCANNED_SUFFIXES = (".py", ".md", ".yaml", ".yml")
SCANNED_FILES = ("README.md",)
RESULTS = ROOT / "benchmarks" / "results"

#: Outside files by name (upper case, as the build notes are spelled; ``docs/simulator.md`` is not one).
OUTSIDE_FILE = re.compile(
    r"(?<![A-Za-z0-9_/-])(?:[\w./-]*/)?"
    r"(?:METHOD|SIMULATOR|ARCHITECTURE|TORCHRL|LEARNING|RAY|CALIBRATION-SOURCES)\.md\b"
    r"|\.\./shared\b|/work/shared\b"
)
#: An absolute path under a directory a local machine has, not part of a longer token such as ``N/mm``.
ABSOLUTE_PATH = re.compile(
    r"(?<![A-Za-z0-9_.~-])/(?:work|tmp|root|home|Users|mnt|var|opt|srv|scratch|data|private)/"
)


def scanned_files() -> list[Path]:
    """Every file the citation check reads, sorted (repository-relative order)."""
    files = [ROOT / name for name in SCANNED_FILES if (ROOT / name).is_file()]
    for d in SCANNED_DIRS:
        base = ROOT / d
        if base.is_dir():
            files += [p for p in base.rglob("*") if p.is_file() and p.suffix in SCANNED_SUFFIXES
                      and "__pycache__" not in p.parts]
    return sorted(files)


def outside_citations(text: str) -> list[tuple[int, str]]:
    """``(line number, match)`` for every citation of an outside file in ``text``."""
    return [(i, m.group(0)) for i, line in enumerate(text.splitlines(), 1) for m in OUTSIDE_FILE.finditer(line)]


def json_strings(node, path: str = "$"):
    """Yield ``(json path, string)`` for every key and string value of a parsed JSON document."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield f"{path}.{k} (key)", str(k)
            yield from json_strings(v, f"{path}.{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from json_strings(v, f"{path}[{i}]")
    elif isinstance(node, str):
        yield path, node


def absolute_paths(doc) -> list[tuple[str, str]]:
    """``(json path, string)`` for every string of ``doc`` that contains an absolute local path."""
    return [(p, s) for p, s in json_strings(doc) if ABSOLUTE_PATH.search(s)]


def test_detectors_catch_what_they_must_and_pass_what_they_may():
    bad = ("see ../shared/METHOD.md", "METHOD.md §3", "(SIMULATOR.md, 'Contact')", "``../shared/RAY.md``",
           "LEARNING.md: the full box", "as ARCHITECTURE.md asks", "TORCHRL.md", "CALIBRATION-SOURCES.md",
           "/work/shared/paper/fvfc-mtrl-pd.txt")
    for s in bad:
        assert outside_citations(s), s
    good = ("docs/method.md §3.4", 'docs/simulator.md, "Contact parameters"', "docs/ray.md", "docs/learning.md",
            "paper §3.2, Eq. 15", "README.md", "XRAY.md is not cited", "array.md")
    for s in good:
        assert not outside_citations(s), s
    doc = {"provenance": {"command": "python -m x --run /work/runs/seed0/student"}, "runs": ["runs/a"],
           "/tmp/key": 1, "unit": "N/mm", "rate": "70.94 N/mm", "m": "m/s"}
    found = {p for p, _ in absolute_paths(doc)}
    assert found == {"$.provenance.command", "$./tmp/key (key)"}, found


def test_nothing_cites_a_file_outside_the_repository():
    files = scanned_files()
    assert any(p.name == "method.md" for p in files) and any(p.name == "simulator.md" for p in files)
    problems = [f"{p.relative_to(ROOT)}:{line}: {hit}"
                for p in files for line, hit in outside_citations(p.read_text(encoding="utf-8", errors="replace"))]
    assert not problems, ("cite docs/method.md / docs/simulator.md sections or the paper instead:\n"
                          + "\n".join(problems))


def test_the_docs_that_code_cites_exist():
    for name in ("method.md", "simulator.md", "learning.md", "ray.md", "episode_geometry.md", "performance.md"):
        assert (ROOT / "docs" / name).is_file(), name


#: ``docs/<page>.md, "Section"`` or ``docs/<page>.md ("Section")``, one or more quoted section names.
SECTION_CITE = re.compile(r'docs/([\w-]+)\.md`?(?:,\s*|\s*\(\s*)((?:"[^"]+"(?:,\s*)?)+)')


def section_citations(text: str) -> list[tuple[str, str]]:
    """``(page, section name)`` for every quoted-section citation of a doc page in ``text``."""
    return [(m.group(1), " ".join(name.split())) for m in SECTION_CITE.finditer(text)
            for name in re.findall(r'"([^"]+)"', m.group(2))]


def test_cited_doc_sections_exist():
    """Every ``docs/<page>.md, "Section"`` cited in the scanned files starts a heading of that page."""
    assert section_citations('docs/simulator.md, "A", "B c"; docs/x.md ("D")') == [
        ("simulator", "A"), ("simulator", "B c"), ("x", "D")]
    missing, cited = [], 0
    for p in scanned_files():
        for page, name in section_citations(p.read_text(encoding="utf-8", errors="replace")):
            cited += 1
            doc = ROOT / "docs" / f"{page}.md"
            heads = ([line.lstrip("#").strip() for line in doc.read_text(encoding="utf-8").splitlines()
                      if line.startswith("#")] if doc.is_file() else [])
            if not any(h.startswith(name) for h in heads):
                missing.append(f"{p.relative_to(ROOT)}: docs/{page}.md, {name!r}")
    assert cited >= 10, cited  # the code does cite sections this way
    assert not missing, "no such section:\n" + "\n".join(missing)


def test_method_sections_cited_by_code_exist():
    """Every ``docs/method.md §N[.M]`` cited anywhere in the scanned files is a heading of docs/method.md."""
    headings = {m.group(1) for m in re.finditer(r"^#{2,3} (\d+(?:\.\d+)?)\.? ",
                                                (ROOT / "docs" / "method.md").read_text(encoding="utf-8"), re.M)}
    cite = re.compile(r"docs/method\.md`?,?\s+§(\d+(?:\.\d+)?)(?:[–-](\d+(?:\.\d+)?))?")
    missing = []
    for p in scanned_files():
        for m in cite.finditer(p.read_text(encoding="utf-8", errors="replace")):
            for sec in filter(None, m.groups()):
                if sec not in headings:
                    missing.append(f"{p.relative_to(ROOT)}: §{sec}")
    assert not missing, "docs/method.md has no such section:\n" + "\n".join(missing)


def test_results_hold_no_absolute_paths():
    results = sorted(RESULTS.glob("*.json"))
    assert results
    problems = [f"{f.name}: {p} = {s[:120]!r}" for f in results
                for p, s in absolute_paths(json.loads(f.read_text(encoding="utf-8")))[:3]]
    assert not problems, "absolute paths in results (record them relative to the repository):\n" + "\n".join(problems)


def test_docs_show_no_local_paths():
    """README.md and docs/*.md show commands and run folders relative to the repository, not /work/… paths."""
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    problems = [f"{p.relative_to(ROOT).as_posix()}:{i}" for p in docs if p.is_file()
                for i, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1)
                if ABSOLUTE_PATH.search(line)]
    assert not problems, "absolute local paths in docs:\n" + "\n".join(problems)
