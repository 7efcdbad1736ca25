"""Evaluators of the tuning objective: the cost J of a CFP over prepared sections.

``reference``: the closed loop of :mod:`closed_loop`, OSQP at every step.
``fast``: :mod:`fast_evaluator` (Riccati + exact active set, compiled), equal
to the reference to 1e-6 relative in J (held by tests).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import NamedTuple

from lat_planner.qp_solver import OsqpSolver
from lat_planner.weights import CostFunctionParameters, DesiredCostFunctionParameters

from .closed_loop import simulate_section
from .cost import closed_loop_cost
from .errors import EvaluationError
from .section import PreparedSection

EVALUATORS = ("reference", "fast")


class SectionCost(NamedTuple):
    name: str
    steps: int
    cost: float


class Evaluation(NamedTuple):
    total_cost: float
    sections: list[SectionCost]
    wall_time_s: float

    def as_json(self) -> dict[str, object]:
        """The JSON object of ``lat_sim evaluate --json`` (DESIGN section 7)."""
        return {
            "total_cost": self.total_cost,
            "sections": [s._asdict() for s in self.sections],
        }


def evaluate_reference(
    sections: Sequence[PreparedSection],
    cfp: CostFunctionParameters,
    dcfp: DesiredCostFunctionParameters,
) -> Evaluation:
    """J of ``cfp`` summed over ``sections`` with OSQP at every planning step."""
    start = time.perf_counter()
    solver = OsqpSolver()
    costs = []
    for section in sections:
        result = simulate_section(section, cfp, solver)
        cost = closed_loop_cost(result.states, result.desired, result.inputs, dcfp)
        if not math.isfinite(cost):
            raise EvaluationError(
                f"section {section.name!r}: cost J is not finite ({cost!r}); "
                "the closed loop diverged"
            )
        costs.append(SectionCost(section.name, section.steps, cost))
    total = float(sum(c.cost for c in costs))
    return Evaluation(total, costs, time.perf_counter() - start)


def evaluate(
    sections: Sequence[PreparedSection],
    cfp: CostFunctionParameters,
    dcfp: DesiredCostFunctionParameters,
    evaluator: str = "reference",
) -> Evaluation:
    """Dispatch to the named evaluator."""
    if evaluator == "reference":
        return evaluate_reference(sections, cfp, dcfp)
    if evaluator == "fast":
        from .fast_evaluator import evaluate_fast  # compiled on first use

        return evaluate_fast(sections, cfp, dcfp)
    raise ValueError(f"unknown evaluator {evaluator!r}; choose one of {', '.join(EVALUATORS)}")
