"""Validation of a tuning through a real planner node (``tune --validate-ros``).

The tuned weights are set on a freshly started, installed planner node through
its standard parameter services (what ``ros2 param set`` uses) and the data are
replayed through it in lock-step (:class:`lat_tuner.backends.ros_pairs.RosBackend`,
one pair). Its J must equal the offline reference evaluator's J of the same CFP
to the contract "ROS == offline" (design section 5, 1e-3 relative): a mismatch
is an error, which is how "parameter accepted but never applied" shows.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from lat_planner.weights import CostFunctionParameters, DesiredCostFunctionParameters
from lat_sim.closed_loop.evaluators import evaluate_reference
from lat_sim.closed_loop.section import PreparedSection

from lat_tuner.errors import TunerError

ROS_EQUALS_OFFLINE_RTOL = 1e-3


class RosValidationError(TunerError):
    """The planner node's J differs from the offline J by more than the contract."""


class RosValidation(NamedTuple):
    node: str
    sections: int
    steps: int
    ros_cost: float
    offline_cost: float
    relative_difference: float

    def as_json(self) -> dict[str, object]:
        return {**self._asdict(), "contract_rtol": ROS_EQUALS_OFFLINE_RTOL}


def validate_over_ros(
    sections: Sequence[PreparedSection],
    cfp: CostFunctionParameters,
    dcfp: DesiredCostFunctionParameters,
    timeout_s: float = 5.0,
) -> RosValidation:
    """J of ``cfp`` over ``sections`` through a planner node and offline; raise
    :class:`RosValidationError` if they differ by more than the contract."""
    from lat_tuner.backends.ros_pairs import RosBackend

    backend = RosBackend(sections, dcfp, workers=1, timeout_s=timeout_s)
    try:
        node = backend.node_names[0]
        ros_cost = float(backend.costs(np.array([cfp.as_tuple()]))[0])
    finally:
        backend.close()
    offline_cost = evaluate_reference(sections, cfp, dcfp).total_cost
    difference = abs(ros_cost - offline_cost) / abs(offline_cost)
    result = RosValidation(
        node, len(sections), sum(s.steps for s in sections), ros_cost, offline_cost, difference
    )
    if not difference <= ROS_EQUALS_OFFLINE_RTOL:
        raise RosValidationError(
            f"the planner node {node} gives J = {ros_cost:.6g} with the tuned parameters, "
            f"offline J = {offline_cost:.6g}: relative difference {difference:.3g} exceeds "
            f"{ROS_EQUALS_OFFLINE_RTOL:g} (were the parameters applied?)"
        )
    return result
