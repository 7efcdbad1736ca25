"""``lat_sim replay``: lock-step replay of bags through a running ``lat_planner`` node,
or (``--planner SPEC``) through any planner node that it starts and stops itself.

Example (two shells, same ``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)::

    planner --ros-args --params-file install/lat_planner/share/lat_planner/config/planner.yaml
    replay bags/comma2k19_example1 --dcfp 14.9,3.38e4,1.61e6,2.34e5,8.46e3 --json

BAG is a raw bag (prepared in memory with ``lat_sim.data.prepare.prepare_drive``,
default options) or prepared ``.npz`` sections (a file or a directory). It
prints the JSON of ``lat_sim evaluate``; with the planner's CFP the same as
``evaluate --cfp`` it gives the same cost to the "ROS == offline" contract
(1e-3 relative; measured 2.5e-5 to 2.2e-4 on the sample bags): the planner
projects the vehicle onto the lane estimate, offline uses the precomputed
``delta_d`` (README, "ROS == offline"; the rounding of the messages themselves,
in ``lat_planner.ros.topics``, is far smaller).
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from lat_planner.command_line import fail_lines
from lat_planner.process_signals import TerminatedError, sigterm_raises, stop_status
from rclpy.utilities import remove_ros_args

from lat_sim.cli.arguments import (
    OneLineArgumentParser,
    dcfp_argument,
    fail,
    positive_float,
    positive_int,
    warn,
)
from lat_sim.cli.evaluate import format_table
from lat_sim.cli.ros_session import ros_session
from lat_sim.closed_loop.evaluation import Evaluation
from lat_sim.closed_loop.section import check_one_planner
from lat_sim.data.inputs import load_drive_sections
from lat_sim.errors import SimError

PROG = "lat_sim replay"


def build_parser(prog: str = PROG) -> OneLineArgumentParser:
    parser = OneLineArgumentParser(
        prog=prog,
        description="Lock-step replay through the running lat_planner node; prints the cost J "
        "as `lat_sim evaluate` does. ROS arguments go after --ros-args.",
    )
    parser.add_argument(
        "bags", nargs="+", type=Path, metavar="BAG", help="raw bag, or prepared .npz / dir"
    )
    parser.add_argument(
        "--dcfp",
        required=True,
        type=dcfp_argument,
        metavar="W_D,W_THETA,W_KAPPA,W_KAPPA_DOT,W_KAPPA_DDOT",
    )
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    parser.add_argument(
        "--timeout", type=positive_float, default=5.0, metavar="S", help="wait per step (default 5)"
    )
    parser.add_argument(
        "--connect-timeout",
        type=positive_float,
        default=20.0,
        metavar="S",
        help="wait for the planner (default 20)",
    )
    parser.add_argument(
        "--rate",
        type=positive_float,
        default=None,
        help="pace: 1 = real time (default: as fast as possible)",
    )
    parser.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="OUT_BAG",
        help="write an MCAP bag of all traffic",
    )
    parser.add_argument(
        "--max-steps",
        type=positive_int,
        default=None,
        metavar="K",
        help="first K rows of each section only",
    )
    parser.add_argument(
        "--planner-node",
        default="lat_planner",
        help="the planner node's name, relative to this node's namespace (default lat_planner): "
        "its trajectory is <name>/trajectory, its parameters are checked",
    )
    parser.add_argument(
        "--planner",
        metavar="SPEC",
        help="a planner spec (YAML, or a shipped one: lat_planner, pure_pursuit_example): "
        "the node is started and stopped by the replay itself (docs/planner_spec.md)",
    )
    parser.add_argument(
        "--params-file",
        type=Path,
        metavar="FILE",
        help="with --planner: a ROS parameter file the node starts with (e.g. tuned.yaml)",
    )
    parser.add_argument(
        "--no-parameter-check",
        action="store_true",
        help="skip checking the planner's N, Ts and bounds",
    )
    return parser


def main(argv: Sequence[str] | None = None, prog: str = PROG) -> int:
    full = ["replay", *(sys.argv[1:] if argv is None else argv)]
    args = build_parser(prog).parse_args(remove_ros_args(full)[1:])
    if args.record is not None and args.record.exists():
        fail(prog, f"--record {args.record}: exists already, not overwriting", 2)
    if args.planner is not None:
        return replay_planner(args, prog)
    if args.params_file is not None:
        fail(prog, "--params-file goes with --planner (a running planner has its own)", 2)
    from lat_sim.ros import sim_node

    try:
        sections = load_drive_sections(args.bags, functools.partial(warn, prog))
        check_one_planner(sections)  # one planner node serves them all
        sim_node.planner_parameters_for(sections)
    except SimError as err:
        fail(prog, str(err))

    def make_node(context: object) -> sim_node.SimNode:
        return sim_node.SimNode(
            record=args.record is not None, context=context, planner_node=args.planner_node
        )

    with ros_session(prog, full, make_node, args.record) as node:
        node.wait_for_planner(args.connect_timeout)
        if not args.no_parameter_check:
            node.check_planner_parameters(None, sections[0], args.connect_timeout)
        result = sim_node.replay(node, sections, args.dcfp, args.timeout, args.rate, args.max_steps)
    print_result(result, args.json, "lock-step ROS replay")
    return 0


def print_result(result: Evaluation, as_json: bool, what: str) -> None:
    if as_json:
        print(json.dumps(result.as_json()))
    else:
        print(format_table(result))
        print(f"({result.wall_time_s:.2f} s, {what})", file=sys.stderr)


def replay_planner(args: argparse.Namespace, prog: str) -> int:
    """``--planner SPEC``: the node started, replayed through and stopped here."""
    from lat_sim.planners.converters import is_known_output_type
    from lat_sim.planners.spec import SpecError, resolve_spec

    refused = [
        option
        for option, given in (
            ("--record", args.record is not None),
            ("--rate", args.rate is not None),
            ("--planner-node", args.planner_node != "lat_planner"),
        )
        if given
    ]
    if refused:
        fail(prog, f"{', '.join(refused)} cannot go with --planner (the spec says the node)", 2)
    if args.params_file is not None and not args.params_file.is_file():
        fail(prog, f"--params-file {args.params_file}: no such file", 2)
    try:
        spec = resolve_spec(args.planner, is_known_output_type)
        sections = load_drive_sections(args.bags, functools.partial(warn, prog))
        for section in sections:
            if section.geometry is None:
                raise SimError(
                    f"section {section.name!r} has no geometry (centre line and lane "
                    "estimates) for a replay: replay the bag, or prepare it again"
                )
    except SpecError as err:
        fail_lines(prog, [f"{err.source}: {p}" for p in err.problems], 2)
    except SimError as err:
        fail(prog, str(err))
    from lat_sim.ros.planner_session import PlannerSession

    with sigterm_raises():
        try:
            with PlannerSession(spec, params_file=args.params_file) as session:
                result = session.evaluate(sections, args.dcfp, rows=args.max_steps)
        except SimError as err:
            fail(prog, str(err))
        except (KeyboardInterrupt, TerminatedError) as stop:
            word, status = stop_status(stop)
            fail(prog, f"{word}; the planner node is stopped, nothing was printed", status)
    print_result(result, args.json, f"lock-step replay through {spec.node}")
    return 0


def sim_main(argv: Sequence[str] | None = None) -> int:
    """``sim``: the lock-step simulation node's executable, the same as ``lat_sim replay``."""
    return main(argv, prog="lat_sim sim")


if __name__ == "__main__":
    raise SystemExit(main())
