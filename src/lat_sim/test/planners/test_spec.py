"""The planner spec (lat_sim.planners.spec): a typical spec read whole, every static
problem named by its key (one test each, all problems of a file at once), the phase-two
checks against a node's declarations, and the shipped specs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml
from lat_sim.planners.converters import is_known_output_type
from lat_sim.planners.spec import (
    SHIPPED_SPECS,
    DeclaredParameter,
    LaneFrame,
    OutputMatch,
    ParameterKind,
    Reset,
    Scale,
    SpecError,
    load_spec,
    parse_spec,
    resolve_spec,
    search_space,
)

TYPICAL = """
planner:
  command: [ros2, run, my_pkg, my_planner]
  node: my_planner
  inputs: {odometry: odom, lane: lane, lane_frame: vehicle, accel: accel}
  output: {topic: cmd, type: geometry_msgs/msg/TwistStamped, match: next, status: diag}
  parameters:
    gain: {min: 0.1, max: 10.0, scale: log}
    lookahead: {}
  fixed: {debug: false}
  reset: restart
  timeout_s: 2.5
"""


def _base() -> dict[str, Any]:
    loaded: dict[str, Any] = yaml.safe_load(TYPICAL)
    return loaded


def _problems(document: object) -> list[str]:
    with pytest.raises(SpecError) as caught:
        parse_spec(document, "spec.yaml", is_known_output_type)
    assert str(caught.value).startswith("spec.yaml: ")
    return caught.value.problems


def test_a_typical_spec_is_read_whole(tmp_path: Path) -> None:
    path = tmp_path / "spec.yaml"
    path.write_text(TYPICAL)
    spec = load_spec(path, is_known_output_type)
    assert spec.command == ("ros2", "run", "my_pkg", "my_planner")
    assert spec.node == "my_planner"
    assert spec.inputs.lane_frame is LaneFrame.VEHICLE
    assert (spec.inputs.accel, spec.inputs.longitudinal_plan) == ("accel", None)
    assert spec.output.match is OutputMatch.NEXT and spec.output.status == "diag"
    assert spec.parameters["gain"].scale is Scale.LOG
    assert (spec.parameters["lookahead"].low, spec.parameters["lookahead"].high) == (None, None)
    assert spec.fixed == {"debug": False}
    assert spec.reset is Reset.RESTART and spec.timeout_s == 2.5


def test_defaults_where_the_spec_is_silent() -> None:
    document = _base()
    planner = document["planner"]
    for key in ("fixed", "reset", "timeout_s"):
        del planner[key]
    del planner["output"]["match"]
    del planner["output"]["status"]
    del planner["inputs"]["lane_frame"]
    spec = parse_spec(document, "s", is_known_output_type)
    assert spec.output.match is OutputMatch.STAMP and spec.inputs.lane_frame is LaneFrame.ODOM
    assert spec.output.status is None
    assert spec.reset is Reset.CLOCK and spec.timeout_s == 5.0 and spec.fixed == {}


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (lambda p: p.update(command="ros2 run x y"), "command: a non-empty list of strings"),
        (lambda p: p.update(command=[]), "command: a non-empty list"),
        (lambda p: p.update(node="my-planner"), "node: 'my-planner' is not a node name"),
        (lambda p: p.pop("node"), "planner.node: missing"),
        (lambda p: p.pop("output"), "planner.output: missing"),
        (lambda p: p["inputs"].pop("lane"), "inputs.lane: missing"),
        (lambda p: p["inputs"].update(lane=3), "inputs.lane: 3 is not a topic name"),
        (lambda p: p["inputs"].update(lane_frame="map"), "inputs.lane_frame: 'map' is not one"),
        (lambda p: p["inputs"].update(imu="imu"), "inputs.imu: unknown key"),
        (lambda p: p.update(colour="red"), "planner.colour: unknown key"),
        (
            lambda p: p["output"].update(type="my_msgs/msg/Steering"),
            "output.type: my_msgs/msg/Steering has no output converter",
        ),
        (lambda p: p["output"].update(type="TwistStamped"), "is not a message type"),
        (lambda p: p["output"].update(match="first"), "output.match: 'first' is not one"),
        (
            lambda p: p["parameters"].update(gain={"min": 3.0, "max": 1.0}),
            "parameters.gain: min 3.0 >= max 1.0",
        ),
        (
            lambda p: p["parameters"].update(gain={"min": 0.0, "max": 1.0, "scale": "log"}),
            "parameters.gain: scale log needs min > 0",
        ),
        (
            lambda p: p["parameters"].update(gain={"min": 1.0}),
            "parameters.gain: give both min and max",
        ),
        (
            lambda p: p["parameters"].update(gain={"min": 1, "max": "1e5"}),
            "(YAML reads 1e5 as a string: write 1.0e+5)",
        ),
        (
            lambda p: p["parameters"].update(gain={"min": 1, "max": 2, "step": 1}),
            "parameters.gain.step: unknown key",
        ),
        (lambda p: p["parameters"].update(gain=[1, 2]), "parameters.gain: a mapping"),
        (lambda p: p.update(fixed={"gain": 1.0}), "fixed.gain: also in parameters"),
        (lambda p: p.update(fixed={"x": [1, 2]}), "fixed.x: [1, 2] is not a number"),
        (lambda p: p.update(reset="never"), "reset: 'never' is not one of clock, restart"),
        (lambda p: p.update(timeout_s=0), "timeout_s: 0 is not a number of seconds > 0"),
    ],
)
def test_each_static_problem_is_one_line_naming_its_key(change: Any, expected: str) -> None:
    document = _base()
    change(document["planner"])
    problems = _problems(document)
    assert len(problems) == 1, problems
    assert expected in problems[0]


def test_every_problem_of_a_file_is_said_at_once() -> None:
    document = _base()
    document["planner"]["node"] = "1x"
    document["planner"]["reset"] = "sometimes"
    document["planner"]["parameters"]["gain"] = {"min": 2, "max": 1}
    assert len(_problems(document)) == 3


def test_a_file_that_is_not_a_spec_says_why(tmp_path: Path) -> None:
    assert "mapping under the key planner" in _problems({"node": "x"})[0]
    bad = tmp_path / "bad.yaml"
    bad.write_text("planner: [unclosed\n")
    with pytest.raises(SpecError, match="not YAML"):
        load_spec(bad, is_known_output_type)
    with pytest.raises(SpecError, match="cannot read it"):
        load_spec(tmp_path / "missing.yaml", is_known_output_type)
    with pytest.raises(SpecError, match="nor a shipped spec"):
        resolve_spec(str(tmp_path / "missing.yaml"), is_known_output_type)


@pytest.mark.parametrize("name", sorted(SHIPPED_SPECS))
def test_the_shipped_specs_load_by_short_name(name: str) -> None:
    spec = resolve_spec(name, is_known_output_type)
    assert spec.source == str(SHIPPED_SPECS[name])
    assert spec.parameters


def _declared(**kinds: ParameterKind) -> dict[str, DeclaredParameter]:
    return {
        "gain": DeclaredParameter("gain", ParameterKind.DOUBLE, 1.0),
        "lookahead": DeclaredParameter("lookahead", ParameterKind.INTEGER, 3, 1.0, 9.0),
        "debug": DeclaredParameter("debug", ParameterKind.OTHER, False, type_text="bool"),
    }


def test_phase_two_takes_ranges_from_the_spec_or_the_descriptor() -> None:
    spec = parse_spec(_base(), "s", is_known_output_type)
    space = {p.name: p for p in search_space(spec, _declared())}
    assert (space["gain"].low, space["gain"].high, space["gain"].scale) == (0.1, 10.0, Scale.LOG)
    lookahead = space["lookahead"]
    assert (lookahead.low, lookahead.high, lookahead.integer) == (1.0, 9.0, True)
    assert lookahead.default == 3 and lookahead.typed(4.4) == 4 and space["gain"].typed(2) == 2.0
    assert lookahead.as_json()["type"] == "integer"


@pytest.mark.parametrize(
    ("declared", "expected"),
    [
        ({"lookahead": None}, "parameters.lookahead: node my_planner does not declare it"),
        (
            {"lookahead": DeclaredParameter("lookahead", ParameterKind.DOUBLE, 1.0)},
            "parameters.lookahead: no range, neither in the spec",
        ),
        (
            {"gain": DeclaredParameter("gain", ParameterKind.OTHER, "x", type_text="string")},
            "parameters.gain: not a number (string)",
        ),
        (
            {"lookahead": DeclaredParameter("lookahead", ParameterKind.DOUBLE, 1.0, 2.0, 2.0)},
            "the descriptor's range [2.0, 2.0] is empty",
        ),
        ({"debug": None}, "fixed.debug: node my_planner does not declare it"),
    ],
)
def test_each_problem_against_the_running_node_is_named(
    declared: dict[str, DeclaredParameter | None], expected: str
) -> None:
    spec = parse_spec(_base(), "s", is_known_output_type)
    given = _declared()
    for name, value in declared.items():
        if value is None:
            del given[name]
        else:
            given[name] = value
    with pytest.raises(SpecError) as caught:
        search_space(spec, given)
    assert [p for p in caught.value.problems if expected in p], caught.value.problems


def test_log_scale_over_a_descriptor_range_from_zero_is_refused() -> None:
    document = _base()
    document["planner"]["parameters"]["lookahead"] = {"scale": "log"}
    spec = parse_spec(document, "s", is_known_output_type)
    declared = _declared()
    declared["lookahead"] = DeclaredParameter("lookahead", ParameterKind.DOUBLE, 1.0, 0.0, 5.0)
    with pytest.raises(SpecError, match="scale log needs min > 0, the range is"):
        search_space(spec, declared)
