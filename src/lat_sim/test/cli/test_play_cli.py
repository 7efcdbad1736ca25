"""``lat_sim play`` (the installed executable) against the installed planner in a
namespace: the JSON summary, a recorded MCAP bag (inputs, the planner's answers,
~/cycle_status, /tf odom -> base_link), and one line on stderr, no traceback, for bad
arguments (exit 2), a missing bag and a missing planner (exit 1)."""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReaderError

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[4]
COMMA_BAG = ROOT / "bags" / "comma2k19_example1"
NAMESPACE = "/play_cli"
PLANNED_FRACTION = 0.95


def play_executable() -> Path:
    from lat_planner.ros.launch import installed_executable

    return installed_executable("lat_sim", "play")


def run_play(*args: str, namespace: str = NAMESPACE, timeout_s: float = 120.0):
    command = [str(play_executable()), *args, "--ros-args", "-r", f"__ns:={namespace}"]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout_s)


def assert_one_line(result, code: int, *needles: str) -> None:
    assert result.returncode == code, (result.returncode, result.stderr)
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("lat_sim play: error: ")
    assert "Traceback" not in result.stderr
    assert result.stdout == ""
    for needle in needles:
        assert needle in result.stderr, result.stderr


@pytest.fixture(scope="module")
def planner_in_namespace(session_domain_id: int) -> Iterator[object]:
    """The installed planner with its defaults in NAMESPACE, on the session's domain (the
    executable inherits ROS_DOMAIN_ID from conftest)."""
    pytest.importorskip("rclpy")
    from lat_planner.ros.launch import start_planner

    process = start_planner(namespace=NAMESPACE, domain_id=session_domain_id)
    yield process
    process.close()


def test_json_summary(planner_in_namespace: object) -> None:
    result = run_play(str(COMMA_BAG), "--json", "--max-steps", "200")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert set(summary) == {"steps", "planned", "planned_fraction", "skipped"}
    assert summary["steps"] == 200
    assert summary["planned_fraction"] == summary["planned"] / 200
    assert summary["planned_fraction"] >= PLANNED_FRACTION, summary
    assert summary["planned"] + sum(summary["skipped"].values()) == 200


TRAJECTORY_TOPIC = f"{NAMESPACE}/lat_planner/trajectory"
STATUS_TOPIC = f"{NAMESPACE}/lat_planner/cycle_status"
JOINT_TRAJECTORY_TOPICS = (f"{NAMESPACE}/longitudinal_plan", TRAJECTORY_TOPIC)
RECORD_STEPS = 60


@pytest.fixture(scope="module")
def recorded(planner_in_namespace: object, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("play") / "played"
    result = run_play(str(COMMA_BAG), "--max-steps", str(RECORD_STEPS), "--record", str(out))
    assert result.returncode == 0, result.stderr
    assert f"of {RECORD_STEPS} steps planned" in result.stdout
    return out


def read_bag(path: Path, rosbags_only: bool = False) -> tuple[dict, dict, dict[str, list]]:
    """Types, counts and (bag time, message) per topic. The JointTrajectory topics are
    decoded with rclpy unless ``rosbags_only``: rosbags refuses rclpy's bytes for them
    (alignment after an empty float64[], see the xfail test below)."""
    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    from trajectory_msgs.msg import JointTrajectory

    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        messages: dict[str, list] = {}
        for connection, timestamp, raw in reader.messages():
            if connection.topic in JOINT_TRAJECTORY_TOPICS and not rosbags_only:
                msg = deserialize_message(raw, JointTrajectory)
            else:
                msg = reader.deserialize(raw, connection.msgtype)
            messages.setdefault(connection.topic, []).append((timestamp, msg))
    return types, counts, messages


def stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_record_writes_inputs_outputs_diagnostics_and_tf(recorded: Path) -> None:
    types, counts, messages = read_bag(recorded)
    assert types == {
        f"{NAMESPACE}/odom": "nav_msgs/msg/Odometry",
        f"{NAMESPACE}/lane_model": "nav_msgs/msg/Path",
        f"{NAMESPACE}/longitudinal_plan": "trajectory_msgs/msg/JointTrajectory",
        TRAJECTORY_TOPIC: "trajectory_msgs/msg/JointTrajectory",
        STATUS_TOPIC: "diagnostic_msgs/msg/DiagnosticArray",
        "/tf": "tf2_msgs/msg/TFMessage",
    } | ({"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"} if "/diagnostics" in types else {})
    steps = RECORD_STEPS
    assert counts[f"{NAMESPACE}/odom"] == counts[f"{NAMESPACE}/longitudinal_plan"] == steps
    assert counts["/tf"] == steps and counts[STATUS_TOPIC] == steps
    assert counts[f"{NAMESPACE}/lane_model"] >= 1
    assert counts[TRAJECTORY_TOPIC] >= PLANNED_FRACTION * steps

    for _, msg in messages[STATUS_TOPIC] + messages.get("/diagnostics", []):
        assert len(msg.status) > 0
        assert all(s.name == f"{NAMESPACE}/lat_planner" for s in msg.status)
    for _, msg in messages[TRAJECTORY_TOPIC]:
        assert list(msg.joint_names) == ["curvature"] and len(msg.points) == 31
    for _, msg in messages[f"{NAMESPACE}/longitudinal_plan"]:
        assert list(msg.joint_names) == ["arc_length"] and len(msg.points) == 31
    odometry = {stamp(msg): msg for _, msg in messages[f"{NAMESPACE}/odom"]}
    # one time line: every message is logged within the drive's span (the planner's
    # summaries, stamped by its own clock, at the replay's time)
    first, last = min(odometry), max(odometry)
    assert all(first <= t <= last for topic in messages for t, _ in messages[topic])
    assert all(msg.header.frame_id == "odom" for msg in odometry.values())
    for timestamp, msg in messages["/tf"]:
        (transform,) = msg.transforms
        assert (transform.header.frame_id, transform.child_frame_id) == ("odom", "base_link")
        # The transform is the vehicle's pose of the odometry message of that stamp.
        pose = odometry[stamp(transform)].pose.pose
        assert timestamp == stamp(transform)
        assert transform.transform.translation.x == pytest.approx(pose.position.x, abs=1e-9)
        assert transform.transform.translation.y == pytest.approx(pose.position.y, abs=1e-9)
        assert transform.transform.rotation.z == pytest.approx(pose.orientation.z, abs=1e-9)
        assert transform.transform.rotation.w == pytest.approx(pose.orientation.w, abs=1e-9)


@pytest.mark.parametrize(("signal_name", "code"), [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_signal_keeps_the_steps_recorded_so_far(
    planner_in_namespace: object, tmp_path: Path, signal_name: str, code: int
) -> None:
    """Stopped mid-drive (real time, about 4 s in), ``--record`` holds the steps done so
    far as a whole, readable bag, and the one line says how much."""
    import signal
    import time

    out = tmp_path / "stopped"
    command = [str(play_executable()), str(COMMA_BAG), "--rate", "1", "--record", str(out)]
    command += ["--ros-args", "-r", f"__ns:={NAMESPACE}"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(6.0)
        assert process.poll() is None, process.communicate()
        process.send_signal(getattr(signal, signal_name))
        sent = time.monotonic()
        _, stderr = process.communicate(timeout=15)
        waited = time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == code, stderr
    assert stderr.count("\n") == 1 and "Traceback" not in stderr and waited < 2.0, stderr
    assert f"recorded in {out}" in stderr, stderr
    assert not list(tmp_path.glob(".*"))  # no staging, no lock left beside it
    _, counts, _ = read_bag(out)
    steps = counts[f"{NAMESPACE}/odom"]
    assert 1 <= steps < 1200  # some of the drive, not all of it (60 s at Ts = 0.05)
    assert counts["/tf"] == steps
    assert counts[TRAJECTORY_TOPIC] >= PLANNED_FRACTION * steps - 2
    assert f"{sum(counts.values())} messages" in stderr


@pytest.mark.xfail(
    strict=True,
    raises=AnyReaderError,
    reason="rclpy (rmw_fastrtps_cpp) aligns to 8 after the length of an empty float64[] "
    "(accelerations, effort), rosbags (Jazzy typestore) does not: rosbags refuses the "
    "recorded JointTrajectory messages ('CDR message size mismatch')",
)
def test_recorded_joint_trajectories_read_with_rosbags(recorded: Path) -> None:
    read_bag(recorded, rosbags_only=True)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--rate", "0"], "argument --rate: must be > 0, got '0'"),
        (["--max-steps", "0"], "argument --max-steps: must be an integer >= 1, got 0"),
        (["--record", str(COMMA_BAG)], "exists already, not overwriting"),
        (["--rate", "fast"], "argument --rate: not a number: 'fast'"),
        (["--timeout", "nan"], "argument --timeout: must be a finite number, got 'nan'"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(args: list[str], needle: str) -> None:
    assert_one_line(run_play(str(COMMA_BAG), *args, timeout_s=60.0), 2, needle)


def test_missing_bag_exits_1_with_one_line(planner_in_namespace: object, tmp_path: Path) -> None:
    missing = tmp_path / "no_such_bag"
    result = run_play(str(missing), "--max-steps", "5")
    assert_one_line(result, 1, str(missing))


def test_no_planner_exits_1_naming_the_missing_topics() -> None:
    result = run_play(
        str(COMMA_BAG), "--connect-timeout", "1", namespace="/no_planner_here", timeout_s=60.0
    )
    assert_one_line(
        result,
        1,
        "no planner within 1.",  # the real wait: 1.0 s or a little more
        "/no_planner_here/odom",
        "/no_planner_here/lane_model",
        "/no_planner_here/longitudinal_plan",
        "/no_planner_here/lat_planner/trajectory (publisher)",
    )
