"""Speed-scheduled weights in the fast evaluator: the same J as the reference closed loop
(OSQP at every step, the weights from lat_planner.weights) and, for a constant schedule,
as the constant CFP."""

from __future__ import annotations

import numpy as np
import pytest
from lat_planner.weights import CostFunctionParameters, SpeedScheduledCFP
from lat_sim.closed_loop.evaluators import evaluate_reference
from lat_sim.closed_loop.fast_evaluator import FastEvaluator
from lat_sim.data.synthetic import random_sections
from lat_tuner.paper_sets import paper_dcfp

DCFP = paper_dcfp("A")
BREAKPOINTS = (20.0, 22.0, 24.0, 26.0)


def random_schedule(rng: np.random.Generator) -> SpeedScheduledCFP:
    base = np.array(DCFP.as_tuple()[:4]) / DCFP.w_curvature_accel
    weights = [tuple(w * 10 ** rng.uniform(-1.5, 1.5, len(BREAKPOINTS))) for w in base]
    return SpeedScheduledCFP(BREAKPOINTS, *weights, 1.0, decay=float(rng.uniform(0.8, 1.0)))


@pytest.mark.parametrize("u_bound", [np.inf, 2e-3])
def test_scheduled_fast_j_equals_the_reference_closed_loop(u_bound: float) -> None:
    rng = np.random.default_rng(5)
    sections = random_sections(11, 3, duration_s=(6.0, 9.0), u_bound=u_bound)
    evaluator = FastEvaluator.from_sections(sections)
    speeds = np.concatenate([s.v_plan.ravel() for s in sections])
    assert speeds.min() < BREAKPOINTS[0] and speeds.max() > BREAKPOINTS[2]  # crosses them
    for _ in range(3):
        schedule = random_schedule(rng)
        fast = evaluator.evaluate(schedule, DCFP)
        reference = evaluate_reference(sections, schedule, DCFP)
        for got, want in zip(fast.sections, reference.sections, strict=True):
            assert got.cost == pytest.approx(want.cost, rel=1e-9), got.name


def test_a_constant_schedule_gives_the_constant_cfps_j() -> None:
    sections = random_sections(12, 2, duration_s=(6.0, 8.0))
    evaluator = FastEvaluator.from_sections(sections)
    cfp = CostFunctionParameters(*(np.array(DCFP.as_tuple()) / DCFP.w_curvature_accel), 0.9)
    constant = SpeedScheduledCFP.constant(cfp, BREAKPOINTS)
    got = evaluator.evaluate(constant, DCFP).total_cost
    want = evaluator.evaluate(cfp, DCFP).total_cost
    assert got == pytest.approx(want, rel=1e-12)


def test_population_rows_are_the_schedules_values_after_the_breakpoints() -> None:
    rng = np.random.default_rng(6)
    sections = random_sections(13, 2, duration_s=(6.0, 7.0))
    evaluator = FastEvaluator.from_sections(sections)
    schedules = [random_schedule(rng) for _ in range(3)]
    rows = np.array([s.as_tuple()[len(BREAKPOINTS) :] for s in schedules])
    costs = evaluator.evaluate_population(rows, DCFP, speed_breakpoints=BREAKPOINTS)
    assert costs.shape == (3, 2)
    for row, schedule in zip(costs, schedules, strict=True):
        np.testing.assert_allclose(row, evaluator.evaluate_population(
            [schedule.as_tuple()[4:]], DCFP, speed_breakpoints=BREAKPOINTS)[0], rtol=0)  # fmt: skip
    with pytest.raises(ValueError, match=r"shape \(P, 18\) for 4 breakpoints"):
        evaluator.evaluate_population(rows[:, :-1], DCFP, speed_breakpoints=BREAKPOINTS)
