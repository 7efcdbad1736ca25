"""Every module of the three packages imports (a broken import in a rarely run
script, a benchmark say, shows here and not in front of a user)."""

from __future__ import annotations

import importlib
import pkgutil

import pytest

PACKAGES = ("lat_planner", "lat_sim", "lat_tuner")


def all_modules() -> list[str]:
    names = []
    for package in PACKAGES:
        module = importlib.import_module(package)
        names.append(package)
        names += [m.name for m in pkgutil.walk_packages(module.__path__, f"{package}.")]
    return names


@pytest.mark.parametrize("name", all_modules())
def test_module_imports(name: str) -> None:
    importlib.import_module(name)
