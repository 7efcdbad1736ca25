"""The paper's tuning problem (eq. 10) as a box in five search variables.

w_kappa_ddot is fixed to 1 (the argmin of eq. 3 is invariant to scaling all
weights); the other four weights are searched as log10 in [-8, 8], the decay
beta in [0.5, 1]. The start is beta = 1 and the DCFP scaled so that its
w_kappa_ddot is 1.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np
from lat_planner.planner_parameters import PARAMETER_SPECS
from lat_planner.weights import (
    CFP_WIDTH,
    DECAY,
    W_D,
    W_KAPPA_DDOT,
    WEIGHT_NAMES,
    CostFunctionParameters,
    DesiredCostFunctionParameters,
    SpeedScheduledCFP,
)
from numpy.typing import ArrayLike, NDArray

VARIABLE_NAMES = (
    "log10_w_lateral_offset",
    "log10_w_heading",
    "log10_w_curvature",
    "log10_w_curvature_rate",
    "decay",
)
LOG10_WEIGHT_BOUNDS = (-8.0, 8.0)
DECAY_BOUNDS = (0.5, 1.0)
BOUNDS = (LOG10_WEIGHT_BOUNDS,) * 4 + (DECAY_BOUNDS,)


def cfp_rows(variables: ArrayLike) -> NDArray[np.float64]:
    """(P, 5) search variables to (P, 6) CFP rows ``(w_d, .., w_kappa_ddot=1, beta)``."""
    x = np.atleast_2d(np.asarray(variables, dtype=np.float64))
    rows = np.empty((x.shape[0], CFP_WIDTH))
    rows[:, W_D : W_KAPPA_DDOT] = 10.0 ** x[:, :4]
    rows[:, W_KAPPA_DDOT] = 1.0
    rows[:, DECAY] = x[:, 4]
    return rows


def cfp_from_variables(variables: ArrayLike) -> CostFunctionParameters:
    return CostFunctionParameters(*map(float, cfp_rows(variables)[0]))


def initial_variables(dcfp: DesiredCostFunctionParameters) -> NDArray[np.float64]:
    """beta = 1 and the DCFP scaled to w_kappa_ddot = 1 (clipped into the box)."""
    weights = np.array(dcfp.as_tuple()[:4]) / dcfp.w_curvature_accel  # all > 0 (eq. 13)
    logs = np.clip(np.log10(weights), *LOG10_WEIGHT_BOUNDS)
    return np.append(logs, 1.0)


# Either kind of planner weights; scaled_like gives back the kind it was given.
PlannerWeightsT = TypeVar("PlannerWeightsT", CostFunctionParameters, SpeedScheduledCFP)


def scaled_like(cfp: PlannerWeightsT, dcfp: DesiredCostFunctionParameters) -> PlannerWeightsT:
    """``cfp`` with all weights scaled so that w_kappa_ddot equals the DCFP's.

    The paper reports tuned weights this way (Table 2) so that they compare
    with the DCFP; the planner's behaviour does not change. If the scaled
    weights would leave the planner node's parameter ranges (a search at the
    corner of the box times a large DCFP weight), ``cfp`` is kept as it is,
    so that tuned.yaml always loads.
    """
    factor = dcfp.w_curvature_accel / cfp.w_curvature_accel
    if not math.isfinite(factor) or factor <= 0:
        return cfp
    scaled = cfp.scaled(factor)
    for name in WEIGHT_NAMES:
        spec = PARAMETER_SPECS[name]
        value = getattr(scaled, name)
        for element in value if isinstance(value, tuple) else (value,):
            if not spec.low < element <= spec.high:
                return cfp
    return scaled
