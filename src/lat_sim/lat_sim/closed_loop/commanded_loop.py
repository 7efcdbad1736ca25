"""The closed loop of a planner that commands a curvature (design section 11).

This project's planner gives the first input kappa_ddot of its plan, and the loop is
:func:`lat_sim.closed_loop.simulation.run_closed_loop` (paper eq. 10). A planner node
the project did not write commands a curvature instead (a twist, a path, a steering
angle: :mod:`lat_sim.planners.converters`). The vehicle's curvature then follows the
command as a ramp over one sample: kappa_dot over step k is ``(kappa_cmd - kappa_k) /
Ts`` and kappa reaches the command at k+1; d and theta integrate that ramp by eq. 1 along
the true centreline. The input of eq. 11's ``w_kappa_ddot`` term is the change of
kappa_dot per sample, ``(kappa_dot_{k+1} - kappa_dot_k) / Ts``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from lat_planner.vehicle_model import discrete_model
from numpy.typing import NDArray

from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import ClosedLoopResult, simulate_step
from lat_sim.planners.converters import Command

CommandFunction = Callable[[int, NDArray[np.float64]], Command]
"""``(k, x_k) -> command``: what the planner commands at step k from simulated state x_k."""


def curvature_command_step(
    section: PreparedSection, k: int, state: NDArray[np.float64], curvature: float
) -> tuple[NDArray[np.float64], float]:
    """x_{k+1} for a commanded curvature (module docstring), and the equivalent input."""
    ts = section.ts
    ramped = np.array(state, dtype=float)
    ramped[3] = (curvature - state[2]) / ts
    model = discrete_model(section.v_sim[k], ts)
    following = model.A @ ramped + model.D * section.ref_true[k, 0]
    return following, float((ramped[3] - state[3]) / ts)


def command_step(
    section: PreparedSection, k: int, state: NDArray[np.float64], command: Command
) -> tuple[NDArray[np.float64], float]:
    """x_{k+1} and the applied input for ``command`` (an input, or a curvature)."""
    if command.input is not None:
        return simulate_step(section, k, state, command.input), float(command.input)
    return curvature_command_step(section, k, state, command.curvature)


def run_commanded_loop(
    section: PreparedSection, command_at: CommandFunction, rows: int | None = None
) -> ClosedLoopResult:
    """The closed loop with a commanding planner (``rows``: the first rows only, >= 2)."""
    m = section.steps if rows is None else max(2, min(section.steps, rows))
    states = np.empty((m, 4))
    inputs = np.empty(m - 1)
    states[0] = section.x0
    for k in range(m - 1):
        states[k + 1], inputs[k] = command_step(section, k, states[k], command_at(k, states[k]))
    return ClosedLoopResult(states, inputs, section.desired_states()[:m])
