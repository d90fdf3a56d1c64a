"""A non-editable install finds its configs (shipped in the wheel) from any directory; ``python -m fitrl`` works."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Hide the editable install of this checkout so only the wheel's copy of fitrl can be imported.
_ISOLATE = (
    "import sys; sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f).lower()]; "
    "sys.path[:] = [p for p in sys.path if p and '__editable__' not in p and p != {root!r}]; "
    "sys.path.insert(0, {target!r}); "
)


@pytest.fixture(scope="module")
def wheel_install(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out),
                    str(ROOT)], check=True, capture_output=True)
    whl = next(out.glob("fitrl-*.whl"))
    target = tmp_path_factory.mktemp("site")
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(whl)],
                   check=True, capture_output=True)
    return target


def _run_isolated(target: Path, code: str, cwd: Path) -> subprocess.CompletedProcess:
    prog = _ISOLATE.format(root=str(ROOT), target=str(target)) + code
    return subprocess.run([sys.executable, "-c", prog], cwd=cwd, capture_output=True, text=True, timeout=120)


def test_wheel_ships_every_config(wheel_install):
    shipped = sorted(p.relative_to(wheel_install / "fitrl" / "configs").as_posix()
                     for p in (wheel_install / "fitrl" / "configs").rglob("*.yaml"))
    in_repo = sorted(p.relative_to(ROOT / "configs").as_posix() for p in (ROOT / "configs").rglob("*.yaml"))
    assert shipped == in_repo


def test_installed_package_loads_named_configs_from_anywhere(wheel_install, tmp_path):
    code = ("import fitrl, fitrl.training.config as c; "
            "assert fitrl.__file__.startswith({t!r}), fitrl.__file__; "
            "print(c.config_dir()); cfg = c.load_config('quick'); print(cfg.total_steps); "
            "from fitrl.pipeline import load_run_config; print(load_run_config('quick').train.config)"
            ).format(t=str(wheel_install))
    r = _run_isolated(wheel_install, code, tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.split()
    assert lines[0] == str(wheel_install / "fitrl" / "configs")


def test_python_dash_m_fitrl(wheel_install, tmp_path):
    r = _run_isolated(wheel_install, "import runpy; sys.argv = ['fitrl', '--help']; runpy.run_module('fitrl', run_name='__main__')",
                      tmp_path)
    assert "usage: fitrl" in r.stdout, r.stderr
    for command in ("physics", "train", "evaluate", "distill", "report", "run", "vision-check"):
        assert command in r.stdout
