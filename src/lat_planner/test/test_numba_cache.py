"""numba's cache goes to a user folder, set by every package before numba is imported."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize("package", ["lat_planner", "lat_sim", "lat_tuner"])
def test_every_package_points_numba_at_the_user_cache(package: str, tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    sources = [str(ROOT / "src" / p) for p in ("lat_planner", "lat_sim", "lat_tuner")]
    env["PYTHONPATH"] = os.pathsep.join([*sources, env.get("PYTHONPATH", "")])
    code = f"import {package}, numba; print(numba.config.CACHE_DIR)"
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(tmp_path / "lat_tuning" / "numba")


def test_a_cache_dir_given_is_kept(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from lat_planner.numba_cache import use_user_cache_dir

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert use_user_cache_dir() == tmp_path / "mine"
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "mine")


def test_make_clean_numba_clears_the_user_cache(tmp_path: Path) -> None:
    cached = tmp_path / "lat_tuning" / "numba" / "kernel.nbi"
    cached.parent.mkdir(parents=True)
    cached.write_bytes(b"x")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    result = subprocess.run(
        ["make", "-s", "clean-numba"], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    assert not cached.parent.exists()
