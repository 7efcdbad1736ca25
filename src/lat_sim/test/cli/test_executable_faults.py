"""Every lat_sim executable as installed (``<prefix>/lib/lat_sim/<name>``, where ``ros2 run``
looks) on bad arguments and bad inputs: exactly one line on stderr, no traceback, a
non-zero exit (design section 7); ``prepare`` interrupted while its bags load, and two
``prepare`` runs into one output folder.

``make_bag`` and ``make_dataset`` interrupted leave nothing behind either. The runs go
two at a time (each spends most of a second importing).
"""

from __future__ import annotations

import errno
import glob
import shutil
import signal
import subprocess
import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from lat_sim.closed_loop.section import save_section
from lat_sim.data.bag_writer import write_raw_bag
from lat_sim.data.drives import SyntheticDriveOptions, synthetic_drive
from lat_sim.data.synthetic import random_sections

pytestmark = pytest.mark.slow

GOOD_CFP = ["--cfp", "14.9,3.38e4,1.61e6,2.34e5,8.46e3,1"]
GOOD_DCFP = ["--dcfp", "14.9,3.38e4,1.61e6,2.34e5,8.46e3"]
LONG = "x" * 300  # a file name longer than any file system takes (255 bytes)


def executable(name: str) -> Path:
    """The executable where ``ros2 run lat_sim <name>`` finds it (the ament index)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix("lat_sim")
    except PackageNotFoundError:
        pytest.fail("lat_sim is not in the ament index; run `make setup` (colcon build) first")
    return Path(prefix) / "lib" / "lat_sim" / name


# (executable, arguments with {placeholders} of the inputs fixture); ``o`` is a new
# folder of the case's own.
CASES = [
    # prepare: missing, garbage, truncated and unusable inputs; bad numbers; bad -o
    ("prepare", ["{missing}", "-o", "{o}"]),
    ("prepare", ["{garbage_mcap}", "-o", "{o}"]),
    ("prepare", ["{garbage_dir}", "-o", "{o}"]),
    ("prepare", ["{cut_bag}", "-o", "{o}"]),
    ("prepare", ["{a_file}", "-o", "{o}"]),
    ("prepare", ["{bag}", "{bag}", "-o", "{o}"]),
    ("prepare", ["{bag}", "-o", "{o}", "--split"]),
    ("prepare", ["{bag}", "-o", "{o}", "--ts", "nan"]),
    ("prepare", ["{bag}", "-o", "{o}", "--horizon", "-3"]),
    ("prepare", ["{bag}", "-o", "{o}", "--max-section", "inf"]),
    ("prepare", ["{bag}", "-o", "{a_file}"]),
    ("prepare", ["{bag}", "-o", "{a_file}/out"]),
    ("prepare", ["{bag}", "-o", "{tmp}/" + LONG]),
    ("prepare", ["{bag}", "-o", "{dangling_link}"]),
    ("prepare", ["{bag}", "-o", "{foreign_dir}"]),
    ("prepare", ["-o", "{o}"]),
    ("prepare", ["{bag}", "-o", "{o}", "--seed", "-1"]),
    # evaluate: missing, garbage, truncated and inconsistent sections; bad numbers
    ("evaluate", ["--prepared", "{missing}", *GOOD_CFP, *GOOD_DCFP]),
    ("evaluate", ["--prepared", "{garbage_npz}", *GOOD_CFP, *GOOD_DCFP]),
    ("evaluate", ["--prepared", "{truncated_npz}", *GOOD_CFP, *GOOD_DCFP]),
    ("evaluate", ["--prepared", "{nan_npz}", *GOOD_CFP, *GOOD_DCFP]),
    ("evaluate", ["--prepared", "{empty_dir}", *GOOD_CFP, *GOOD_DCFP]),
    ("evaluate", ["--prepared", "{npz}", "--cfp", "1,2,3", *GOOD_DCFP]),
    ("evaluate", ["--prepared", "{npz}", *GOOD_CFP, "--dcfp", "-1,1,1,1,1"]),
    ("evaluate", [*GOOD_CFP, *GOOD_DCFP]),
    # make_bag: bad numbers, sources and outputs
    ("make_bag", ["synthetic", "-o", "{a_file}", "--duration", "6"]),
    ("make_bag", ["synthetic", "-o", "{a_file}/bag", "--duration", "6"]),
    ("make_bag", ["synthetic", "-o", "{bag}", "--duration", "6"]),
    ("make_bag", ["synthetic", "-o", "{o}", "--duration", "2"]),
    ("make_bag", ["udacity", "-o", "{o}", "--source", "{missing}"]),
    ("make_bag", ["comma", "-o", "{o}", "--source", "{garbage_npz}"]),
    ("make_bag", ["bogus", "-o", "{o}"]),
    ("make_bag", ["synthetic", "-o", "{o}", "--duration", "nan"]),
    ("make_bag", ["synthetic", "-o", "{o}", "--duration", "6", "--lane-rate", "nan"]),
    ("make_bag", ["synthetic", "-o", "{o}", "--duration", "6", "--seed", "-1"]),
    ("make_bag", ["synthetic", "-o", "{tmp}/" + LONG, "--duration", "6"]),
    ("make_bag", ["synthetic", "-o", "{o}", "--duration", "inf"]),
    # synthesize
    ("synthesize", ["-o", "{a_file}", "--count", "1"]),
    ("synthesize", ["-o", "{a_file}/out", "--count", "1"]),
    ("synthesize", ["-o", "{tmp}/" + LONG, "--count", "1"]),
    ("synthesize", ["-o", "{o}", "--count", "0"]),
    ("synthesize", ["-o", "{o}", "--u-bound", "-1"]),
    ("synthesize", ["-o", "{o}", "--count", "1", "--seed", "-1"]),
    ("synthesize", ["-o", "{o}", "--count", "1", "--max-duration", "inf"]),
    ("synthesize", ["-o", "{o}", "--count", "1", "--min-duration", "nan"]),
    # make_dataset (only cases that stop before the data is made)
    ("make_dataset", ["-o", "{a_file}"]),
    ("make_dataset", ["-o", "{dataset}"]),
    ("make_dataset", ["-o", "{o}", "--duration", "x"]),
    ("make_dataset", ["-o", "{o}", "--seed", "-1"]),
    ("make_dataset", ["-o", "{o}", "--duration", "0"]),
    ("make_dataset", ["-o", "{o}", "--duration", "nan"]),
    ("make_dataset", ["-o", "{tmp}/" + LONG]),
    ("make_dataset", ["-o", "{o}", "--heading-std", "-0.001"]),
    ("make_dataset", ["-o", "{o}", "--curvature-std", "nan"]),
    # replay and play (the ROS executables): bad numbers and inputs, before any DDS starts
    ("replay", ["{missing}", *GOOD_DCFP]),
    ("replay", ["{garbage_npz}", *GOOD_DCFP]),
    ("replay", ["{npz}", "--dcfp", "1,2"]),
    ("replay", ["{npz}", *GOOD_DCFP, "--timeout", "nan"]),
    ("replay", ["{npz}", *GOOD_DCFP, "--connect-timeout", "-1"]),
    ("replay", ["{npz}", *GOOD_DCFP, "--rate", "0"]),
    ("replay", ["{npz}", *GOOD_DCFP, "--max-steps", "0"]),
    ("replay", ["{npz}", *GOOD_DCFP, "--record", "{a_file}"]),
    ("sim", ["{npz}", *GOOD_DCFP, "--timeout", "inf"]),
    ("play", ["{bag}", "--timeout", "0"]),
    ("play", ["{bag}", "--max-steps", "x"]),
    ("play", ["{bag}", "--rate", "-2"]),
    ("play", ["{bag}", "--record", "{a_file}"]),
    # the dispatcher
    ("lat_sim", ["bogus"]),
    ("lat_sim", ["prepare", "{missing}", "-o", "{o}"]),
]


def _case_id(case: object) -> str:
    name, args = case.values if hasattr(case, "values") else case  # type: ignore[union-attr]  # a pytest.param or a tuple
    return f"{name} {' '.join(args)}".replace(LONG, "LONG")


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    tmp = tmp_path_factory.mktemp("faults")
    drive, _ = synthetic_drive(2, SyntheticDriveOptions(duration_s=12.0))
    bag = write_raw_bag(tmp / "bag", drive)
    cut = shutil.copytree(bag, tmp / "cut_bag")
    (mcap,) = cut.glob("*.mcap")
    mcap.write_bytes(mcap.read_bytes()[:2000])
    (tmp / "garbage.mcap").write_bytes(np.random.default_rng(1).bytes(3000))
    (tmp / "garbage_dir").mkdir()
    (tmp / "garbage_dir" / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    (section,) = random_sections(3, 1, duration_s=(6.0, 6.0))
    npz = save_section(section, tmp / "npz_dir" / "s.npz")
    (tmp / "truncated.npz").write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])
    (tmp / "garbage.npz").write_bytes(np.random.default_rng(2).bytes(5000))
    arrays = section.arrays()
    arrays["v_sim"][3] = np.nan
    np.savez(tmp / "nan.npz", **arrays)
    (tmp / "empty_dir").mkdir()
    (tmp / "a_file").write_text("not a folder\n")
    (tmp / "dangling_link").symlink_to(tmp / "nowhere")
    (tmp / "foreign_dir").mkdir()
    (tmp / "foreign_dir" / "notes.txt").write_text("mine\n")
    (tmp / "dataset" / "bags").mkdir(parents=True)
    return {
        "tmp": str(tmp),
        "bag": str(bag),
        "cut_bag": str(cut),
        "missing": str(tmp / "missing"),
        "garbage_mcap": str(tmp / "garbage.mcap"),
        "garbage_dir": str(tmp / "garbage_dir"),
        "npz": str(npz),
        "npz_dir": str(npz.parent),
        "truncated_npz": str(tmp / "truncated.npz"),
        "garbage_npz": str(tmp / "garbage.npz"),
        "nan_npz": str(tmp / "nan.npz"),
        "empty_dir": str(tmp / "empty_dir"),
        "a_file": str(tmp / "a_file"),
        "dangling_link": str(tmp / "dangling_link"),
        "foreign_dir": str(tmp / "foreign_dir"),
        "dataset": str(tmp / "dataset"),
    }


def _run(name: str, args: list[str]) -> subprocess.CompletedProcess:
    for attempt in range(3):
        try:
            return subprocess.run(
                [str(executable(name)), *args], capture_output=True, text=True, timeout=120
            )
        except OSError as err:
            # Starting processes from two threads at once has failed here, rarely, with
            # EFAULT in the exec (a fault of the starting, not of the executable).
            if err.errno != errno.EFAULT or attempt == 2:
                raise
    raise AssertionError("unreachable")


@pytest.fixture(scope="module")
def runs(inputs: dict[str, str]) -> dict[str, Future]:
    """Every case started, two at a time; each test waits for its own."""
    pool = ThreadPoolExecutor(max_workers=2)
    started: dict[str, Future] = {}
    for i, case in enumerate(CASES):
        name, args = case.values if hasattr(case, "values") else case
        values = inputs | {"o": f"{inputs['tmp']}/out{i}"}
        started[_case_id(case)] = pool.submit(_run, name, [a.format(**values) for a in args])
    yield started
    pool.shutdown(wait=True, cancel_futures=True)


@pytest.mark.parametrize(("name", "args"), CASES, ids=[_case_id(c) for c in CASES])
def test_a_bad_argument_or_input_is_one_line_and_a_non_zero_exit(
    runs: dict[str, Future], name: str, args: list[str]
) -> None:
    done = runs[_case_id((name, args))].result()
    assert done.returncode not in (0, None), done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    assert done.stderr.count("\n") == 1 and done.stderr.endswith("\n"), done.stderr
    assert done.stderr.startswith("lat_sim") and ": error: " in done.stderr


def _bags(folder: Path, count: int) -> list[Path]:
    drive, _ = synthetic_drive(4, SyntheticDriveOptions(duration_s=40.0))
    first = write_raw_bag(folder / "drive0", drive)
    return [first] + [shutil.copytree(first, folder / f"drive{i}") for i in range(1, count)]


def _wait_for(path: Path, process: subprocess.Popen, timeout_s: float = 60.0) -> None:
    """Until path has content (the lock file, written once prepare runs and holds it)."""
    end = time.monotonic() + timeout_s
    while not (path.exists() and path.stat().st_size):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < end, f"{path} did not appear"
        time.sleep(0.02)


def test_prepare_interrupted_while_loading_and_a_second_prepare_meanwhile(
    tmp_path: Path,
) -> None:
    """The first prepare holds the lock while it loads: a second into the same folder is
    refused with one line naming the first's pid; Ctrl-C (SIGINT) then ends the first
    with one line, exit 130, and nothing written (no output, no staging, no lock)."""
    bags = _bags(tmp_path / "bags", 12)  # loading them takes far longer than the second run
    out = tmp_path / "prepared"
    first = subprocess.Popen(
        [str(executable("prepare")), *map(str, bags), "-o", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # A shell without job control starts its background jobs with SIGINT ignored, and
        # children inherit that: give prepare the disposition a terminal's Ctrl-C meets.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        _wait_for(tmp_path / ".prepared.lock", first)
        second = _run("prepare", [str(bags[0]), "-o", str(out)])
        assert second.returncode == 1
        assert second.stderr.count("\n") == 1, second.stderr
        assert f"is being written by lat_sim prepare (pid {first.pid} on " in second.stderr
        assert first.poll() is None, "the first prepare ended before the interrupt"
        first.send_signal(signal.SIGINT)
        _, err = first.communicate(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 130
    assert err == "lat_sim prepare: error: interrupted; the output is as it was\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bags"]


def _interrupted(args: list[str], wait_for: Path | str, timeout_s: float = 60.0) -> tuple[int, str]:
    """Run an executable, Ctrl-C (SIGINT) it once ``wait_for`` exists (a path, or a glob
    pattern: an output is written in a staging folder first), return (status, stderr)."""
    process = subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        _wait_for_path(wait_for, process, timeout_s)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    return process.returncode, err


def _wait_for_path(path: Path | str, process: subprocess.Popen, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s

    def there() -> bool:
        if isinstance(path, Path):
            return path.exists()
        return bool(glob.glob(path))

    while not there():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < end, f"{path} did not appear"
        time.sleep(0.005)


def test_make_bag_interrupted_while_writing_leaves_no_partial_bag(tmp_path: Path) -> None:
    """Ctrl-C once the bag folder exists (the messages are being written): exit 130, one
    line, and the folder gone (a partial bag would read as a shorter drive)."""
    bag = tmp_path / "bag"
    args = [str(executable("make_bag")), "synthetic", "-o", str(bag), "--duration", "3000"]
    status, err = _interrupted(args, f"{tmp_path}/.bag.staging-*/bag/*")
    assert status == 130, err
    assert err == f"lat_sim make_bag: error: interrupted; {bag} was not written\n"
    assert list(tmp_path.iterdir()) == []


def test_make_dataset_interrupted_keeps_nothing(tmp_path: Path) -> None:
    """Ctrl-C once the first bag is being written: exit 130, one line, no bags kept (a
    dataset is made whole or not at all, and a second run is not refused for a partial one)."""
    out = tmp_path / "dataset"
    args = [str(executable("make_dataset")), "-o", str(out), "--duration", "400"]
    status, err = _interrupted(args, f"{tmp_path}/.dataset.staging-*/dataset/bags/drive_000")
    assert status == 130, err
    assert err == f"lat_sim make_dataset: error: interrupted; nothing kept in {out}\n"
    assert not (out / "bags").exists() and not (out / "prepared").exists()
