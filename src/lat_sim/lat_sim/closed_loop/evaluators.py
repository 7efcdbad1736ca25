"""Evaluators of the tuning objective: the cost J of a CFP over prepared sections.

``reference``: the closed loop of :mod:`closed_loop`, OSQP at every step.
``fast``: :mod:`fast_evaluator` (Riccati + exact active set, compiled), equal
to the reference to 1e-6 relative in J (held by tests).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from lat_planner.qp_solver import OsqpSolver
from lat_planner.weights import DesiredCostFunctionParameters, PlannerWeights

from lat_sim.closed_loop.cost import settle_rows
from lat_sim.closed_loop.evaluation import Evaluation, section_cost, total
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import simulate_section

EVALUATORS = ("reference", "fast")


def evaluate_reference(
    sections: Sequence[PreparedSection],
    cfp: PlannerWeights,
    dcfp: DesiredCostFunctionParameters,
    settle_s: float = 0.0,
) -> Evaluation:
    """J of ``cfp`` summed over ``sections`` with OSQP at every planning step; J leaves out
    the first ``settle_s`` seconds of each section (``--settle``; the loop runs them)."""
    start = time.perf_counter()
    solver = OsqpSolver()
    costs = [
        section_cost(
            section.name,
            simulate_section(section, cfp, solver),
            dcfp,
            settle_rows(settle_s, section.ts),
        )
        for section in sections
    ]
    return total(costs, time.perf_counter() - start)


def evaluate(
    sections: Sequence[PreparedSection],
    cfp: PlannerWeights,
    dcfp: DesiredCostFunctionParameters,
    evaluator: str = "reference",
    settle_s: float = 0.0,
) -> Evaluation:
    """Dispatch to the named evaluator."""
    if evaluator == "reference":
        return evaluate_reference(sections, cfp, dcfp, settle_s)
    if evaluator == "fast":
        from lat_sim.closed_loop.fast_evaluator import evaluate_fast  # compiled on first use

        return evaluate_fast(sections, cfp, dcfp, settle_s)
    raise ValueError(f"unknown evaluator {evaluator!r}; choose one of {', '.join(EVALUATORS)}")
