"""The one topic table of the planner graph (design section 4); imports no ROS.

For each topic: its relative name (remappable; ``~/`` is the planner node's own
namespace), the message type it carries, whether it is a planner input or
output, its QoS in each cycle mode, and the name raw bags use where that
differs. The nodes (planner, sim, play), the replay benchmark and ``prepare``'s
defaults read names, types and QoS from here; the ROS shells turn a
:class:`QosSpec` into an rclpy profile (:func:`lat_planner.ros.qos.qos_profile`).

QoS rules: in ``lockstep`` (replays, play, the ros backend) every topic is
RELIABLE, depth 10, volatile, as before the cycle modes existed: a replay loses
nothing. In ``timer`` (a vehicle) the planner's inputs are BEST_EFFORT, depth
5: a BEST_EFFORT subscription connects to BEST_EFFORT (sensor-data) and to
RELIABLE publishers alike, and a planner that plans from the newest message has
no use for old ones; its outputs stay RELIABLE (a controller subscribing
RELIABLE or BEST_EFFORT connects to them).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType


class CycleMode(enum.Enum):
    """When the planner plans (the start-up parameter ``cycle_mode``)."""

    LOCKSTEP = "lockstep"  # a stamp once its inputs with that stamp have arrived
    TIMER = "timer"  # every sample_time on the node's clock, from the newest fresh inputs


CYCLE_MODES = tuple(m.value for m in CycleMode)


class Direction(enum.Enum):
    """Which way a topic goes, seen from the planner node."""

    INPUT = "input"
    OUTPUT = "output"


class Reliability(enum.Enum):
    RELIABLE = "reliable"
    BEST_EFFORT = "best_effort"


class Durability(enum.Enum):
    VOLATILE = "volatile"
    TRANSIENT_LOCAL = "transient_local"


@dataclass(frozen=True)
class QosSpec:
    """A topic's QoS as plain values (history KEEP_LAST of ``depth``)."""

    reliability: Reliability
    depth: int
    durability: Durability = Durability.VOLATILE


RELIABLE_10 = QosSpec(Reliability.RELIABLE, 10)
SENSOR_INPUT = QosSpec(Reliability.BEST_EFFORT, 5)
LATCHED = QosSpec(Reliability.RELIABLE, 1, Durability.TRANSIENT_LOCAL)


@dataclass(frozen=True)
class Topic:
    """One row of the table.

    Attributes:
        name: the relative name (``~/x``: in the planner node's namespace).
        type_name: the message type, ``pkg/msg/Type``.
        direction: planner input or output.
        qos: the QoS per cycle mode.
        raw_bag_name: the topic's name in raw bags, where it differs from ``name``.
        required: whether a timer-mode cycle needs it (the others are optional).
    """

    name: str
    type_name: str
    direction: Direction
    qos: Mapping[CycleMode, QosSpec]
    raw_bag_name: str | None = None
    required: bool = True

    def qos_in(self, mode: CycleMode) -> QosSpec:
        return self.qos[mode]


def _modes(lockstep: QosSpec, timer: QosSpec) -> Mapping[CycleMode, QosSpec]:
    return MappingProxyType({CycleMode.LOCKSTEP: lockstep, CycleMode.TIMER: timer})


_INPUT_QOS = _modes(RELIABLE_10, SENSOR_INPUT)
_OUTPUT_QOS = _modes(RELIABLE_10, RELIABLE_10)

ODOM = Topic(
    "odom", "nav_msgs/msg/Odometry", Direction.INPUT, _INPUT_QOS, raw_bag_name="/vehicle/odom"
)
LANE_MODEL = Topic(
    "lane_model", "nav_msgs/msg/Path", Direction.INPUT, _INPUT_QOS, raw_bag_name="/lane_model"
)
LONGITUDINAL_PLAN = Topic(
    "longitudinal_plan",
    "trajectory_msgs/msg/JointTrajectory",
    Direction.INPUT,
    _INPUT_QOS,
    required=False,  # timer mode: a constant-acceleration profile without one
)
ACCEL = Topic(
    "accel",
    "geometry_msgs/msg/AccelWithCovarianceStamped",
    Direction.INPUT,
    _INPUT_QOS,
    required=False,
)
TRAJECTORY = Topic(
    "~/trajectory", "trajectory_msgs/msg/JointTrajectory", Direction.OUTPUT, _OUTPUT_QOS
)
PATH = Topic("~/path", "nav_msgs/msg/Path", Direction.OUTPUT, _OUTPUT_QOS, required=False)
CYCLE_STATUS = Topic(
    "~/cycle_status", "diagnostic_msgs/msg/DiagnosticArray", Direction.OUTPUT, _OUTPUT_QOS
)
DIAGNOSTICS = Topic(
    "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", Direction.OUTPUT, _OUTPUT_QOS
)

#: The planner's inputs, in the order a lock-step step publishes them (lane first).
INPUTS: tuple[Topic, ...] = (LANE_MODEL, ODOM, ACCEL, LONGITUDINAL_PLAN)
OUTPUTS: tuple[Topic, ...] = (TRAJECTORY, PATH, CYCLE_STATUS, DIAGNOSTICS)
TOPICS: Mapping[str, Topic] = MappingProxyType({t.name: t for t in (*INPUTS, *OUTPUTS)})


def planner_topic(node_name: str, topic: Topic) -> str:
    """A planner output's name as another node writes it (``~/x`` -> ``node_name/x``)."""
    if not topic.name.startswith("~/"):
        return topic.name
    return f"{node_name}/{topic.name[2:]}"
