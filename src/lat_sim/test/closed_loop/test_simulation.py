"""The closed loop of a section (paper eq. 10, lat_sim.closed_loop.simulation):
fixed points of the receding-horizon law on perfect estimates, the reference
switch, a two-step loop computed by hand, the simulation speeds, errors that
name section, step and time, and the loop over a plan function."""

import numpy as np
import pytest
from lat_planner.mpc import plan_step
from lat_planner.qp_solver import OsqpSolver, QPSolution
from lat_planner.solvers import make_step_planner
from lat_planner.vehicle_model import discrete_model
from lat_planner.weights import CostFunctionParameters, DesiredCostFunctionParameters
from lat_sim.bench.bench_data import evaluator_sections
from lat_sim.closed_loop.cost import closed_loop_cost
from lat_sim.closed_loop.evaluators import evaluate
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import (
    planning_problem,
    run_closed_loop,
    simulate_section,
    simulate_step,
)
from lat_sim.data.synthetic import Road, SpeedProfile, synthetic_section
from lat_sim.errors import EvaluationError

SET_A = DesiredCostFunctionParameters(14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)


def test_perfect_estimate_on_a_straight_stays_on_the_centre() -> None:
    road = Road.from_segments([(3000.0, 0.0, 0.0)], heading0=0.4)
    section = synthetic_section("straight", road, SpeedProfile(25.0, 3.0, 12.0), 301)
    result = simulate_section(section, SET_A.as_planner_parameters())
    np.testing.assert_allclose(result.states - result.desired, 0.0, atol=1e-12)
    np.testing.assert_allclose(result.inputs, 0.0, atol=1e-15)
    cost = closed_loop_cost(result.states, result.desired, result.inputs, SET_A)
    assert cost == pytest.approx(0.0, abs=1e-18)


@pytest.mark.parametrize(
    ("speed", "radius"),
    [
        (25.0, 500.0),
        pytest.param(15.0, 200.0, marks=pytest.mark.slow),
        pytest.param(27.8, 1000.0, marks=pytest.mark.slow),
    ],
)
def test_perfect_estimate_on_an_arc_settles_at_the_receding_horizon_fixed_point(
    speed: float, radius: float
) -> None:
    """Eq. 1 holds theta_ref constant over a step, while on an arc it grows by
    v Ts kappa, so ``d`` moves by ``v Ts (theta - theta_ref) + v^2 Ts^2 kappa / 2``
    per step even when the vehicle's heading matches the reference. Keeping
    ``d`` constant therefore needs a heading error of exactly ``-v Ts kappa / 2``
    (2.5 mrad at 25 m/s on R = 500 m), and ``d`` settles where the planner's
    first input vanishes: the planner trades that heading error against ``d``
    and cuts the curve a little (7.7 cm inside at 25 m/s on R = 500 m with
    set A). The exact centre is not reachable with this model.
    """
    kappa, ts = 1.0 / radius, 0.1
    road = Road.from_segments([(6000.0, kappa, kappa)])
    section = synthetic_section("arc", road, SpeedProfile(speed), 601)
    cfp = SET_A.as_planner_parameters()
    result = simulate_section(section, cfp)
    error = result.states - result.desired
    heading_offset = -speed * ts * kappa / 2.0
    np.testing.assert_allclose(error[-1, 1], heading_offset, rtol=1e-4)
    np.testing.assert_allclose(error[-1, 2:], 0.0, atol=1e-6 * kappa)

    # The fixed point d* of the receding-horizon law u0(d) = 0 (u0 is affine in d).
    k = section.steps - 2

    def first_input(d: float) -> float:
        state = result.desired[k] + np.array([d, heading_offset, 0.0, 0.0])
        return float(plan_step(planning_problem(section, k, state), cfp).inputs[0])

    u_at_0, u_at_1 = first_input(0.0), first_input(1.0)
    d_star = -u_at_0 / (u_at_1 - u_at_0)
    np.testing.assert_allclose(error[-1, 0], d_star, rtol=1e-4)
    assert 0.0 < d_star < 0.3  # inside the curve, by less than 30 cm
    # It approaches from the centre and never overshoots.
    assert np.all(np.abs(error[:, 0]) <= abs(d_star) * (1 + 1e-6))


def test_estimate_offset_is_tracked_through_the_reference_switch() -> None:
    """A lane estimate b to the left of the true centre (Delta_d = -b): the
    planner tracks the estimate, so the vehicle ends b to the left of the centre."""
    b = 0.3
    road = Road.from_segments([(3000.0, 0.0, 0.0)])
    base = synthetic_section("offset", road, SpeedProfile(20.0), 301)
    arrays = base.arrays()
    arrays["delta_d"] = np.full(base.steps, -b)
    section = PreparedSection(name="offset", **arrays)
    result = simulate_section(section, SET_A.as_planner_parameters())
    assert result.states[-1, 0] == pytest.approx(b, rel=1e-3)
    assert np.all(np.diff(result.states[:, 0]) >= -1e-12)  # approaches without overshoot
    assert result.states[0, 0] == 0.0


def test_two_step_closed_loop_by_hand() -> None:
    """M = 3 rows (two simulation steps), horizon N = 1, computed with scalars."""
    ts = 0.1
    v_plan = np.array([[20.0], [21.0], [22.0]])
    v_sim = np.array([19.5, 20.5, 21.5])
    ref_plan = np.array(
        [
            [[0.010, 1e-3, 2e-5], [0.012, 1.1e-3, 2e-5]],
            [[0.013, 1.2e-3, 1e-5], [0.015, 1.2e-3, 0.0]],
            [[0.016, 1.3e-3, 0.0], [0.018, 1.3e-3, 0.0]],
        ]
    )
    ref_true = np.array([[0.011, 1.05e-3, 1e-5], [0.0125, 1.15e-3, 1e-5], [0.0145, 1.2e-3, 0.0]])
    delta_d = np.array([0.05, -0.02, 0.01])
    x0 = np.array([0.1, 0.012, 1.0e-3, 0.0])
    section = PreparedSection(
        name="hand",
        t=np.array([0.0, 0.1, 0.2]),
        v_plan=v_plan,
        ref_plan=ref_plan,
        delta_d=delta_d,
        v_sim=v_sim,
        ref_true=ref_true,
        x0=x0,
        ts=ts,
        u_min=-np.inf,
        u_max=np.inf,
    )
    w = np.array([10.0, 2e3, 1e5, 3e4])
    r, beta = 40.0, 0.9
    cfp = CostFunctionParameters(*w, r, decay=beta)
    dcfp = DesiredCostFunctionParameters(1.0, 100.0, 1e4, 1e3, 5.0)

    def first_input(k: int, x: np.ndarray) -> float:
        v = v_plan[k, 0]
        A = np.array(
            [
                [1, v * ts, v**2 * ts**2 / 2, v**2 * ts**3 / 6],
                [0, 1, v * ts, v * ts**2 / 2],
                [0, 0, 1, ts],
                [0, 0, 0, 1],
            ]
        )
        B = np.array([v**2 * ts**4 / 24, v * ts**3 / 6, ts**2 / 2, ts])
        start = x + np.array([delta_d[k], 0, 0, 0])
        free = A @ start + np.array([-v * ts, 0, 0, 0]) * ref_plan[k, 0, 0]
        desired = np.array([0.0, *ref_plan[k, 1]])
        q1 = beta * w
        return float(-(B * q1) @ (free - desired) / ((B * q1) @ B + r))

    def simulate(k: int, x: np.ndarray, u: float) -> np.ndarray:
        v = v_sim[k]
        return (
            x
            + np.array(
                [
                    v * ts * (x[1] - ref_true[k, 0])
                    + v**2 * ts**2 * x[2] / 2
                    + v**2 * ts**3 * x[3] / 6,
                    v * ts * x[2] + v * ts**2 * x[3] / 2,
                    ts * x[3],
                    0.0,
                ]
            )
            + np.array([v**2 * ts**4 / 24, v * ts**3 / 6, ts**2 / 2, ts]) * u
        )

    u0 = first_input(0, x0)
    x1 = simulate(0, x0, u0)
    u1 = first_input(1, x1)
    x2 = simulate(1, x1, u1)
    states = np.array([x0, x1, x2])
    desired = np.column_stack([np.zeros(3), ref_true])
    q = np.array(dcfp.as_tuple()[:4])
    expected_cost = float(np.sum(q * (states - desired) ** 2) + 5.0 * (u0**2 + u1**2))

    result = simulate_section(section, cfp)
    np.testing.assert_allclose(result.inputs, [u0, u1], rtol=1e-10)
    np.testing.assert_allclose(result.states, states, rtol=1e-12, atol=1e-15)
    cost = evaluate([section], cfp, dcfp).total_cost
    assert cost == pytest.approx(expected_cost, rel=1e-10)


def test_failed_planning_step_names_section_step_and_time() -> None:
    class FailingAtStepFive:
        calls = 0

        def solve(self, qp: object) -> QPSolution:
            self.calls += 1
            status = "maximum iterations reached" if self.calls == 6 else "solved"
            return QPSolution(np.zeros(30), status, 1, 0.0)

    road = Road.from_segments([(3000.0, 0.0, 0.0)])
    section = synthetic_section("fails", road, SpeedProfile(20.0), 20, start_time_s=100.0)
    with pytest.raises(
        EvaluationError, match=r"section 'fails', step 5 \(t=100.500 s\).*'maximum iterations"
    ):
        simulate_section(section, SET_A.as_planner_parameters(), FailingAtStepFive())


def test_simulation_uses_v_sim_not_planned_speeds() -> None:
    road = Road.from_segments([(3000.0, 0.0, 0.0)])
    section = synthetic_section("v", road, SpeedProfile(20.0), 3)
    arrays = section.arrays()
    arrays["x0"] = np.array([0.0, 0.01, 0.0, 0.0])
    arrays["v_sim"] = np.array([10.0, 30.0, 40.0])
    moved = PreparedSection(name="v", **arrays)
    result = simulate_section(moved, SET_A.as_planner_parameters())
    model = discrete_model(10.0, 0.1)
    expected = model.A @ moved.x0 + model.B * result.inputs[0] + model.D * moved.ref_true[0, 0]
    np.testing.assert_allclose(result.states[1], expected, rtol=1e-14)


def test_loop_runs_any_plan_function_and_can_stop_early() -> None:
    road = Road.from_segments([(3000.0, 0.0, 0.001)])
    section = synthetic_section("f", road, SpeedProfile(20.0), 40)
    calls = []

    def constant(k: int, state: np.ndarray) -> float:
        calls.append((k, state.copy()))
        return 1e-4

    result = run_closed_loop(section, constant, rows=10)
    assert [k for k, _ in calls] == list(range(9))
    assert result.states.shape == (10, 4) and result.inputs.shape == (9,)
    np.testing.assert_array_equal(result.desired, section.desired_states()[:10])
    x = section.x0
    for k in range(9):
        np.testing.assert_array_equal(calls[k][1], x)  # the plan sees the simulated state
        x = simulate_step(section, k, x, 1e-4)
        np.testing.assert_array_equal(result.states[k + 1], x)
    assert run_closed_loop(section, constant, rows=1).states.shape == (2, 4)  # at least 2 rows


def test_planner_sees_the_switched_state_and_the_estimated_horizon() -> None:
    road = Road.from_segments([(3000.0, 0.0, 0.001)])
    base = synthetic_section("p", road, SpeedProfile(20.0), 10)
    arrays = base.arrays()
    arrays["delta_d"] = np.linspace(-0.2, 0.2, base.steps)
    section = PreparedSection(name="p", **arrays)
    state = np.array([0.1, 0.02, 1e-3, 1e-4])
    problem = planning_problem(section, 4, state)
    shift = np.array([section.delta_d[4], 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(problem.initial_state, state + shift)
    np.testing.assert_array_equal(problem.speeds_mps, section.v_plan[4])
    np.testing.assert_array_equal(problem.reference, section.ref_plan[4])
    assert (problem.sample_time_s, problem.u_min, problem.u_max) == (
        section.ts,
        section.u_min,
        section.u_max,
    )


def test_every_plan_is_kept_when_asked() -> None:
    road = Road.from_segments([(3000.0, 0.0, 0.001)])
    section = synthetic_section("k", road, SpeedProfile(20.0), 12)
    plans: list = []
    result = simulate_section(section, SET_A.as_planner_parameters(), plans=plans)
    assert len(plans) == section.steps - 1
    np.testing.assert_array_equal([p.inputs[0] for p in plans], result.inputs)


@pytest.mark.parametrize("bound", [np.inf, 2e-3])
def test_the_structured_closed_loop_equals_the_osqp_one(bound: float) -> None:
    """simulate_section(..., planner=riccati) (what the report runs) plans as OSQP does:
    states and inputs to 1e-9 of their scale (the node's plan contract), bounds active
    on part of the steps."""
    section = evaluator_sections(7, 1, u_bound=bound)[0]
    cfp = SET_A.as_planner_parameters()
    osqp = simulate_section(section, cfp)
    structured = simulate_section(section, cfp, planner=make_step_planner("riccati"))
    if np.isfinite(bound):
        assert np.mean(np.abs(osqp.inputs) >= bound * (1 - 1e-9)) > 0.05
    for got, expected in zip(structured[:2], osqp[:2], strict=True):
        scale = np.max(np.abs(expected), axis=0)
        assert np.all(np.abs(got - expected) <= 1e-9 * scale)


def test_a_closed_loop_takes_a_step_planner_or_a_qp_solver() -> None:
    section = evaluator_sections(7, 1)[0]
    with pytest.raises(ValueError, match="not both"):
        simulate_section(
            section,
            SET_A.as_planner_parameters(),
            OsqpSolver(),
            planner=make_step_planner("riccati"),
        )
