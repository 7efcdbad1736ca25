"""``lat_sim replay`` (the installed executable) through the running planner:
the JSON of ``lat_sim evaluate`` with the offline cost (design section 5,
"ROS == offline", 1e-3 relative in J), a recorded bag; one line without a planner."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
from pathlib import Path

import pytest
from lat_planner.weights import DesiredCostFunctionParameters
from lat_sim.closed_loop.evaluators import evaluate_reference
from lat_sim.closed_loop.section import PreparedSection

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[4]
COMMA_BAG = ROOT / "bags" / "comma2k19_example1"
SET_A = "14.9,3.38e4,1.61e6,2.34e5,8.46e3"
DCFP = DesiredCostFunctionParameters.from_sequence([float(x) for x in SET_A.split(",")])
ROS_EQUALS_OFFLINE_RTOL = 1e-3  # design section 5: ROS == offline, relative in J


def replay_executable() -> Path:
    from lat_planner.ros.launch import installed_executable

    return installed_executable("lat_sim", "replay")


def test_replay_cost_equals_evaluate_and_records_a_bag(
    planner: object, comma_section: PreparedSection, tmp_path: Path
) -> None:
    rows = 300
    out_bag = tmp_path / "replay_bag"
    command = [str(replay_executable()), str(COMMA_BAG), "--dcfp", SET_A, "--json"]
    command += ["--max-steps", str(rows), "--record", str(out_bag)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    printed = json.loads(result.stdout)
    offline = evaluate_reference(
        [comma_section.first_rows(rows)], DCFP.as_planner_parameters(), DCFP
    )
    # Measured here: 1.5e-5 relative on the whole bag (the planner's geometric
    # projection against the precomputed delta_d; README "ROS == offline").
    assert printed == {
        "total_cost": pytest.approx(offline.total_cost, rel=ROS_EQUALS_OFFLINE_RTOL),
        "sections": [
            {
                "name": comma_section.name,
                "steps": rows,
                "cost": pytest.approx(offline.total_cost, rel=ROS_EQUALS_OFFLINE_RTOL),
            }
        ],
    }

    from rosbags.rosbag2 import Reader

    with Reader(out_bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        lanes = len(set(comma_section.geometry.lane_of_row[: rows - 1].tolist()))
    counts.pop("/diagnostics", None)  # the planner's summaries, about 1 Hz: maybe none
    assert counts == {
        "/lat_sim/centreline": 1,
        "/odom": rows - 1,
        "/accel": rows - 1,
        "/lane_model": lanes,
        "/longitudinal_plan": rows - 1,
        "/lat_planner/trajectory": rows - 1,
        "/lat_planner/cycle_status": rows - 1,
        "/tf": rows - 1,
    }


def test_replay_without_a_planner_fails_with_one_line(session_domain_id: int) -> None:
    command = [str(replay_executable()), str(COMMA_BAG), "--dcfp", SET_A]
    result = subprocess.run(
        [*command, "--connect-timeout", "1"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "ROS_DOMAIN_ID": str(session_domain_id + 102)},
    )
    assert result.returncode == 1
    assert result.stderr.count("\n") == 1
    assert re.search(r"no planner within 1\.\d s", result.stderr), result.stderr


def test_bad_rate_is_rejected_before_ros_starts(capsys: pytest.CaptureFixture) -> None:
    from lat_sim.cli import replay

    with pytest.raises(SystemExit) as info:
        replay.main([str(COMMA_BAG), "--dcfp", SET_A, "--rate", "0"])
    assert info.value.code == 2
    assert capsys.readouterr().err == (
        "lat_sim replay: error: argument --rate: must be > 0, got '0' (see --help)\n"
    )


@pytest.mark.parametrize(
    ("change", "what"),
    [
        (lambda s: s.with_horizon(20), "horizon N (30 and 20)"),
        (lambda s: dataclasses.replace(s, ts=0.05, t=s.t / 2), "sample time Ts (0.1 and 0.05)"),
        (lambda s: dataclasses.replace(s, u_min=-0.5), "bound u_min (-inf and -0.5)"),
    ],
)
def test_sections_one_planner_cannot_run_are_refused_before_ros_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture, change: object, what: str
) -> None:
    from lat_sim.cli import replay
    from lat_sim.closed_loop.section import save_section
    from lat_sim.data.synthetic import random_sections

    a, b = random_sections(2, 2, duration_s=(6.0, 7.0))
    save_section(a, tmp_path / f"{a.name}.npz")
    save_section(change(b), tmp_path / f"{b.name}.npz")  # type: ignore[operator]  # the wrapped callable is typed object in the test
    with pytest.raises(SystemExit) as info:
        replay.main([str(tmp_path), "--dcfp", SET_A])
    err = capsys.readouterr().err
    assert info.value.code == 1 and err.count("\n") == 1
    one, two = (tmp_path / f"{s.name}.npz" for s in (a, b))  # by file: names may repeat
    assert f"sections {one} and {two} differ in their {what}" in err


@pytest.mark.parametrize(("signal_name", "code"), [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_signal_while_waiting_ends_replay_in_one_line(
    signal_name: str, code: int, session_domain_id: int
) -> None:
    """Once the replay's node is up (waiting for a planner that never comes), SIGINT
    exits 130 and SIGTERM 143, within 2 s, with one line and no traceback."""
    import signal
    import time

    import rclpy
    from lat_sim.ros import sim_node

    env = {**os.environ, "ROS_DOMAIN_ID": str(session_domain_id)}
    command = [str(replay_executable()), str(COMMA_BAG), "--dcfp", SET_A]
    command += ["--connect-timeout", "60", "--ros-args", "-r", "__ns:=/signalled"]
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True, env=env)
    context = sim_node.init_context()
    try:
        node = rclpy.create_node("watcher", context=context)
        deadline = time.monotonic() + 60.0
        while node.count_publishers("/signalled/odom") < 1:
            assert process.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(0.3)
        process.send_signal(getattr(signal, signal_name))
        sent = time.monotonic()
        _, stderr = process.communicate(timeout=10)
        waited = time.monotonic() - sent
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        if process.poll() is None:
            process.kill()
    assert process.returncode == code, stderr
    assert waited < 2.0 and stderr.count("\n") == 1 and "Traceback" not in stderr, stderr


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--planner", "lat_planner", "--record", "out_bag"], "--record cannot go with --planner"),
        (["--planner", "lat_planner", "--rate", "1"], "--rate cannot go with --planner"),
        (["--planner", "lat_planner", "--planner-node", "x"], "--planner-node cannot go with"),
        (["--params-file", "tuned.yaml"], "--params-file goes with --planner"),
        (["--planner", "lat_planner", "--params-file", "/no/such.yaml"], "no such file"),
        (["--planner", "/no/spec.yaml"], "/no/spec.yaml: no such file, nor a shipped spec"),
    ],
)
def test_planner_options_refused_before_any_node_starts(
    extra: list[str],
    expected: str,
    capsys: pytest.CaptureFixture,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from lat_sim.cli import replay

    monkeypatch.chdir(tmp_path)  # out_bag: nothing is written
    with pytest.raises(SystemExit) as info:
        replay.main([str(COMMA_BAG), "--dcfp", SET_A, *extra])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err and err.startswith("lat_sim replay: error:")
    assert not (tmp_path / "out_bag").exists()


def test_replay_through_a_spec_starts_and_stops_the_node_itself(
    comma_section: PreparedSection, session_domain_id: int
) -> None:
    """`--planner lat_planner` with no planner running: the cost of the offline
    reference evaluator with the planner's defaults (ROS == offline)."""
    from lat_planner.planner_parameters import PlannerParameters

    command = [str(replay_executable()), "--planner", "lat_planner", str(COMMA_BAG)]
    command += ["--dcfp", SET_A, "--json", "--max-steps", "200"]
    env = {**os.environ, "ROS_DOMAIN_ID": str(session_domain_id + 103)}  # no other planner
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env)
    assert result.returncode == 0, result.stderr
    got = json.loads(result.stdout)
    section = comma_section.first_rows(200)
    cfp = PlannerParameters().cost_function_parameters()
    offline = evaluate_reference([section], cfp, DCFP).total_cost
    assert got["sections"][0]["steps"] == 200
    assert got["total_cost"] == pytest.approx(offline, rel=ROS_EQUALS_OFFLINE_RTOL)
