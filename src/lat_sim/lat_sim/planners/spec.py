"""The planner spec: how the tool starts, feeds and tunes a ROS 2 lateral planner node it
did not write (design section 11); no ROS.

A YAML file of about 15 lines::

    planner:
      command: [python3, -m, my_pkg.my_planner]     # the tool appends --ros-args ...
      node: my_planner
      inputs: {odometry: odom, lane: lane, lane_frame: odom}
      output: {topic: cmd, type: geometry_msgs/msg/TwistStamped, match: stamp}
      parameters:
        lookahead_time: {}                           # range from the node's descriptor
        heading_gain: {min: 0.05, max: 5.0, scale: log}
      fixed: {debug: false}
      reset: clock
      timeout_s: 5

Validated in two phases: :func:`load_spec` checks what needs no node (every problem one
line naming its key, all of them at once: :class:`SpecError`), and
:func:`search_space` checks the rest against the parameters the running node declares
(:class:`DeclaredParameter`, read from its parameter services).
"""

from __future__ import annotations

import enum
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from lat_sim.errors import SimError

# A ROS name: letters, digits and underscores, not starting with a digit.
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_TOPIC = re.compile(r"^(~/)?/?[A-Za-z_][A-Za-z0-9_/]*$")
_TYPE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*/msg/[A-Za-z][A-Za-z0-9_]*$")
# What YAML 1.1 reads as a string but a user meant as a number: 1e5, 1.0e12.
_YAML_STRING_NUMBER = re.compile(r"^[-+]?[0-9.]+[eE][0-9]+$")
DEFAULT_TIMEOUT_S = 5.0
TOP_KEYS = frozenset(
    {"command", "node", "inputs", "output", "parameters", "fixed", "reset", "timeout_s"}
)
# The input topics a spec names (the keys of ``inputs``, the fields of :class:`Inputs`).
REQUIRED_INPUTS = ("odometry", "lane")
OPTIONAL_INPUTS = ("accel", "longitudinal_plan")
INPUT_KEYS = frozenset({*REQUIRED_INPUTS, *OPTIONAL_INPUTS, "lane_frame"})
OUTPUT_KEYS = frozenset({"topic", "type", "match", "status"})
RANGE_KEYS = frozenset({"min", "max", "scale"})


class SpecError(SimError):
    """A planner spec that cannot be used: ``problems`` has one line each."""

    def __init__(self, source: str, problems: Sequence[str]) -> None:
        self.source = source
        self.problems = list(problems)
        super().__init__("; ".join(f"{source}: {p}" for p in self.problems))


class LaneFrame(enum.Enum):
    """The frame the lane estimate is sent in."""

    ODOM = "odom"  # as recorded, in odometry's frame
    VEHICLE = "vehicle"  # in base_link at the simulated vehicle's pose of the step


class OutputMatch(enum.Enum):
    """Which output answers a step."""

    STAMP = "stamp"  # the output whose header stamp equals the step's
    NEXT = "next"  # the first output after the step's inputs


class Reset(enum.Enum):
    """What happens between two sections."""

    CLOCK = "clock"  # one node process; the clock jumps back to each section's start
    RESTART = "restart"  # a fresh node process for every section


class Scale(enum.Enum):
    LINEAR = "linear"
    LOG = "log"


@dataclass(frozen=True)
class Inputs:
    odometry: str
    lane: str
    lane_frame: LaneFrame = LaneFrame.ODOM
    accel: str | None = None
    longitudinal_plan: str | None = None


@dataclass(frozen=True)
class Output:
    topic: str
    type_name: str
    match: OutputMatch = OutputMatch.STAMP
    # Optional: a diagnostic_msgs/DiagnosticArray topic with one status per step stamped
    # like it (this project's ~/cycle_status): a status that is not OK fails the step at
    # once with its message, instead of after timeout_s without output.
    status: str | None = None


@dataclass(frozen=True)
class RangeSpec:
    """A parameter's search range as the spec gives it (None: from the descriptor)."""

    low: float | None = None
    high: float | None = None
    scale: Scale | None = None


@dataclass(frozen=True)
class PlannerSpec:
    source: str  # the file, or the shipped spec's short name
    command: tuple[str, ...]
    node: str
    inputs: Inputs
    output: Output
    parameters: Mapping[str, RangeSpec]
    fixed: Mapping[str, bool | int | float | str]
    reset: Reset = Reset.CLOCK
    timeout_s: float = DEFAULT_TIMEOUT_S

    def as_json(self) -> dict[str, object]:
        return {
            "source": self.source,
            "node": self.node,
            "command": list(self.command),
            "output_type": self.output.type_name,
            "output_topic": self.output.topic,
            "reset": self.reset.value,
        }


def _number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _enum(kind: type[enum.Enum], value: object, key: str, problems: list[str]) -> Any:
    names = [str(m.value) for m in kind]
    if value in names:
        return kind(value)
    problems.append(f"{key}: {value!r} is not one of {', '.join(names)}")
    return None


def _unknown(given: Mapping[str, Any], known: frozenset[str], where: str) -> list[str]:
    return [
        f"{where}{key}: unknown key (known: {', '.join(sorted(known))})"
        for key in sorted(set(map(str, given)) - known)
    ]


def _topic(value: object, key: str, problems: list[str]) -> str:
    if isinstance(value, str) and _TOPIC.match(value):
        return value
    problems.append(f"{key}: {value!r} is not a topic name")
    return ""


def _range(name: str, entry: object, problems: list[str]) -> RangeSpec:
    key = f"parameters.{name}"
    if entry is None:
        entry = {}
    if not isinstance(entry, Mapping):
        problems.append(f"{key}: a mapping {{min, max, [scale]}} or {{}}, got {entry!r}")
        return RangeSpec()
    problems += _unknown(entry, RANGE_KEYS, f"{key}.")
    low, high = entry.get("min"), entry.get("max")
    for bound, value in (("min", low), ("max", high)):
        if value is not None and not (_number(value) and math.isfinite(value)):
            hint = ""
            if isinstance(value, str) and _YAML_STRING_NUMBER.match(value):
                hint = " (YAML reads 1e5 as a string: write 1.0e+5)"
            problems.append(f"{key}.{bound}: {value!r} is not a finite number{hint}")
    if (low is None) != (high is None):
        problems.append(f"{key}: give both min and max, or neither (the node's descriptor)")
    scale = None
    if "scale" in entry:
        scale = _enum(Scale, entry["scale"], f"{key}.scale", problems)
    if not (_number(low) and _number(high)):
        return RangeSpec(scale=scale)
    lo, hi = float(low), float(high)  # type: ignore[arg-type]  # _number checked both
    if lo >= hi:
        problems.append(f"{key}: min {low!r} >= max {high!r}")
    if scale is Scale.LOG and lo <= 0:
        problems.append(f"{key}: scale log needs min > 0, got {low!r}")
    return RangeSpec(lo, hi, scale)


def _block(
    spec: Mapping[str, Any],
    name: str,
    known: frozenset[str],
    required: Sequence[str],
    problems: list[str],
) -> Mapping[str, Any]:
    """The mapping ``spec[name]`` ({} if absent or not one), its unknown and missing keys
    added to ``problems`` (missing ones only where the block is there at all)."""
    block = spec.get(name) or {}
    if not isinstance(block, Mapping):
        problems.append(f"{name}: a mapping, got {block!r}")
        return {}
    problems += _unknown(block, known, f"{name}.")
    if name in spec:
        problems += [f"{name}.{key}: missing" for key in required if key not in block]
    return block


def parse_spec(
    document: object, source: str, known_output_type: Callable[[str], bool]
) -> PlannerSpec:
    """The spec of a loaded YAML document; :class:`SpecError` with every problem."""
    problems: list[str] = []
    if not isinstance(document, Mapping) or not isinstance(document.get("planner"), Mapping):
        raise SpecError(source, ["planner: the file must hold a mapping under the key planner"])
    spec = document["planner"]
    problems += _unknown(spec, TOP_KEYS, "planner.")
    for key in ("command", "node", "inputs", "output"):
        if key not in spec:
            problems.append(f"planner.{key}: missing")
    command = spec.get("command")
    if "command" in spec and not (
        isinstance(command, list) and command and all(isinstance(a, str) and a for a in command)
    ):
        problems.append(f"command: a non-empty list of strings (the argv), got {command!r}")
        command = []
    node = spec.get("node", "")
    if "node" in spec and not (isinstance(node, str) and _NAME.match(node)):
        problems.append(f"node: {node!r} is not a node name")
    inputs = _block(spec, "inputs", INPUT_KEYS, REQUIRED_INPUTS, problems)
    topics = {
        key: _topic(inputs[key], f"inputs.{key}", problems)
        for key in (*REQUIRED_INPUTS, *OPTIONAL_INPUTS)
        if key in inputs
    }
    frame = LaneFrame.ODOM
    if "lane_frame" in inputs:
        frame = _enum(LaneFrame, inputs["lane_frame"], "inputs.lane_frame", problems)
    output = _block(spec, "output", OUTPUT_KEYS, ("topic", "type"), problems)
    out_topic = _topic(output["topic"], "output.topic", problems) if "topic" in output else ""
    status = _topic(output["status"], "output.status", problems) if "status" in output else None
    out_type = output.get("type", "")
    if "type" in output:
        if not (isinstance(out_type, str) and _TYPE.match(out_type)):
            problems.append(f"output.type: {out_type!r} is not a message type (pkg/msg/Type)")
        elif not known_output_type(out_type):
            problems.append(
                f"output.type: {out_type} has no output converter (built in: TwistStamped, "
                "JointTrajectory, Path; add one through the entry-point group "
                "lat_tuner.output_converters)"
            )
    match = OutputMatch.STAMP
    if "match" in output:
        match = _enum(OutputMatch, output["match"], "output.match", problems)
    parameters = spec.get("parameters") or {}
    if not isinstance(parameters, Mapping):
        problems.append(f"parameters: a mapping NAME: {{min, max}} or {{}}, got {parameters!r}")
        parameters = {}
    ranges = {str(name): _range(str(name), entry, problems) for name, entry in parameters.items()}
    fixed = spec.get("fixed") or {}
    if not isinstance(fixed, Mapping):
        problems.append(f"fixed: a mapping NAME: VALUE, got {fixed!r}")
        fixed = {}
    for name, value in fixed.items():
        if not isinstance(value, (bool, int, float, str)):
            problems.append(f"fixed.{name}: {value!r} is not a number, bool or string")
        if name in ranges:
            problems.append(f"fixed.{name}: also in parameters (searched or fixed, not both)")
    reset = Reset.CLOCK
    if "reset" in spec:
        reset = _enum(Reset, spec["reset"], "reset", problems)
    timeout = spec.get("timeout_s", DEFAULT_TIMEOUT_S)
    if not (_number(timeout) and math.isfinite(timeout) and timeout > 0):
        problems.append(f"timeout_s: {timeout!r} is not a number of seconds > 0")
        timeout = DEFAULT_TIMEOUT_S
    if problems:
        raise SpecError(source, problems)
    return PlannerSpec(
        source=source,
        command=tuple(str(a) for a in command),
        node=str(node),
        inputs=_inputs(topics, frame),
        output=Output(out_topic, str(out_type), match, status),
        parameters=ranges,
        fixed=dict(fixed),
        reset=reset,
        timeout_s=float(timeout),
    )


SHIPPED_SPECS = {
    "lat_planner": Path(__file__).parent / "shipped" / "lat_planner.yaml",
    "pure_pursuit_example": Path(__file__).parents[1] / "examples" / "pure_pursuit.yaml",
}


def resolve_spec(name_or_path: str, known_output_type: Callable[[str], bool]) -> PlannerSpec:
    """A spec file, or a shipped spec by its short name (:data:`SHIPPED_SPECS`)."""
    path = Path(name_or_path)
    if not path.exists() and name_or_path in SHIPPED_SPECS:
        return load_spec(SHIPPED_SPECS[name_or_path], known_output_type)
    if not path.exists():
        shipped = ", ".join(sorted(SHIPPED_SPECS))
        raise SpecError(name_or_path, [f"no such file, nor a shipped spec ({shipped})"])
    return load_spec(path, known_output_type)


def _inputs(topics: Mapping[str, str], frame: LaneFrame) -> Inputs:
    odometry, lane = (topics[key] for key in REQUIRED_INPUTS)
    accel, plan = (topics.get(key) for key in OPTIONAL_INPUTS)
    return Inputs(odometry, lane, frame, accel, plan)


def load_spec(path: str | Path, known_output_type: Callable[[str], bool]) -> PlannerSpec:
    """Read and check a spec file (phase one: nothing started)."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise SpecError(source, [f"cannot read it ({err.strerror or err})"]) from err
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise SpecError(source, [f"{where}not YAML ({getattr(err, 'problem', err)})"]) from err
    return parse_spec(document, source, known_output_type)


# -- phase two: against the running node ---------------------------------------


class ParameterKind(enum.Enum):
    DOUBLE = "double"
    INTEGER = "integer"
    OTHER = "other"  # bool, string, arrays: not searchable


@dataclass(frozen=True)
class DeclaredParameter:
    """A parameter as the running node declares it (its descriptor and value)."""

    name: str
    kind: ParameterKind
    value: Any
    low: float | None = None  # the descriptor's range, if any
    high: float | None = None
    type_text: str = ""  # the ROS type's name, for messages


@dataclass(frozen=True)
class SearchParameter:
    """One searched parameter: its range, scale, whether integer, and the node's default."""

    name: str
    low: float
    high: float
    scale: Scale
    integer: bool
    default: float | int

    def as_json(self) -> dict[str, object]:
        return {
            "name": self.name,
            "min": self.low,
            "max": self.high,
            "scale": self.scale.value,
            "type": "integer" if self.integer else "double",
            "default": self.default,
        }

    def typed(self, value: float) -> float | int:
        """``value`` in the descriptor's type (an integer parameter rounded)."""
        return round(value) if self.integer else float(value)


def search_space(
    spec: PlannerSpec, declared: Mapping[str, DeclaredParameter]
) -> list[SearchParameter]:
    """Phase two: the spec's parameters against the node's declarations; one
    :class:`SpecError` with every problem (undeclared, not numeric, no range)."""
    problems: list[str] = []
    space = []
    for name, given in spec.parameters.items():
        key = f"parameters.{name}"
        found = declared.get(name)
        if found is None:
            problems.append(f"{key}: node {spec.node} does not declare it")
            continue
        if found.kind is ParameterKind.OTHER:
            problems.append(f"{key}: not a number ({found.type_text or 'other'}): cannot search it")
            continue
        low, high = given.low, given.high
        if low is None or high is None:
            low, high = found.low, found.high
            if low is None or high is None:
                problems.append(
                    f"{key}: no range, neither in the spec ({{min, max}}) nor in the node's "
                    "descriptor"
                )
                continue
        if low >= high:
            problems.append(f"{key}: the descriptor's range [{low}, {high}] is empty")
            continue
        scale = given.scale or Scale.LINEAR
        if scale is Scale.LOG and low <= 0:
            problems.append(f"{key}: scale log needs min > 0, the range is [{low}, {high}]")
            continue
        integer = found.kind is ParameterKind.INTEGER
        space.append(SearchParameter(name, low, high, scale, integer, found.value))
    for name in spec.fixed:
        if name not in declared:
            problems.append(f"fixed.{name}: node {spec.node} does not declare it")
    if not space and not problems:
        problems.append("parameters: none to search")
    if problems:
        raise SpecError(spec.source, problems)
    return space
