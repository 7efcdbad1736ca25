"""Output converters (lat_sim.planners.converters) on hand-made messages, and one
installed by a package through the entry-point group, as a user adds their own."""

from __future__ import annotations

import importlib
import math
import sys
from pathlib import Path
from types import SimpleNamespace as Msg

import numpy as np
import pytest
from lat_sim.errors import SimError
from lat_sim.planners.converters import (
    BUILT_IN,
    ENTRY_POINT_GROUP,
    Command,
    ConverterError,
    VehicleAtStep,
    checked_command,
    converter_for,
    installed_converters,
    is_known_output_type,
    joint_trajectory,
    path_curvature,
    twist_stamped,
)

VEHICLE = VehicleAtStep(0, 10.0, 5.0, 0.3, 20.0, 0.001, 0.0)


def _twist(vx: float, wz: float) -> Msg:
    return Msg(twist=Msg(linear=Msg(x=vx), angular=Msg(z=wz)))


def test_a_twist_gives_angular_over_linear_speed() -> None:
    assert twist_stamped(_twist(20.0, 0.2), VEHICLE) == Command(0.01)
    # linear.x near zero: the odometry's speed (a node that publishes only the yaw rate)
    assert twist_stamped(_twist(0.0, 0.2), VEHICLE).curvature == pytest.approx(0.01)
    stopped = VEHICLE._replace(speed_mps=0.0)
    with pytest.raises(ConverterError, match="near 0"):
        twist_stamped(_twist(0.0, 0.2), stopped)


def _point(kappa: float, rate: float, accel: list[float]) -> Msg:
    return Msg(positions=[kappa], velocities=[rate], accelerations=accel)


def test_this_projects_plan_gives_its_first_input() -> None:
    msg = Msg(joint_names=["curvature"], points=[_point(0.002, 0.01, [0.5]), _point(0, 0, [])])
    assert joint_trajectory(msg, VEHICLE) == Command(0.002, 0.5)
    no_input = Msg(joint_names=["curvature"], points=[_point(0.002, 0.01, [])])
    assert joint_trajectory(no_input, VEHICLE) == Command(0.002, None)
    with pytest.raises(ConverterError, match="joint 'curvature'"):
        joint_trajectory(Msg(joint_names=["steer"], points=[]), VEHICLE)


def _path(points: np.ndarray, frame: str) -> Msg:
    poses = [Msg(pose=Msg(position=Msg(x=float(x), y=float(y)))) for x, y in points]
    return Msg(header=Msg(frame_id=frame), poses=poses)


@pytest.mark.parametrize("radius", [50.0, -200.0, 1000.0])
def test_a_path_gives_its_curvature_at_the_vehicle(radius: float) -> None:
    angles = np.linspace(-0.2, 0.2, 41) * 50.0 / abs(radius)
    centre = np.array([VEHICLE.x_m, VEHICLE.y_m + radius])
    circle = centre + abs(radius) * np.column_stack(
        (np.sin(angles), -np.sign(radius) * np.cos(angles))
    )
    command = path_curvature(_path(circle, "odom"), VEHICLE)
    assert command.curvature == pytest.approx(1.0 / radius, rel=1e-3)
    assert command.path is not None and command.path.shape == (41, 2)
    # in the vehicle frame: the vehicle at the origin
    local = circle - np.array([VEHICLE.x_m, VEHICLE.y_m])
    assert path_curvature(_path(local, "base_link"), VEHICLE).curvature == pytest.approx(
        1.0 / radius, rel=1e-3
    )


def test_a_path_too_short_or_with_repeated_poses_is_refused() -> None:
    with pytest.raises(ConverterError, match="at least 3"):
        path_curvature(_path(np.zeros((2, 2)), "odom"), VEHICLE)
    with pytest.raises(ConverterError, match="equal consecutive"):
        path_curvature(_path(np.array([[0, 0], [0, 0], [1, 0]]), "odom"), VEHICLE)


def test_a_command_that_is_not_finite_is_named() -> None:
    assert checked_command(Command(0.1), "step 3") == Command(0.1)
    for bad in (Command(math.nan), Command(0.0, math.inf)):
        with pytest.raises(ConverterError, match="step 3: the command is not finite"):
            checked_command(bad, "step 3")


def test_the_built_in_types_are_known() -> None:
    assert set(BUILT_IN) <= set(installed_converters())
    assert is_known_output_type("geometry_msgs/msg/TwistStamped")
    assert not is_known_output_type("my_msgs/msg/Steering")
    with pytest.raises(SimError, match="no output converter for my_msgs/msg/Steering"):
        converter_for("my_msgs/msg/Steering")


STEERING_MODULE = '''
import math
from lat_sim.planners.converters import Command

WHEELBASE_M = 2.8

def steering_to_curvature(msg, vehicle):
    """A steering-angle command (rad at the front wheels): curvature = tan(delta) / L."""
    return Command(math.tan(msg.steering_angle) / WHEELBASE_M)
'''


def _install(site: Path, name: str, entry: str, module: str) -> None:
    (site / f"{name}.py").write_text(module)
    info = site / f"{name}-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\n{entry}\n")


def test_a_package_adds_its_own_converter_through_the_entry_point_group(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _install(
        tmp_path,
        "steering_converter",
        "my_msgs/msg/Steering = steering_converter:steering_to_curvature",
        STEERING_MODULE,
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    assert is_known_output_type("my_msgs/msg/Steering")
    convert = converter_for("my_msgs/msg/Steering")
    command = convert(Msg(steering_angle=math.atan(2.8 / 100.0)), VEHICLE)
    assert command.curvature == pytest.approx(0.01)
    sys.modules.pop("steering_converter", None)


def test_a_broken_converter_package_is_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _install(tmp_path, "broken_converter", "x_msgs/msg/Y = broken_converter:missing", "")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    with pytest.raises(SimError, match=r"output converter x_msgs/msg/Y \(broken_converter"):
        installed_converters()
