"""The docstring examples (``>>>``) of every fitrl module run as doctests, one test per module.

Run in both tiers (``make test``, ``make test-all``): all of them together take seconds. An example
must really run; one that needs a file or a long run is marked ``# doctest: +SKIP`` in its line.
"""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import inspect
import pkgutil
import re

import pytest

import fitrl

MODULES = sorted(m.name for m in pkgutil.walk_packages(fitrl.__path__, "fitrl.") if m.name != "fitrl.__main__")
_PROMPT = re.compile(r"^\s*>>>", re.MULTILINE)
FLAGS = doctest.ELLIPSIS


def _source(name: str) -> str:
    spec = importlib.util.find_spec(name)
    with open(spec.origin, encoding="utf-8") as f:
        return f.read()


WITH_EXAMPLES = [m for m in MODULES if _PROMPT.search(_source(m))]


def _doctests(name: str) -> list[doctest.DocTest]:
    module = importlib.import_module(name)
    found = doctest.DocTestFinder().find(module, name)
    return sorted((t for t in found if t.examples), key=lambda t: (t.lineno or 0, t.name))


def test_the_modules_are_found():
    assert "fitrl.envs.peg_env" in MODULES and "fitrl.cli" in MODULES and "fitrl.__main__" not in MODULES
    assert len(WITH_EXAMPLES) >= 1


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_docstring_examples_run(name: str):
    tests = _doctests(name)
    # every `>>>` line of the source is an example the finder collected (none hides in a comment, a plain
    # string or the docstring of an object defined elsewhere, where it would silently never run)
    assert sum(len(t.examples) for t in tests) == len(_PROMPT.findall(_source(name))), name
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    report: list[str] = []
    for t in tests:
        runner.run(t, out=report.append)
    assert runner.failures == 0, "".join(report)
    assert runner.tries > 0


def test_a_wrong_example_fails():
    """The runner above does report a wrong output (the check cannot pass vacuously)."""

    def f() -> None:
        """
        >>> 1 + 1
        3
        """

    t = doctest.DocTestFinder().find(f, "f", globs={})[0]
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    runner.run(t, out=lambda s: None)
    assert (runner.failures, runner.tries) == (1, 1)
    assert inspect.getdoc(f).startswith(">>> 1 + 1")
