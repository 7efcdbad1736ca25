"""What every node process of the workspace shares: its executor, the CDR typestore and
the rclpy form of the topic table (QoS profiles, message classes).

Large messages travel as serialized bytes and are decoded with rosbags'
CDR deserialiser (measured about 15 % more lock-step steps/s than rclpy's
``deserialize_message`` for ``nav_msgs/Path``); the typestore is built once.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

import rclpy
import rclpy.executors
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.typesys import Stores, get_typestore

from lat_planner.topic_table import CycleMode, Durability, QosSpec, Reliability, Topic

# Fast DDS profiles for the lock-step replays: a reliable writer's heartbeat every 1 ms and
# a reader's immediate reply, so a published message is acknowledged in about 1 ms, not
# after Fast DDS's default 3 s heartbeat period (the generic replay waits for the lane's
# acknowledgement before it sends the step's odometry; design section 11). Fast DDS reads
# the file once, when the process's first ROS context starts: every ROS-facing module of
# the workspace imports this one first, so it is set before that; a profile file the user
# set is kept. Node processes the tool starts get it too (lat_planner.node_process).
FASTDDS_PROFILES = Path(__file__).with_name("fastdds_lockstep.xml")
FASTDDS_PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
os.environ.setdefault(FASTDDS_PROFILES_ENV, str(FASTDDS_PROFILES))

CDR_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
EXECUTORS = ("events", "single_threaded")


def make_executor(
    name: str, context: rclpy.context.Context | None = None
) -> rclpy.executors.Executor:
    """``events``: rclpy's C++ EventsExecutor (rclpy.experimental, several times less
    overhead per callback); ``single_threaded``: the classic Python executor."""
    if name == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return rclpy.executors.SingleThreadedExecutor(context=context)


def qos_profile(spec: QosSpec) -> QoSProfile:
    """The rclpy profile of a topic-table QoS (:mod:`lat_planner.topic_table`)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=spec.depth,
        reliability=(
            ReliabilityPolicy.RELIABLE
            if spec.reliability is Reliability.RELIABLE
            else ReliabilityPolicy.BEST_EFFORT
        ),
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL
            if spec.durability is Durability.TRANSIENT_LOCAL
            else DurabilityPolicy.VOLATILE
        ),
    )


def topic_qos(topic: Topic, mode: CycleMode = CycleMode.LOCKSTEP) -> QoSProfile:
    """The rclpy profile of ``topic`` in cycle mode ``mode``."""
    return qos_profile(topic.qos_in(mode))


def message_class(topic: Topic) -> type:
    """The rclpy message class of a topic-table row (``pkg/msg/Type`` -> ``pkg.msg.Type``)."""
    package, _, type_name = topic.type_name.split("/")
    message: type = getattr(importlib.import_module(f"{package}.msg"), type_name)
    return message
