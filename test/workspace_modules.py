"""Every module of the three packages, and which of them are ROS-facing, by rule.

Found with :mod:`pkgutil` on the source folders, without importing anything.
A module is *ROS-facing* when it lives in a ``ros`` subpackage (the node
shells), or when its own code imports rclpy, a ROS interface or message
package, or a ``ros`` subpackage anywhere (at the top or inside a function:
the replay CLI, the goldens, the replay benchmark, the tuner's ros backend).
Every other module is *core*: it must import with no ROS at all.
"""

from __future__ import annotations

import ast
import functools
import pkgutil
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("lat_planner", "lat_sim", "lat_tuner")
# rclpy, its interface packages and every message package (nav_msgs, ...).
ROS_MODULE = re.compile(r"(rclpy|rcl_interfaces|builtin_interfaces|rosidl_\w+|\w+_msgs)(\.|$)")


def _walk(path: Path, prefix: str) -> list[tuple[str, Path]]:
    found = []
    for info in pkgutil.iter_modules([str(path)]):
        name = f"{prefix}.{info.name}"
        if info.ispkg:
            found.append((name, path / info.name / "__init__.py"))
            found += _walk(path / info.name, name)
        else:
            found.append((name, path / f"{info.name}.py"))
    return found


def all_modules() -> dict[str, Path]:
    """Module name -> source file, for every module of the three packages."""
    modules = {}
    for package in PACKAGES:
        folder = ROOT / "src" / package / package
        modules[package] = folder / "__init__.py"
        modules.update(_walk(folder, package))
    return modules


def _imported_names(source: Path, module: str) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(source.read_text(), str(source))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the module's package
                base = module.split(".")[: -node.level]
                stem = ".".join([*base, node.module] if node.module else base)
            else:
                stem = node.module or ""
            names.add(stem)
            names.update(f"{stem}.{alias.name}" for alias in node.names)
    return names


def in_ros_package(name: str) -> bool:
    return "ros" in name.split(".")[1:]


def is_ros_facing(name: str, source: Path) -> bool:
    if in_ros_package(name):
        return True
    return any(
        ROS_MODULE.match(imported) or in_ros_package(imported)
        for imported in _imported_names(source, name)
    )


@functools.cache
def _ros_facing() -> dict[str, bool]:
    """Module name -> whether it is ROS-facing; parsed once a session (the sources do not
    change while the tests run)."""
    return {name: is_ros_facing(name, path) for name, path in all_modules().items()}


def core_modules() -> list[str]:
    return sorted(n for n, facing in _ros_facing().items() if not facing)


def ros_facing_modules() -> list[str]:
    return sorted(n for n, facing in _ros_facing().items() if facing)
