"""The docs site (``make docs``): mkdocs.yml, the project's markdown under docs/ and the API reference
(docs/api/, one page per package, rendered from the docstrings by mkdocstrings).

The strict builds are slow (``make test-all``); the page-per-package check is fast (``make test``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
API = REPO / "docs" / "api"


def _packages() -> list[str]:
    """fitrl's top-level packages (``fitrl.<name>``), as tests/test_layers.py sees them."""
    return sorted(p.parent.name for p in (REPO / "fitrl").glob("*/__init__.py"))


def _nav_files(nav) -> list[str]:
    out: list[str] = []
    for entry in nav:
        value = next(iter(entry.values())) if isinstance(entry, dict) else entry
        out += _nav_files(value) if isinstance(value, list) else [value]
    return out


def _mkdocs_config() -> dict:
    # mkdocs.yml has no custom YAML tags, so the safe loader reads it
    return yaml.safe_load((REPO / "mkdocs.yml").read_text())


def _build(config: Path, site: Path) -> subprocess.CompletedProcess:
    pytest.importorskip("mkdocstrings", reason="the docs extra: pip install -e '.[docs]' (make install has it)")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config), "-d", str(site)],
                          cwd=config.parent, env=env, capture_output=True, text=True, timeout=600)


def test_every_package_has_an_api_page_in_the_nav():
    nav = _nav_files(_mkdocs_config()["nav"])
    for pkg in _packages():
        page = API / f"{pkg}.md"
        assert page.is_file(), f"docs/api/{pkg}.md is missing: one API page per package"
        assert f"::: fitrl.{pkg}" in page.read_text(), page
        assert f"api/{pkg}.md" in nav, f"mkdocs.yml nav lacks api/{pkg}.md"
    for page in API.glob("*.md"):  # and no page for a package that is gone
        assert page.stem == "index" or page.stem in _packages(), f"{page} documents no package of fitrl/"
    docs = sorted(str(p.relative_to(REPO / "docs")) for p in (REPO / "docs").rglob("*.md"))
    assert sorted(nav) == docs  # every markdown page is in the nav, and the nav names no missing page


@pytest.mark.slow
def test_the_site_builds_strictly(tmp_path):
    """``mkdocs build --strict`` (what ``make docs`` runs): no warning from mkdocs, griffe or autorefs."""
    site = tmp_path / "site"
    r = _build(REPO / "mkdocs.yml", site)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "WARNING" not in r.stderr, r.stderr
    html = (site / "api" / "envs" / "index.html").read_text()
    assert 'id="fitrl.envs.peg_env.PegInHoleEnv"' in html  # the docstrings were rendered, not just the page
    assert (site / "index.html").is_file() and (site / "method" / "index.html").is_file()


@pytest.mark.slow
@pytest.mark.parametrize("page, refused", [
    ("[gone](missing.md)", "missing.md"),                                      # a link to a missing page
    ("::: fitrl.common.no_such_module", "fitrl.common.no_such_module"),         # an object that does not exist
    ("[the env][fitrl.envs.no_such_env]", "fitrl.envs.no_such_env"),            # a cross-reference to nothing
])
def test_a_broken_reference_fails_the_strict_build(tmp_path, page, refused):
    """The site's own settings over a one-page site holding one broken reference."""
    cfg = _mkdocs_config()
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "index.md").write_text(f"# x\n\n::: fitrl.common.validate\n\n{page}\n")
    cfg.update(docs_dir="docs", nav=[{"Home": "index.md"}])
    cfg["plugins"][-1]["mkdocstrings"]["handlers"]["python"]["paths"] = [str(REPO)]
    (tmp_path / "mkdocs.yml").write_text(yaml.safe_dump(cfg))
    r = _build(tmp_path / "mkdocs.yml", tmp_path / "site")
    assert r.returncode != 0 and refused in r.stderr, r.stderr
