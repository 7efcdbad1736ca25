"""``tune --planner`` end to end over a real node the project did not write (the
pure-pursuit example, TwistStamped on ``cmd``, ranges in its descriptors): the outputs,
the same tuned.yaml for the same seed and workers, ``replay --planner`` reproducing the
report's test costs with and without tuned.yaml, and no node left after the tool is
stopped by SIGTERM or killed by SIGKILL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[4]
INSTALL = ROOT / "install"
TUNE = INSTALL / "lat_tuner" / "lib" / "lat_tuner" / "tune"
REPLAY = INSTALL / "lat_sim" / "lib" / "lat_sim" / "replay"
SET_A = "14.9,3.38e4,1.61e6,2.34e5,8.46e3"


@pytest.fixture(scope="module")
def small_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The comma2k19 sample cut into sections of at most 12 s, split into train/test."""
    out = tmp_path_factory.mktemp("small") / "prepared"
    prepare = INSTALL / "lat_sim" / "lib" / "lat_sim" / "prepare"
    subprocess.run(
        [str(prepare), str(ROOT / "bags" / "comma2k19_example1"), "-o", str(out), "--split",
         "--max-section", "12", "--seed", "1"],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    return out


def _tune(data: Path, out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(TUNE), "--planner", "pure_pursuit_example", "--data", str(data), "--dcfp", "A",
         "--seed", "1", "--budget", "3", "--workers", "2", "--out", str(out), "--quiet",
         *extra],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip


@pytest.fixture(scope="module")
def tuned(small_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tuned") / "out"
    result = _tune(small_data, out)
    assert result.returncode == 0, result.stderr
    return out


def test_the_nodes_own_parameter_file_and_the_report(tuned: Path) -> None:
    document = yaml.safe_load((tuned / "tuned.yaml").read_text())
    (key,) = document
    assert key.rsplit("/", 1)[-1] == "pure_pursuit"
    values = document[key]["ros__parameters"]
    report = json.loads((tuned / "report.json").read_text())
    assert report["planner"]["node"] == "pure_pursuit"
    assert report["planner"]["output_type"] == "geometry_msgs/msg/TwistStamped"
    searched = {p["name"]: p for p in report["planner"]["parameters"]}
    assert set(searched) <= set(values) and values["frame_id"] == "base_link"  # fixed
    for name, p in searched.items():
        assert p["min"] <= values[name] <= p["max"]
        assert values[name] == p["tuned"]
    assert isinstance(values["preview_points"], int)  # its descriptor's type
    for split in ("train", "test"):
        costs = report["costs"][split]
        assert costs["tuned_planner"] <= costs["baseline"]
    test = report["costs"]["test"]
    assert report["test_change"]["relative"] == pytest.approx(
        test["tuned_planner"] / test["baseline"] - 1
    )
    trials = (tuned / "trials.csv").read_text().splitlines()
    assert len(trials) == 1 + 4 and trials[1].startswith("0,1,")  # the baseline first
    assert (tuned / "convergence.png").stat().st_size > 0
    assert "pure_pursuit" in (tuned / "report.md").read_text()


def test_the_same_seed_and_workers_give_the_same_tuned_yaml(
    tuned: Path, small_data: Path, tmp_path: Path
) -> None:
    again = _tune(small_data, tmp_path / "again")
    assert again.returncode == 0, again.stderr
    assert (tmp_path / "again" / "tuned.yaml").read_text() == (tuned / "tuned.yaml").read_text()
    assert (tmp_path / "again" / "trials.csv").read_text() == (tuned / "trials.csv").read_text()


def _replay(data: Path, *extra: str) -> float:
    result = subprocess.run(
        [str(REPLAY), "--planner", "pure_pursuit_example", *extra, str(data), "--dcfp", SET_A,
         "--json"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return float(json.loads(result.stdout)["total_cost"])


def test_replay_reproduces_the_reports_test_costs(tuned: Path, small_data: Path) -> None:
    report = json.loads((tuned / "report.json").read_text())
    test = report["costs"]["test"]
    baseline = _replay(small_data / "test")
    assert baseline == pytest.approx(test["baseline"], rel=1e-3)
    with_file = _replay(small_data / "test", "--params-file", str(tuned / "tuned.yaml"))
    assert with_file == pytest.approx(test["tuned_planner"], rel=1e-3)


def _nodes_of(pid: int) -> list[int]:
    found = subprocess.run(
        ["pgrep", "-f", f"__ns:=/lat_tuning_{pid}_"], capture_output=True, text=True
    )
    return [int(x) for x in found.stdout.split()]


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL])
def test_no_node_is_left_after_the_tool_is_stopped(
    small_data: Path, tmp_path: Path, signum: int
) -> None:
    tool = subprocess.Popen(
        [str(TUNE), "--planner", "pure_pursuit_example", "--data", str(small_data), "--dcfp",
         "A", "--budget", "50", "--workers", "2", "--out", str(tmp_path / "out"), "--quiet"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=dict(os.environ),
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while len(_nodes_of(tool.pid)) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    assert len(_nodes_of(tool.pid)) == 2, "two workers' nodes started"
    journal = tmp_path / "out" / "trials.journal"
    while not journal.is_file() and time.monotonic() < deadline:
        time.sleep(0.1)  # the search has begun (after the stateful check)
    time.sleep(1.0)  # in the middle of a candidate
    tool.send_signal(signum)
    _, err = tool.communicate(timeout=60)
    deadline = time.monotonic() + 10
    while _nodes_of(tool.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _nodes_of(tool.pid) == [], "no orphaned node process"
    if signum == signal.SIGTERM:
        assert tool.returncode == 143
        assert err.strip().splitlines()[-1].startswith("lat_tuner tune: error: terminated")
        assert (tmp_path / "out" / "trials.journal").is_file()
