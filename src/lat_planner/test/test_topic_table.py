"""The one topic table: names, types, QoS per cycle mode, raw-bag names."""

from __future__ import annotations

import re

import pytest

from lat_planner import topic_table as tt


def test_every_name_is_relative_but_diagnostics() -> None:
    for topic in tt.TOPICS.values():
        assert topic is tt.DIAGNOSTICS or not topic.name.startswith("/"), topic.name
        assert re.fullmatch(r"\w+/msg/\w+", topic.type_name), topic.type_name


def test_inputs_are_reliable_in_lockstep_and_best_effort_in_timer_mode() -> None:
    for topic in tt.INPUTS:
        assert topic.direction is tt.Direction.INPUT
        assert topic.qos_in(tt.CycleMode.LOCKSTEP).reliability is tt.Reliability.RELIABLE
        assert topic.qos_in(tt.CycleMode.TIMER).reliability is tt.Reliability.BEST_EFFORT
    for topic in tt.OUTPUTS:
        assert topic.direction is tt.Direction.OUTPUT
        for mode in tt.CycleMode:
            assert topic.qos_in(mode).reliability is tt.Reliability.RELIABLE


def test_raw_bag_names_and_required_inputs() -> None:
    assert tt.ODOM.raw_bag_name == "/vehicle/odom"
    assert tt.LANE_MODEL.raw_bag_name == "/lane_model"
    assert [t.name for t in tt.INPUTS if t.required] == ["lane_model", "odom"]


@pytest.mark.parametrize(
    ("topic", "want"), [(tt.TRAJECTORY, "/car/lat_planner/trajectory"), (tt.ODOM, "odom")]
)
def test_planner_topic_as_another_node_names_it(topic: tt.Topic, want: str) -> None:
    assert tt.planner_topic("/car/lat_planner", topic) == want


def test_prepare_defaults_are_the_raw_bag_names() -> None:
    from lat_sim.cli.prepare import build_parser

    args = build_parser().parse_args(["bag", "-o", "out"])
    assert (args.odom_topic, args.lane_topic) == (tt.ODOM.raw_bag_name, tt.LANE_MODEL.raw_bag_name)
