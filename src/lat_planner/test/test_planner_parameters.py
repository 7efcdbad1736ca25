"""The planner's parameters as one validated value (lat_planner.planner_parameters):
messages that name the parameter and its value, all-or-nothing changes, and the
params file written by parameters_yaml read back exactly by YAML and by rclpy."""

from __future__ import annotations

import math
from array import array
from dataclasses import FrozenInstanceError, fields
from pathlib import Path

import pytest
import yaml
from lat_planner.errors import ParameterError
from lat_planner.planner_parameters import (
    PARAMETER_SPECS,
    PlannerParameters,
    parameters_yaml,
    yaml_value,
)
from lat_planner.weights import CostFunctionParameters, SpeedScheduledCFP

PACKAGE = Path(__file__).resolve().parents[1]
CHANGED = {"w_heading": 1e5, "decay": 0.8, "u_min": -2e-3, "u_max": 2e-3, "horizon_steps": 25}


@pytest.mark.parametrize(
    ("values", "match"),
    [
        ({"horizon_steps": 30.0}, r"horizon_steps must be an integer, got 30.0 \(float\)"),
        ({"horizon_steps": True}, r"horizon_steps must be an integer, got True \(bool\)"),
        ({"w_heading": "5"}, r"w_heading must be a number, got '5' \(str\)"),
        ({"w_lateral_offset": 0.0}, "w_lateral_offset must be finite and > 0, got 0.0"),
        ({"w_curvature": math.inf}, "w_curvature must be finite and > 0, got inf"),
        ({"decay": 0.0}, r"decay must be in \(0, 1\], got 0.0"),
        ({"u_min": math.nan}, "u_min must not be NaN"),
        ({"u_max": math.nan}, "u_max must not be NaN"),
        ({"u_min": 0.1, "u_max": 0.1}, "u_min must be < u_max, got u_min=0.1, u_max=0.1"),
        ({"u_max": -math.inf}, "u_min must be < u_max, got u_min=-inf, u_max=-inf"),
        ({"horizon_steps": 0}, r"horizon_steps must be in \[1, 200\], got 0"),
        ({"horizon_steps": 1000}, r"horizon_steps must be in \[1, 200\], got 1000"),
        ({"sample_time": 0.0}, r"sample_time must be in \[0.001, 10\], got 0.0"),
        ({"sample_time": math.inf}, r"sample_time must be in \[0.001, 10\], got inf"),
        ({"w_heading": 5e-324}, r"w_heading must be in \[1e-12, 1e\+12\], got 5e-324"),
        ({"decay": 1e-300}, r"decay must be in \[0.1, 1\], got 1e-300"),
    ],
)
def test_invalid_value_is_rejected_naming_parameter_and_value(
    values: dict[str, object], match: str
) -> None:
    with pytest.raises(ParameterError, match=match):
        PlannerParameters(**values)


def test_integers_count_as_numbers_for_the_weights() -> None:
    assert PlannerParameters(w_heading=5).w_heading == 5


def test_with_changes_builds_a_new_value_and_keeps_the_old() -> None:
    old = PlannerParameters()
    new = old.with_changes(CHANGED)
    assert {n: getattr(new, n) for n in CHANGED} == CHANGED
    assert old == PlannerParameters()
    with pytest.raises(FrozenInstanceError):
        old.decay = 0.5  # type: ignore[misc]  # frozen on purpose: the test


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({**CHANGED, "decay": 1.5}, r"decay must be in \(0, 1\]"),  # one bad value among good
        ({"u_min": 2e-3}, "u_min must be < u_max"),  # fine alone, not with the current u_max
        ({"w_heading": 2.0, "w_speed": 1.0, "gain": 2}, "unknown planner parameter.*gain, w_speed"),
    ],
)
def test_a_bad_change_set_is_rejected_whole(changes: dict[str, object], match: str) -> None:
    current = PlannerParameters(w_heading=7.0, u_min=-1e-3, u_max=1e-3)
    with pytest.raises(ParameterError, match=match):
        current.with_changes(changes)
    assert current == PlannerParameters(w_heading=7.0, u_min=-1e-3, u_max=1e-3)


def test_cfp_part_and_from_cfp_are_inverse() -> None:
    cfp = CostFunctionParameters(1.0, 2.0, 3.0, 4.0, 5.0, decay=0.9)
    parameters = PlannerParameters.from_cfp(cfp, u_min=-1.0, u_max=1.0, horizon_steps=20)
    assert parameters.cost_function_parameters() == cfp
    assert (parameters.u_min, parameters.u_max, parameters.horizon_steps) == (-1.0, 1.0, 20)
    assert parameters.sample_time == 0.1


def test_every_field_has_a_spec_whose_range_holds_the_default() -> None:
    defaults = PlannerParameters()
    assert list(PARAMETER_SPECS) == [f.name for f in fields(PlannerParameters)]
    assert list(defaults.as_dict()) == list(PARAMETER_SPECS)
    for name, spec in PARAMETER_SPECS.items():
        value = getattr(defaults, name)
        for element in value if isinstance(value, tuple) else (value,):
            assert spec.low <= element <= spec.high, name
        assert spec.description
    assert isinstance(PARAMETER_SPECS["horizon_steps"].low, int)


@pytest.mark.parametrize(
    ("value", "text"),
    [(30, "30"), (math.inf, ".inf"), (-math.inf, "-.inf"), (0.1, "0.1"), (1.7165e7, "17165000.0")],
)
def test_yaml_value_reads_back_exactly(value: float | int, text: str) -> None:
    assert yaml_value(value) == text
    assert yaml.safe_load(text) == value and type(yaml.safe_load(text)) is type(value)


def test_parameters_yaml_round_trips_through_safe_load() -> None:
    parameters = PlannerParameters().with_changes({**CHANGED, "w_curvature": 1 / 3})
    text = parameters_yaml(parameters, "/car1/lat_planner", extra={"qp_solver": "active_set"})
    loaded = yaml.safe_load(text)["/car1/lat_planner"]["ros__parameters"]
    assert loaded == {**parameters.as_dict(), "qp_solver": "active_set"}
    assert type(loaded["horizon_steps"]) is int and type(loaded["decay"]) is float
    assert PlannerParameters(**{n: loaded[n] for n in PARAMETER_SPECS}) == parameters


def test_default_config_equals_the_defaults_in_source_and_install() -> None:
    from ament_index_python.packages import get_package_share_directory

    names = PlannerParameters().as_dict()
    installed = Path(get_package_share_directory("lat_planner")) / "config" / "planner.yaml"
    for path in (PACKAGE / "config" / "planner.yaml", installed):
        values = yaml.safe_load(path.read_text())["/**"]["ros__parameters"]
        assert {k: values[k] for k in names} == names, path


def test_default_config_holds_the_start_up_defaults() -> None:
    from dataclasses import asdict

    from lat_planner.planner_parameters import StartupParameters

    values = yaml.safe_load((PACKAGE / "config" / "planner.yaml").read_text())["/**"]
    defaults = asdict(StartupParameters())
    assert {k: values["ros__parameters"][k] for k in defaults} == defaults


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"cycle_mode": "fast"}, "cycle_mode must be one of lockstep, timer"),
        ({"qp_solver": "cplex"}, "qp_solver must be one of"),
        ({"max_lane_points": 1}, r"max_lane_points must be in \[2, 1e\+06\]"),
        ({"odom_history": 0.0}, "odom_history must be in"),
        ({"max_odom_age": float("nan")}, "max_odom_age must be in"),
        ({"max_plan_age": "1"}, "max_plan_age must be a number"),
    ],
)
def test_bad_start_up_settings_name_the_parameter(changes: dict, message: str) -> None:
    from lat_planner.planner_parameters import StartupParameters

    with pytest.raises(ParameterError, match=message):
        StartupParameters(**changes)


@pytest.mark.ros
def test_parameters_yaml_round_trips_through_rclpy(tmp_path: Path) -> None:
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python

    parameters = PlannerParameters().with_changes({**CHANGED, "w_curvature": 1 / 3})
    path = tmp_path / "planner.yaml"
    path.write_text(parameters_yaml(parameters))
    loaded = parameter_dict_from_yaml_file(str(path), use_wildcard=True)
    assert {n: parameter_value_to_python(p.value) for n, p in loaded.items()} == (
        parameters.as_dict()
    )
    for name, parameter in loaded.items():
        wanted = {"horizon_steps": "INTEGER", "speed_breakpoints": "DOUBLE_ARRAY"}.get(
            name, "DOUBLE"
        )
        assert parameter.value.type == getattr(ParameterType, f"PARAMETER_{wanted}"), name


SCHEDULE = {
    "speed_breakpoints": [10.0, 20.0, 30.0],
    "w_heading": [1e4, 3e4, 9e4],
    "w_curvature_rate": array("d", [1e5, 2e5, 4e5]),  # as rclpy gives a double array
}


def test_a_speed_schedule_is_arrays_and_single_values_stay_constant() -> None:
    parameters = PlannerParameters().with_changes(SCHEDULE)
    assert parameters.scheduled
    cfp = parameters.cost_function_parameters()
    assert isinstance(cfp, SpeedScheduledCFP)
    assert cfp.speed_breakpoints == (10.0, 20.0, 30.0)
    assert cfp.w_heading == (1e4, 3e4, 9e4)
    assert cfp.w_curvature_rate == (1e5, 2e5, 4e5)
    assert cfp.w_lateral_offset == (14.9,) * 3  # a single value: the same at every speed
    # Breakpoints alone, or weights of one value each, are today's constant CFP.
    for changes in ({"speed_breakpoints": [10.0, 20.0]}, {"w_heading": [2e4]}):
        constant = PlannerParameters().with_changes(changes)
        assert not constant.scheduled
        assert isinstance(constant.cost_function_parameters(), CostFunctionParameters)
    assert PlannerParameters().with_changes({"w_heading": [2e4]}).w_heading == 2e4


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"w_heading": [1.0, 2.0]}, r"w_heading has 2 values: give one, or one per speed"),
        ({**SCHEDULE, "speed_breakpoints": [10.0, 30.0, 20.0]}, "speed_breakpoints must increase"),
        ({"speed_breakpoints": []}, "an array of 1 or more speeds"),
        ({"speed_breakpoints": [1e3]}, r"speed_breakpoints\[0\] must be in \[0, 200\] m/s"),
        ({**SCHEDULE, "w_heading": [1.0, 0.0, 1.0]}, r"w_heading\[1\] must be in \[1e-12, "),
        ({**SCHEDULE, "w_heading": [1.0, "x", 1.0]}, r"w_heading\[1\] must be a number"),
    ],
)
def test_a_bad_schedule_is_refused_naming_the_parameter(changes: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        PlannerParameters().with_changes(changes)


def test_a_schedule_round_trips_through_its_params_file() -> None:
    parameters = PlannerParameters().with_changes(SCHEDULE)
    loaded = yaml.safe_load(parameters_yaml(parameters))["/**"]["ros__parameters"]
    assert PlannerParameters(**loaded) == parameters
    assert loaded["w_heading"] == [1e4, 3e4, 9e4] and loaded["w_lateral_offset"] == 14.9
    assert yaml_value([10.0, 20.5]) == "[10.0, 20.5]"
    scheduled = parameters.cost_function_parameters()
    assert PlannerParameters.from_cfp(scheduled).cost_function_parameters() == scheduled
