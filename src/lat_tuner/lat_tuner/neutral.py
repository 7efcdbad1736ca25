"""The paper's neutral weights and the closed loop's deviations (paper section 5.2).

The paper made its DCFP sets A-J (Table 1) from "neutral" weights: it ran the
closed loop with "various reasonably chosen" CFPs, took the variance of the
error between the simulated and the desired states, and used the inverse
variances as weights (then multiplied them by random factors in [0.25, 4]).
Here the probe CFPs are the paper's own sets A-J with ``beta = 1`` (the
planners the paper chose as reasonable), each run over all the given
sections; the errors of every probe and section are pooled:

    w_i = 1 / var(x_i - x_des_i)  for d, theta, kappa, kappa_dot (rows k = 0..M-1)
    w_kappa_ddot = 1 / var(u*)   (inputs k = 0..M-2)

with ``x_des = [0, theta, kappa, kappa_dot]`` of the true centreline (eq. 11).
The same closed loop gives the mean and maximum absolute deviations of the
states from their desired values, the figures the paper reports for its
optimised planner on the test data (0.119 m, 5.86e-3, 0.591e-3, 1.33e-3).

The closed loop is :func:`lat_sim.closed_loop.simulation.run_closed_loop` with
the planner solved by :mod:`lat_planner.structured_qp` (Riccati recursion with
an exact active set: the OSQP planner's plan to 1e-9, design section 5), about
twenty times faster than OSQP at every step.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
from lat_planner.structured_qp import solve_plan
from lat_planner.weights import (
    WEIGHT_NAMES,
    CostFunctionParameters,
)
from lat_sim.closed_loop.reference_switch import planner_initial_state
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import ClosedLoopResult, run_closed_loop
from lat_sim.data.inputs import load_drive_sections
from lat_sim.errors import EvaluationError, SimError
from numpy.typing import NDArray

from lat_tuner.data import _is_bag
from lat_tuner.errors import TunerError
from lat_tuner.paper_sets import SET_NAMES, paper_dcfp

#: The probe planners: the paper's sets A-J (Table 1) with beta = 1.
PROBE_SETS = SET_NAMES
#: The paper's mean absolute deviations of d, theta, kappa, kappa_dot on its test data.
PAPER_MEAN_ABS_DEVIATIONS = (0.119, 5.86e-3, 0.591e-3, 1.33e-3)
#: ... and its maximum absolute deviations.
PAPER_MAX_ABS_DEVIATIONS = (0.646, 0.0472, 6.59e-3, 11.9e-3)


class Deviations(NamedTuple):
    """Absolute deviations of d, theta, kappa, kappa_dot from their desired values,
    pooled over all rows of all sections."""

    mean_abs: NDArray[np.float64]  # (4,)
    max_abs: NDArray[np.float64]  # (4,)
    rows: int


def load_all_sections(paths: Sequence[str | Path]) -> list[PreparedSection]:
    """Every section of the data, unsplit: a prepared folder with ``train/`` and
    ``test/`` (both), folders of ``.npz`` sections, raw bags and folders of bags."""
    expanded: list[Path] = []
    for path in map(Path, paths):
        if not path.exists():
            raise TunerError(f"{path}: no such file or directory")
        if (path / "train").is_dir() and (path / "test").is_dir():
            expanded += [path / "train", path / "test"]
        elif path.is_dir() and not _is_bag(path) and not any(path.glob("*.npz")):
            bags = sorted(p for p in path.iterdir() if _is_bag(p))
            if not bags:
                raise TunerError(f"{path}: holds neither bags nor prepared .npz sections")
            expanded += bags
        else:
            expanded.append(path)
    try:
        sections = load_drive_sections(expanded)
    except SimError as err:
        raise TunerError(str(err)) from err
    if not sections:
        raise TunerError(f"no sections in {', '.join(map(str, paths))}")
    return sections


def closed_loop(section: PreparedSection, cfp: CostFunctionParameters) -> ClosedLoopResult:
    """The closed loop of one section (eq. 10) with the structured planner at every step."""
    weights = cfp.weight_tuple()

    def first_input(k: int, state: NDArray[np.float64]) -> float:
        inputs, passes = solve_plan(
            section.v_plan[k],
            section.ref_plan[k],
            planner_initial_state(state, float(section.delta_d[k])),
            section.ts,
            weights,
            cfp.decay,
            section.u_min,
            section.u_max,
        )
        if passes < 0 or not np.isfinite(inputs[0]):
            raise EvaluationError(
                f"section {section.name!r}, step {k}: the planner's active set did not converge"
            )
        return float(inputs[0])

    return run_closed_loop(section, first_input)


def probe_cfps(names: Sequence[str] = PROBE_SETS) -> list[CostFunctionParameters]:
    """The probe planners: the paper's sets ``names`` as CFPs with beta = 1."""
    if not names:
        raise TunerError("at least one probe set is needed")
    return [paper_dcfp(name).as_planner_parameters(decay=1.0) for name in names]


def closed_loop_errors(
    sections: Sequence[PreparedSection], cfps: Sequence[CostFunctionParameters]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """State errors ``x - x_des`` (rows, 4) and inputs (rows - sections,) of every
    CFP on every section, pooled."""
    if not sections:
        raise TunerError("no sections to run the closed loop on")
    errors, inputs = [], []
    for cfp in cfps:
        for section in sections:
            run = closed_loop(section, cfp)
            errors.append(run.states - run.desired)
            inputs.append(run.inputs)
    return np.vstack(errors), np.concatenate(inputs)


def neutral_weights(
    sections: Sequence[PreparedSection], probes: Sequence[str] = PROBE_SETS
) -> NDArray[np.float64]:
    """The neutral weights (w_d, w_theta, w_kappa, w_kappa_dot, w_kappa_ddot): inverse
    variances of the closed-loop state errors and inputs of the probe planners."""
    errors, inputs = closed_loop_errors(sections, probe_cfps(probes))
    variance = np.append(np.var(errors, axis=0), np.var(inputs))
    if not np.all(np.isfinite(variance)) or np.any(variance <= 0.0):
        raise TunerError(f"the closed-loop errors have no usable variance: {variance}")
    return 1.0 / variance


def neutral_cfp(weights: Iterable[float]) -> dict[str, float]:
    """The weights as the planner's parameter names (the ``--json`` object)."""
    return {name: float(w) for name, w in zip(WEIGHT_NAMES, weights, strict=True)}


def deviations(sections: Sequence[PreparedSection], cfp: CostFunctionParameters) -> Deviations:
    """Mean and maximum absolute deviations of the states from their desired values
    of the planner ``cfp`` over ``sections`` (the paper's figures for its test data)."""
    errors, _ = closed_loop_errors(sections, [cfp])
    absolute = np.abs(errors)
    return Deviations(absolute.mean(axis=0), absolute.max(axis=0), int(absolute.shape[0]))
