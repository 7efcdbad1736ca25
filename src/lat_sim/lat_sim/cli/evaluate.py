"""``lat_sim evaluate``: the closed-loop cost J of a CFP on prepared sections.

Example::

    evaluate --prepared out/sections --cfp 14.9,3.38e4,1.61e6,2.34e5,8.46e3,1 \
             --dcfp 14.9,3.38e4,1.61e6,2.34e5,8.46e3 --json
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

from lat_planner.process_signals import TerminatedError, stop_status

from lat_sim.cli.arguments import OneLineArgumentParser, cfp_argument, dcfp_argument, fail
from lat_sim.closed_loop.evaluation import Evaluation
from lat_sim.closed_loop.evaluators import EVALUATORS, evaluate
from lat_sim.closed_loop.section import check_one_planner, load_sections
from lat_sim.errors import SimError

PROG = "lat_sim evaluate"


def build_parser() -> OneLineArgumentParser:
    parser = OneLineArgumentParser(
        prog=PROG,
        description="Closed-loop cost J (paper eq. 11) of a planner CFP on prepared sections.",
    )
    parser.add_argument(
        "--prepared",
        required=True,
        nargs="+",
        metavar="NPZ_OR_DIR",
        help="prepared-section .npz files or directories of them",
    )
    parser.add_argument(
        "--cfp",
        required=True,
        type=cfp_argument,
        metavar="W_D,W_THETA,W_KAPPA,W_KAPPA_DOT,W_KAPPA_DDOT,BETA",
        help="planner weights and decay",
    )
    parser.add_argument(
        "--dcfp",
        required=True,
        type=dcfp_argument,
        metavar="W_D,W_THETA,W_KAPPA,W_KAPPA_DOT,W_KAPPA_DDOT",
        help="desired weights of the closed-loop cost",
    )
    parser.add_argument(
        "--evaluator",
        choices=EVALUATORS,
        default="reference",
        help="reference: OSQP at every planning step (default); fast: Riccati + exact "
        "active set, compiled, equal to reference to 1e-6",
    )
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    return parser


def format_table(result: Evaluation) -> str:
    width = max([len("section")] + [len(s.name) for s in result.sections])
    lines = [f"{'section':<{width}}  {'steps':>6}  {'cost J':>14}"]
    lines += [f"{s.name:<{width}}  {s.steps:>6d}  {s.cost:>14.6f}" for s in result.sections]
    steps = sum(s.steps for s in result.sections)
    lines.append(f"{'total':<{width}}  {steps:>6d}  {result.total_cost:>14.6f}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        sections = load_sections(args.prepared)
        check_one_planner(sections, planner_settings=False)  # a CFP is any Ts's
        result = evaluate(sections, args.cfp, args.dcfp, args.evaluator)
    except SimError as err:
        fail(PROG, str(err))
    except (KeyboardInterrupt, TerminatedError) as stop:
        word, status = stop_status(stop)
        fail(PROG, word, status)
    if args.json:
        print(json.dumps(result.as_json()))
    else:
        print(format_table(result))
        print(f"({result.wall_time_s:.2f} s, evaluator {args.evaluator})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
