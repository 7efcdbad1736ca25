"""The fast evaluator's ride sums (issue 23) give the report's driving-dynamics figures of
the same closed loop to 1e-6 relative, on every kernel path (block and pair, bounded and
unbounded, constant and speed-scheduled weights), with and without ``--settle``; and
``--settle`` leaves the same rows out of J in the fast and the reference evaluators."""

from __future__ import annotations

import numpy as np
import pytest
from lat_planner.solvers import make_step_planner
from lat_planner.weights import CostFunctionParameters, SpeedScheduledCFP
from lat_sim.closed_loop.cost import settle_rows
from lat_sim.closed_loop.driving_dynamics import driving_dynamics, section_dynamics, settled
from lat_sim.closed_loop.evaluators import evaluate_reference
from lat_sim.closed_loop.fast_evaluator import FastEvaluator
from lat_sim.closed_loop.ride_limits import LIMIT_NAMES, figures_from_sums, figures_of_dynamics
from lat_sim.closed_loop.simulation import simulate_section
from lat_sim.data.synthetic import random_sections
from lat_tuner.paper_sets import paper_dcfp

DCFP = paper_dcfp("A")
BREAKPOINTS = (20.0, 22.0, 24.0, 26.0)
RTOL = 1e-6


def candidates(rng: np.random.Generator, count: int) -> list[CostFunctionParameters]:
    base = np.array(DCFP.as_tuple()[:4]) / DCFP.w_curvature_accel
    return [
        CostFunctionParameters(*(base * 10 ** rng.uniform(-1.5, 1.5, 4)), 1.0,
                               float(rng.uniform(0.7, 1.0)))
        for _ in range(count)
    ]  # fmt: skip


def report_figures(sections, cfp, settle_s: float) -> dict[str, float]:  # type: ignore[no-untyped-def]  # a test helper over untyped report structures
    """What the report computes: the structured closed loops' pooled driving dynamics."""
    drives = [
        settled(section_dynamics(s, simulate_section(s, cfp, planner=make_step_planner("riccati"))),
                settle_rows(settle_s, s.ts))
        for s in sections
    ]  # fmt: skip
    return figures_of_dynamics(driving_dynamics(drives, offset_limit_m=0.05))


def assert_figures_equal(got: np.ndarray, want: dict[str, float]) -> None:
    for name, value in zip(LIMIT_NAMES, got, strict=True):
        assert value == pytest.approx(want[name], rel=RTOL, abs=1e-12), name


@pytest.mark.parametrize("kernel", ["block", "pair"])
@pytest.mark.parametrize("u_bound", [np.inf, 2e-3])
@pytest.mark.parametrize("settle_s", [0.0, 1.0])
def test_ride_sums_give_the_reports_figures(kernel: str, u_bound: float, settle_s: float) -> None:
    rng = np.random.default_rng(3)
    sections = random_sections(21, 3, duration_s=(6.0, 9.0), u_bound=u_bound)
    evaluator = FastEvaluator.from_sections(sections)
    cfps = candidates(rng, 3)
    rows = np.array([c.as_tuple() for c in cfps])
    run = evaluator.evaluate_population_ride(
        rows, DCFP, kernel=kernel, settle_s=settle_s, offset_limit_m=0.05
    )
    # The sums do not change J: the kernel without them gives the same numbers, bit for bit.
    np.testing.assert_array_equal(
        run.costs, evaluator.evaluate_population(rows, DCFP, kernel=kernel, settle_s=settle_s)
    )
    figures = figures_from_sums(run.ride, run.rows, evaluator.ts)
    outside = 0
    for cfp, got in zip(cfps, figures, strict=True):
        want = report_figures(sections, cfp, settle_s)
        assert_figures_equal(got, want)
        outside += want["time_outside_offset"] > 0
    assert outside > 0  # the band is narrow enough to count rows outside it


@pytest.mark.parametrize("u_bound", [np.inf, 2e-3])
def test_scheduled_ride_sums_give_the_reports_figures(u_bound: float) -> None:
    rng = np.random.default_rng(4)
    sections = random_sections(11, 2, duration_s=(6.0, 8.0), u_bound=u_bound)
    evaluator = FastEvaluator.from_sections(sections)
    base = np.array(DCFP.as_tuple()[:4]) / DCFP.w_curvature_accel
    schedule = SpeedScheduledCFP(
        BREAKPOINTS, *(tuple(w * 10 ** rng.uniform(-1, 1, 4)) for w in base), 1.0, decay=0.9
    )
    row = np.array([schedule.as_tuple()[len(BREAKPOINTS) :]])
    run = evaluator.evaluate_population_ride(
        row, DCFP, speed_breakpoints=BREAKPOINTS, settle_s=0.5, offset_limit_m=0.05
    )
    got = figures_from_sums(run.ride, run.rows, evaluator.ts)[0]
    assert_figures_equal(got, report_figures(sections, schedule, 0.5))


@pytest.mark.parametrize("u_bound", [np.inf, 2e-3])
def test_settle_leaves_the_same_rows_out_of_j_in_fast_and_reference(u_bound: float) -> None:
    sections = random_sections(31, 2, duration_s=(6.0, 8.0), u_bound=u_bound)
    cfp = candidates(np.random.default_rng(5), 1)[0]
    evaluator = FastEvaluator.from_sections(sections)
    full = evaluator.evaluate(cfp, DCFP).total_cost
    fast = evaluator.evaluate(cfp, DCFP, settle_s=2.0)
    reference = evaluate_reference(sections, cfp, DCFP, settle_s=2.0)
    assert fast.total_cost == pytest.approx(reference.total_cost, rel=RTOL)
    assert fast.total_cost < full
    pair = evaluator.evaluate_population([cfp.as_tuple()], DCFP, kernel="pair", settle_s=2.0)
    assert pair.sum() == pytest.approx(fast.total_cost, rel=1e-12)
    # By hand: J of the rows from 2 s on.
    section = sections[0]
    result = simulate_section(section, cfp, planner=make_step_planner("riccati"))
    errors = result.states - result.desired
    stage = errors**2 @ DCFP.state_weights()
    stage[:-1] += DCFP.w_curvature_accel * result.inputs**2
    first = round(2.0 / section.ts)
    assert fast.sections[0].cost == pytest.approx(stage[first:].sum(), rel=1e-8)


def test_a_settle_time_that_leaves_no_row_is_refused_naming_the_section() -> None:
    sections = random_sections(41, 1, duration_s=(6.0, 6.0))
    evaluator = FastEvaluator.from_sections(sections)
    with pytest.raises(ValueError, match=f"leaves no row of section '{sections[0].name}'"):
        evaluator.evaluate_population(np.ones((1, 6)), DCFP, settle_s=60.0)


def test_settle_rows_counts_whole_steps() -> None:
    assert settle_rows(0.0, 0.05) == 0
    assert settle_rows(2.0, 0.05) == 40
    assert settle_rows(2.01, 0.05) == 41
    with pytest.raises(ValueError, match="settle time"):
        settle_rows(-1.0, 0.05)
