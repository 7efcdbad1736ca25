"""What every node process of the workspace shares: its executor, the CDR typestore and
the rclpy form of the topic table (QoS profiles, message classes).

Large messages travel as serialized bytes and are decoded with rosbags'
CDR deserialiser (measured about 15 % more lock-step steps/s than rclpy's
``deserialize_message`` for ``nav_msgs/Path``); the typestore is built once.
"""

from __future__ import annotations

import importlib

import rclpy
import rclpy.executors
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.typesys import Stores, get_typestore

from lat_planner.topic_table import CycleMode, Durability, QosSpec, Reliability, Topic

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
