"""The closed loop of a commanding planner (lat_sim.closed_loop.commanded_loop): an input
command is eq. 10's step exactly, a curvature command is reached in one sample with the
ramp's rate, and the loop over this project's planner equals run_closed_loop."""

from __future__ import annotations

import numpy as np
import pytest
from lat_planner.solvers import make_step_planner
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.commanded_loop import (
    command_step,
    curvature_command_step,
    run_commanded_loop,
)
from lat_sim.closed_loop.simulation import planning_problem, run_closed_loop, simulate_step
from lat_sim.data.synthetic import Road, SpeedProfile, synthetic_section
from lat_sim.planners.converters import Command

SET_A = DesiredCostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)


@pytest.fixture(scope="module")
def section() -> object:
    road = Road.from_segments([(200.0, 0.0, 0.0), (600.0, 0.0, 1 / 400.0)], heading0=0.1)
    return synthetic_section("curve", road, SpeedProfile(22.0, 2.0, 15.0), 120)


def test_an_input_command_is_the_models_step(section: object) -> None:
    state = np.array([0.2, 0.01, 0.001, 0.0005])
    following, applied = command_step(section, 3, state, Command(0.0, 0.7))
    np.testing.assert_array_equal(following, simulate_step(section, 3, state, 0.7))
    assert applied == 0.7


def test_a_commanded_curvature_is_driven_as_a_ramp_over_one_sample(section: object) -> None:
    state = np.array([0.2, 0.01, 0.001, 0.0005])
    ts = section.ts  # type: ignore[attr-defined]  # a PreparedSection
    following, applied = curvature_command_step(section, 5, state, 0.004)
    assert following[2] == pytest.approx(0.004, abs=1e-15)  # reached in one sample
    assert following[3] == pytest.approx((0.004 - 0.001) / ts)  # the ramp's rate
    assert applied == pytest.approx(((0.004 - 0.001) / ts - 0.0005) / ts)
    # holding a curvature keeps it, with no rate left
    held, _ = curvature_command_step(section, 6, following, 0.004)
    assert held[2] == pytest.approx(0.004) and held[3] == pytest.approx(0.0, abs=1e-12)


def test_the_loop_over_first_inputs_is_run_closed_loop(section: object) -> None:
    planner = make_step_planner("osqp")
    cfp = SET_A.as_planner_parameters()

    def first_input(k: int, x: np.ndarray) -> float:
        return float(planner.plan(planning_problem(section, k, x), cfp).inputs[0])

    expected = run_closed_loop(section, first_input, rows=40)
    got = run_commanded_loop(section, lambda k, x: Command(0.0, first_input(k, x)), rows=40)
    np.testing.assert_array_equal(got.states, expected.states)
    np.testing.assert_array_equal(got.inputs, expected.inputs)
