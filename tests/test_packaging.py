"""Installation: the namespace layout works from a built wheel, and Gymnasium finds the envs by module name."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(code: str, cwd: Path, extra_path: Path | None = None) -> str:
    prefix = f"import sys; sys.path.insert(0, {str(extra_path)!r}); " if extra_path else ""
    out = subprocess.run([sys.executable, "-c", prefix + code], cwd=cwd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_gymnasium_imports_locoman_by_module_prefix(tmp_path):
    out = _run(
        "import gymnasium; e = gymnasium.make('locoman:G1Trolley-v0'); print(e.spec.max_episode_steps)", tmp_path
    )
    assert out.strip() == "6000"  # 120 s at 50 Hz


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    dist = tmp_path_factory.mktemp("dist")
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w", str(dist), str(ROOT)]
    subprocess.run(cmd, check=True, capture_output=True, timeout=600)
    return next(dist.glob("locoman-*.whl"))


def test_wheel_maps_top_level_folders_under_the_locoman_namespace(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    for module in (
        "envs/base_env.py",
        "envs/constants.py",
        "tasks/scenarios.py",
        "planner_agent/__init__.py",
        "perception/__init__.py",
        "cli.py",
        "evaluation/runner.py",
        "learning/demos.py",
        "envs/dm_suite.py",
        "planner_agent/keyframes.py",
        "perception/defaults/trolley.json",  # package data: the shipped keyframes
    ):
        assert f"locoman/{module}" in names
    assert not any(n.startswith(("envs/", "tasks/", "tests/")) for n in names)  # no bare top-level names
    assert any(n.endswith("entry_points.txt") for n in names)


def test_wheel_imports_and_registers(wheel, tmp_path):
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = (
        "import locoman, gymnasium; assert locoman.__file__.startswith(sys.path[0]), locoman.__file__; "
        "env = gymnasium.make('G1BasketRetrieval-v0'); print(env.reset(seed=0)[0].shape)"
    )
    assert _run(code, tmp_path, extra_path=site).strip() == "(101,)"
