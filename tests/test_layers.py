"""The package layout is the pipeline: no import arrow from a lower layer to a higher one, no cycles.

Every import of a fitrl module counts, absolute (``import fitrl.…``, ``from fitrl.… import``) or relative
(``from . import x``, ``from ..envs import y``), at module level and inside functions (a lazy import is
still a dependency); only imports under ``if TYPE_CHECKING:`` are annotations and skipped.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "fitrl"

# low -> high; a module may import its own layer and the layers before it
LAYERS = ["common", "envs", "transforms", "models", "collectors", "losses", "episodes", "training", "evaluation",
          "distillation", "report", "pipeline", "cli"]
TOP_FILES = {"__init__.py", "__main__.py"}


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _package_of(path: Path, module: str) -> list[str]:
    """The package a module's relative imports resolve against (``fitrl.a`` for ``fitrl/a/b.py`` and
    for ``fitrl/a/__init__.py``)."""
    parts = module.split(".")
    return parts if path.name == "__init__.py" else parts[:-1]


def _is_fitrl_module(name: str) -> bool:
    rel = Path(*name.split(".")[1:]) if "." in name else Path()
    return (PKG / rel).is_dir() or (PKG / rel).with_suffix(".py").exists()


def _imports(path: Path, module: str | None = None) -> set[str]:
    """Modules of fitrl that ``path`` imports, absolute or relative (TYPE_CHECKING blocks excluded).

    ``from X import name`` counts ``X.name`` where that is a module or package of fitrl, else ``X``;
    a relative ``X`` (``from . import a``, ``from ..envs import b``) is resolved against the module's
    package first (``module``: the file's dotted name, default: from its place under fitrl/).
    """
    tree = ast.parse(path.read_text())
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            for sub in node.body:
                skip.update(id(n) for n in ast.walk(sub))
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "fitrl")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                pkg = _package_of(path, module or _module_name(path))
                if node.level > len(pkg):
                    raise ValueError(f"{path}: relative import beyond the top package (level {node.level})")
                base = pkg[:len(pkg) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "fitrl":
                continue
            subs = {f"{target}.{a.name}" for a in node.names if _is_fitrl_module(f"{target}.{a.name}")}
            out.update(subs)
            if len(subs) < len(node.names):  # some names are attributes of ``target`` itself
                out.add(target)
    return out


def _modules() -> dict[str, set[str]]:
    return {_module_name(p): _imports(p) for p in sorted(PKG.rglob("*.py"))}


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if len(parts) < 2 or parts[1] == "__main__":
        return None  # the top package (fitrl / fitrl.__main__) may import anything
    return LAYERS.index(parts[1])


def test_only_init_and_main_at_the_top():
    loose = sorted(p.name for p in PKG.glob("*.py") if p.name not in TOP_FILES)
    assert loose == [], f"modules at fitrl/'s top (move them into a layer package): {loose}"
    packages = sorted(p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists())
    assert packages == sorted(LAYERS), f"packages {packages} != layers {sorted(LAYERS)}"


def test_pyproject_lists_every_package():
    """The wheel ships exactly the packages under fitrl/ (a package missing from the list is left out)."""
    listed = tomllib.loads((PKG.parent / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    found = {_module_name(p.parent / "__init__.py") for p in PKG.rglob("__init__.py")}
    code = {n for n in listed if not n.startswith("fitrl.configs")}
    assert code == found, f"pyproject.toml packages: missing {sorted(found - code)}, stale {sorted(code - found)}"


@pytest.mark.parametrize("pkg", LAYERS)
def test_every_package_says_its_job(pkg):
    doc = ast.get_docstring(ast.parse((PKG / pkg / "__init__.py").read_text()))
    assert doc and len(doc.split()) >= 5, f"fitrl/{pkg}/__init__.py needs a docstring saying its job"


def test_no_import_from_a_higher_layer():
    bad = []
    for mod, deps in _modules().items():
        lo = _layer(mod)
        if lo is None:
            continue
        for dep in deps:
            hi = _layer(dep)
            if hi is not None and hi > lo:
                bad.append(f"{mod} ({LAYERS[lo]}) imports {dep} ({LAYERS[hi]})")
    assert not bad, "imports against the layer order:\n" + "\n".join(sorted(bad))


def test_common_imports_nothing_of_fitrl():
    mods = _modules()
    bad = {m: sorted(d for d in deps if d.split(".")[:2] != ["fitrl", "common"])
           for m, deps in mods.items() if m.startswith("fitrl.common")}
    bad = {m: d for m, d in bad.items() if d}
    assert not bad, bad


def test_no_import_cycles():
    mods = _modules()
    graph = {m: {d for d in deps if d in mods and d != m} for m, deps in mods.items()}
    # a package's __init__ re-exporting its own modules is not a cycle of behaviour: drop pkg -> child
    for m in graph:
        graph[m] = {d for d in graph[m] if not d.startswith(m + ".")}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                cycles.append(" -> ".join(stack[stack.index(d):] + [d]))
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_check_catches_a_violation(tmp_path):
    bad = tmp_path / "x.py"
    bad.write_text("from fitrl.cli import main\nif TYPE_CHECKING:\n    import fitrl.report.build\n")
    assert _imports(bad) == {"fitrl.cli"}
    assert _layer("fitrl.envs.peg_env") < _layer("fitrl.cli")


def test_relative_imports_are_resolved_against_the_package(tmp_path):
    f = tmp_path / "suite.py"
    f.write_text("from . import evaluate\nfrom ..envs import tasks\nfrom ..cli.run import main\n"
                 "from .. import report\nfrom .force_metrics import *\n"
                 "def lazy():\n    from ..distillation import trainer\n"
                 "if TYPE_CHECKING:\n    from ..pipeline import x\n")
    assert _imports(f, "fitrl.evaluation.suite") == {
        "fitrl.evaluation.evaluate", "fitrl.envs.tasks", "fitrl.cli.run", "fitrl.report",
        "fitrl.evaluation.force_metrics", "fitrl.distillation.trainer"}
    init = tmp_path / "__init__.py"
    init.write_text("from .evaluate import evaluate_method\nfrom ..cli import run\n")
    assert _imports(init, "fitrl.evaluation") == {"fitrl.evaluation.evaluate", "fitrl.cli.run"}
    # a relative import of a higher layer is caught like an absolute one
    assert _layer("fitrl.distillation.trainer") > _layer("fitrl.evaluation.suite")


def test_a_relative_import_above_the_top_package_is_an_error(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("from .... import y\n")
    with pytest.raises(ValueError, match="beyond the top package"):
        _imports(f, "fitrl.envs.x")
