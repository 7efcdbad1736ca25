"""The generic lock-step replay over real nodes (lat_sim.ros.lockstep_replay and
planner_session): a node the project did not write replays deterministically, this
project's planner through its shipped spec gives the offline J, and every failure of a
candidate (no output, a NaN command, a refused parameter, a crash) is named."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent
SET_A = (14.9, 3.38e4, 1.61e6, 2.34e5, 8.46e3)


@pytest.fixture(scope="module")
def dcfp() -> Any:
    from lat_planner.weights import DesiredCostFunctionParameters

    return DesiredCostFunctionParameters(*SET_A)


def _spec(
    tmp_path: Path, mode: str, timeout_s: float = 1.0, status: str = "", **more: object
) -> Any:
    from lat_sim.planners.converters import is_known_output_type
    from lat_sim.planners.spec import load_spec

    command = [sys.executable, str(HERE / "misbehaving_planner.py"), "--ros-args", "-p",
               f"mode:={mode}"]  # fmt: skip
    for name, value in more.items():
        command += ["-p", f"{name}:={value}"]
    path = tmp_path / f"{mode}.yaml"
    path.write_text(
        "planner:\n"
        f"  command: {command!r}\n"
        "  node: misbehaving\n"
        "  inputs: {odometry: odom, lane: lane}\n"
        "  output: {topic: cmd, type: geometry_msgs/msg/TwistStamped"
        + (f", status: {status}" if status else "")
        + "}\n"
        "  parameters: {gain: {}}\n"
        f"  timeout_s: {timeout_s}\n"
    )
    return load_spec(path, is_known_output_type)


@pytest.fixture
def session_of(session_domain_id: int) -> Iterator[Any]:
    from lat_sim.ros.planner_session import PlannerSession

    made: list[Any] = []

    def make(spec: Any, **kwargs: Any) -> Any:
        made.append(PlannerSession(spec, domain_id=session_domain_id, **kwargs))
        return made[-1]

    yield make
    for session in made:
        session.close()


def test_a_foreign_node_replays_the_same_numbers_every_time(
    session_of: Any, comma_section: Any, dcfp: Any
) -> None:
    from lat_sim.planners.converters import is_known_output_type
    from lat_sim.planners.spec import resolve_spec

    session = session_of(resolve_spec("pure_pursuit_example", is_known_output_type))
    first = session.evaluate([comma_section], dcfp, rows=200)
    again = session.evaluate([comma_section], dcfp, rows=200)
    assert first.total_cost == again.total_cost
    assert first.sections[0].steps == 200
    # a candidate's values change the result, and the defaults come back exactly
    other = session.evaluate([comma_section], dcfp, {"lookahead_time": 1.0}, rows=200)
    assert other.total_cost != first.total_cost
    back = session.evaluate([comma_section], dcfp, {"lookahead_time": 2.5}, rows=200)
    assert back.total_cost == first.total_cost


def test_lat_planner_through_its_spec_gives_the_offline_j(
    session_of: Any, comma_section: Any, dcfp: Any
) -> None:
    from lat_planner.planner_parameters import PlannerParameters
    from lat_sim.closed_loop.evaluators import evaluate
    from lat_sim.planners.converters import is_known_output_type
    from lat_sim.planners.spec import resolve_spec

    session = session_of(resolve_spec("lat_planner", is_known_output_type))
    ros = session.evaluate([comma_section], dcfp).total_cost
    cfp = PlannerParameters().cost_function_parameters()
    offline = evaluate([comma_section], cfp, dcfp, "reference").total_cost
    assert ros == pytest.approx(offline, rel=1e-3)


def test_a_step_without_output_names_topic_stamp_and_what_the_node_publishes(
    tmp_path: Path, session_of: Any, comma_section: Any, dcfp: Any
) -> None:
    from lat_sim.planners.failures import CandidateFailedError

    session = session_of(_spec(tmp_path, "silent", timeout_s=0.5))
    with pytest.raises(CandidateFailedError) as caught:
        session.evaluate([comma_section], dcfp, rows=5)
    message = str(caught.value)
    assert "step 0 (stamp " in message and "/cmd matched by stamp within 3 s" in message
    assert "the node publishes:" in message and "cmd (geometry_msgs/msg/TwistStamped)" in message


def test_an_output_with_another_stamp_is_not_taken(
    tmp_path: Path, session_of: Any, comma_section: Any, dcfp: Any
) -> None:
    from lat_sim.planners.failures import CandidateFailedError

    session = session_of(_spec(tmp_path, "wrong_stamp", timeout_s=0.5))
    with pytest.raises(CandidateFailedError, match="matched by stamp"):
        session.evaluate([comma_section], dcfp, rows=5)


def test_a_nan_command_fails_the_candidate_by_name(
    tmp_path: Path, session_of: Any, comma_section: Any, dcfp: Any
) -> None:
    from lat_sim.planners.failures import CandidateFailedError

    session = session_of(_spec(tmp_path, "not_finite"))
    with pytest.raises(CandidateFailedError, match=r"step 0.*the command is not finite"):
        session.evaluate([comma_section], dcfp, rows=5)


def test_a_refused_candidate_carries_the_nodes_reason(
    tmp_path: Path, session_of: Any, comma_section: Any, dcfp: Any
) -> None:
    from lat_sim.planners.failures import CandidateFailedError

    session = session_of(_spec(tmp_path, "good"))
    with pytest.raises(CandidateFailedError, match=r"refused gain=9\.0: gain above 5 oscillates"):
        session.evaluate([comma_section], dcfp, {"gain": 9.0}, rows=5)
    fine = session.evaluate([comma_section], dcfp, {"gain": 2.0}, rows=5)
    assert fine.total_cost > 0


def test_a_node_that_crashes_is_restarted_and_its_candidate_tried_once_more(
    tmp_path: Path, session_of: Any, comma_section: Any, dcfp: Any
) -> None:
    from lat_sim.planners.failures import NodeCrashedError

    session = session_of(_spec(tmp_path, "crash", crash_after=30))
    first_pid = session.replay.process.pid
    assert session.evaluate([comma_section], dcfp, rows=20).sections[0].steps == 20
    with pytest.raises(NodeCrashedError, match="process ended \\(exit 3\\)"):
        session.evaluate([comma_section], dcfp, rows=60)
    assert session.crashes == 2  # restarted after each crash
    assert session.replay.process.pid != first_pid
    assert session.replay.process.poll() is None  # a fresh node, ready for the next one


def test_reset_restart_gives_every_section_a_fresh_node(
    tmp_path: Path, session_of: Any, comma_section: Any, dcfp: Any
) -> None:
    import dataclasses

    from lat_sim.planners.spec import Reset

    keeps_state = _spec(tmp_path, "stateful")
    once = session_of(keeps_state)
    first = once.evaluate([comma_section], dcfp, rows=40).total_cost
    assert once.evaluate([comma_section], dcfp, rows=40).total_cost != first  # state kept
    fresh = session_of(dataclasses.replace(keeps_state, reset=Reset.RESTART))
    pid = fresh.replay.process.pid
    again = fresh.evaluate([comma_section, comma_section], dcfp, rows=40)
    # each section alike (to the first step that a young connection may be sent twice)
    assert [s.cost for s in again.sections] == pytest.approx([first, first], rel=1e-2)
    assert fresh.replay.process.pid != pid  # a process for each section


def test_the_stateful_check_warns_and_names_reset_restart(
    tmp_path: Path, session_of: Any, comma_section: Any, dcfp: Any
) -> None:
    stateful = session_of(_spec(tmp_path, "stateful"))
    warning = stateful.state_warning([comma_section.first_rows(40)], dcfp)
    assert warning is not None and "keeps state across sections" in warning
    assert "`reset: restart`" in warning
    good = session_of(_spec(tmp_path, "good"))
    assert good.state_warning([comma_section.first_rows(40)], dcfp) is None


def test_a_status_that_is_not_ok_fails_the_step_at_once(
    tmp_path: Path, session_of: Any, comma_section: Any, dcfp: Any
) -> None:
    import time

    from lat_sim.planners.failures import CandidateFailedError

    session = session_of(_spec(tmp_path, "no_plan", timeout_s=5.0, status="status"))
    started = time.monotonic()
    with pytest.raises(CandidateFailedError, match="step 0: the planner made no plan: QP failed"):
        session.evaluate([comma_section], dcfp, rows=5)
    assert time.monotonic() - started < 5.0  # not the step's timeout
