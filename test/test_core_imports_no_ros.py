"""The cores import no ROS (style section 1, design section 4): in a fresh interpreter,
importing every core module (see :mod:`workspace_modules` for the rule that
sets the ROS-facing ones apart) leaves rclpy and every ROS message package
out of ``sys.modules``. The conftest checks the same of a whole test session
that selects no ``ros`` test."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from .workspace_modules import PACKAGES, ROOT, ROS_MODULE, core_modules, ros_facing_modules

PROBE = """
import importlib, json, re, sys
for name in {modules!r}:
    importlib.import_module(name)
pattern = re.compile({pattern!r})
print(json.dumps(sorted(n for n in sys.modules if pattern.match(n))))
"""


def test_the_rule_sets_apart_the_node_shells_and_nothing_of_the_cores() -> None:
    facing = set(ros_facing_modules())
    assert {"lat_planner.ros.node", "lat_sim.ros.sim_node", "lat_sim.cli.replay"} <= facing
    core = set(core_modules())
    assert not facing & core
    for name in ("lat_planner.mpc", "lat_sim.closed_loop.simulation", "lat_sim.cli.main"):
        assert name in core
    assert all(not n.startswith(("lat_planner.ros", "lat_sim.ros")) for n in core)


def test_core_modules_import_without_rclpy_or_messages() -> None:
    code = PROBE.format(modules=core_modules(), pattern=ROS_MODULE.pattern)
    # The source tree first, as pytest.ini's pythonpath gives the in-process tests.
    path = [str(ROOT / "src" / p) for p in PACKAGES] + [os.environ.get("PYTHONPATH", "")]
    result = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(path)},
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout.splitlines()[-1]) == []
