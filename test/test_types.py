"""The type check (mypy, configured in mypy.ini: strict on lat_planner, the numba
kernel modules with their own settings) passes on the three packages, and ``make
lint`` runs it; every ``# type: ignore`` left in src/ names its error code and says
why on the same line."""

from __future__ import annotations

import configparser
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = tuple(f"src/{p}/{p}" for p in ("lat_planner", "lat_sim", "lat_tuner"))
# An ignore with its error code(s), then a comment of its own: the reason.
REASONED_IGNORE = re.compile(r"# type: ignore\[[a-z-]+(, [a-z-]+)*\]  # \S")


@pytest.mark.slow  # about 20 s with a cold cache (make lint warms .mypy_cache)
def test_mypy_passes_on_the_packages() -> None:
    run = subprocess.run(
        [sys.executable, "-m", "mypy", *PACKAGE_DIRS],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.startswith("Success: no issues found"), run.stdout


def test_make_lint_runs_mypy_on_the_packages() -> None:
    makefile = (ROOT / "Makefile").read_text()
    lint = re.search(r"^lint:.*\n((?:\t.*\n)+)", makefile, re.M)
    assert lint is not None, "Makefile has no lint target"
    assert f"$(VENV)/bin/mypy {' '.join(PACKAGE_DIRS)}" in lint.group(1)


def test_mypy_is_pinned_and_strict_on_the_planner() -> None:
    assert "mypy==2.4.1" in (ROOT / "requirements.txt").read_text().split("\n")
    config = configparser.ConfigParser()
    config.read(ROOT / "mypy.ini")
    strict = config["mypy-lat_planner.*"]
    for option in ("disallow_untyped_defs", "disallow_untyped_calls", "disallow_any_generics"):
        assert strict.getboolean(option), option
    # The sim and the tuner: every function annotated, the numba kernels excepted.
    assert config["mypy-lat_sim.*,lat_tuner.*"].getboolean("disallow_untyped_defs")
    kernels = next(s for s in config.sections() if "lat_planner.structured_qp" in s)
    assert not config[kernels].getboolean("disallow_untyped_defs")
    assert config["mypy"].getboolean("warn_unused_ignores")


def test_every_type_ignore_in_src_says_why() -> None:
    bare = [
        f"{path.relative_to(ROOT)}:{number}"
        for path in sorted((ROOT / "src").rglob("*.py"))
        for number, line in enumerate(path.read_text().splitlines(), 1)
        if "# type: ignore" in line and not REASONED_IGNORE.search(line)
    ]
    assert not bare, "a type: ignore without [code] and a reason: " + ", ".join(bare)
