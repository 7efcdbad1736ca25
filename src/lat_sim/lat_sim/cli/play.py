"""``lat_sim play BAG``: a raw bag's topics, open loop, through the running planner.

Prints how many of the bag's Ts steps got a plan and why the others did not
(``--json``: one object); ``--record OUT`` writes an MCAP bag of the inputs,
the planner's outputs and ``/tf`` for Foxglove. Exit 1 with one line on
stderr if the bag cannot be read or the planner does not answer.
"""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from rclpy.utilities import remove_ros_args

from lat_sim.cli.arguments import OneLineArgumentParser, fail, positive_float, positive_int, warn
from lat_sim.cli.ros_session import ros_session
from lat_sim.data.bag_types import BagTopics

PROG = "lat_sim play"


def build_parser(prog: str = PROG) -> OneLineArgumentParser:
    parser = OneLineArgumentParser(
        prog=prog,
        description="Feed a raw bag's odometry and lane models (plus the longitudinal plan from "
        "its recorded speeds) through the running lat_planner, step by step. ROS arguments go "
        "after --ros-args (e.g. -r __ns:=/car1).",
    )
    parser.add_argument("bag", type=Path, metavar="BAG", help="raw bag (rosbag2 MCAP or sqlite3)")
    parser.add_argument("--record", type=Path, default=None, metavar="OUT_BAG")
    parser.add_argument(
        "--rate", type=positive_float, default=None, help="1 = real time (default: lock-step)"
    )
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    parser.add_argument(
        "--timeout", type=positive_float, default=5.0, metavar="S", help="wait per step"
    )
    parser.add_argument("--connect-timeout", type=positive_float, default=20.0, metavar="S")
    parser.add_argument("--max-steps", type=positive_int, default=None, metavar="K")
    parser.add_argument("--odom-topic", default=BagTopics().odometry)
    parser.add_argument("--lane-topic", default=BagTopics().lane_model)
    parser.add_argument("--frame", default=BagTopics().frame)
    parser.add_argument("--planner-node", default="lat_planner")
    return parser


def main(argv: Sequence[str] | None = None, prog: str = PROG) -> int:
    full = ["play", *(sys.argv[1:] if argv is None else argv)]
    args = build_parser(prog).parse_args(remove_ros_args(full)[1:])
    if args.record is not None and args.record.exists():
        fail(prog, f"--record {args.record}: exists already, not overwriting", 2)
    from lat_sim.ros.play import PlayNode

    topics = BagTopics(odometry=args.odom_topic, lane_model=args.lane_topic, frame=args.frame)

    def make_node(context: object) -> PlayNode:
        return PlayNode(
            record=args.record is not None, context=context, planner_node=args.planner_node
        )

    with ros_session(prog, full, make_node, args.record) as node:
        node.wait_for_planner(args.connect_timeout)
        names = ["horizon_steps", "sample_time"]
        settings = node.get_planner_parameters(names, args.connect_timeout)
        result = node.play(
            args.bag,
            int(settings["horizon_steps"]),
            float(settings["sample_time"]),
            topics,
            args.timeout,
            args.rate,
            args.max_steps,
            functools.partial(warn, prog),
        )
    if args.json:
        print(json.dumps(result.as_json()))
    else:
        print(
            f"{args.bag}: {result.planned} of {result.steps} steps planned "
            f"({100 * result.planned / max(result.steps, 1):.1f} %)"
        )
        for reason, count in sorted(result.skipped.items(), key=lambda x: -x[1]):
            print(f"  {count:5d} skipped: {reason}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
