"""What an evaluator returns: the cost J of a CFP per section and in total.

The JSON form is the contract of ``lat_sim evaluate --json`` and
``lat_sim replay --json`` (design section 7).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from lat_planner.weights import DesiredCostFunctionParameters

from lat_sim.closed_loop.cost import closed_loop_cost
from lat_sim.closed_loop.simulation import ClosedLoopResult
from lat_sim.errors import EvaluationError


class SectionCost(NamedTuple):
    name: str
    steps: int
    cost: float


class Evaluation(NamedTuple):
    total_cost: float
    sections: list[SectionCost]
    wall_time_s: float

    def as_json(self) -> dict[str, object]:
        """The JSON object of ``lat_sim evaluate --json`` (design section 7)."""
        return {
            "total_cost": self.total_cost,
            "sections": [s._asdict() for s in self.sections],
        }


def section_cost(
    name: str,
    result: ClosedLoopResult,
    dcfp: DesiredCostFunctionParameters,
    first_row: int = 0,
) -> SectionCost:
    """J of one section's closed loop (paper eq. 11) from row ``first_row`` on
    (``--settle``, :func:`lat_sim.closed_loop.cost.settle_rows`); a non-finite J is an
    error naming the section (the closed loop diverged), never a number that poisons a sum."""
    cost = closed_loop_cost(result.states, result.desired, result.inputs, dcfp, first_row)
    if not math.isfinite(cost):
        raise EvaluationError(
            f"section {name!r}: cost J is not finite ({cost!r}); the closed loop diverged"
        )
    return SectionCost(name, int(result.states.shape[0]), cost)


def total(costs: list[SectionCost], wall_time_s: float) -> Evaluation:
    """The evaluation of a list of section costs: J summed over sections (eq. 10)."""
    return Evaluation(float(sum(c.cost for c in costs)), costs, wall_time_s)
