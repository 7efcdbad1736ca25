"""Workspace-wide test set-up (every package's tests and test/).

- DDS stays on loopback and each session has a domain id of its own, set
  before anything can start DDS (design section 6).
- Tests marked ``ros`` import rclpy or ROS message packages, or start nodes;
  every other test runs without them. A session that selects no ``ros`` test
  (``pytest -m "not ros"``, or any run of core tests alone) fails at the end
  if rclpy or a ROS message package was imported anyway, naming the modules:
  the cores must stay importable and testable without ROS (style section 1).
- Tests marked ``slow`` (seconds each: the sample bags remade, every
  installed executable started, the evaluator contract at the search-space
  corners) run in the full suite (no ``-m``). A ``-m`` selection that does not
  name ``slow`` leaves them out, so ``pytest -m "not ros"`` is the quick core
  loop; ``--run-slow`` (or ``-m`` naming ``slow``) brings them back.
"""

from __future__ import annotations

import contextlib
import os
import random
import re
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

# Set before anything can start DDS: discovery stays on this machine, and
# parallel runs never see each other.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# The lock-step replays' Fast DDS profiles (lat_planner.ros.runtime sets the same on import;
# here before any test can start a ROS context: Fast DDS reads the file once per process).
os.environ.setdefault(
    "FASTRTPS_DEFAULT_PROFILES_FILE",
    str(Path(__file__).resolve().parent / "src/lat_planner/lat_planner/ros/fastdds_lockstep.xml"),
)
os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 100)))
# Set before numpy is imported (nothing before this file imports it): one BLAS thread.
# The tests' matrices are small (QPs of at most a few hundred unknowns), where a second
# OpenBLAS thread gains nothing, and on 2 cores with anything else running (a planner
# node the ros tests started, numba's threads, another process) its handovers made
# single solves 3-30 times slower (test_qp_solver: 1.4 s quiet, up to 9 s loaded).
# Numerics do not depend on it (the checks hold to their tolerances either way).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# rclpy, its interface packages and every message package (``nav_msgs``, ...).
ROS_MODULE = re.compile(r"(rclpy|rcl_interfaces|builtin_interfaces|rosidl_\w+|\w+_msgs)(\.|$)")
_SELECTS_ROS = pytest.StashKey[bool]()
_ROS_LEAK = pytest.StashKey[str]()
_SLOW_LEFT_OUT = pytest.StashKey[int]()


def ros_modules() -> list[str]:
    """The top-level ROS packages imported in this process."""
    return sorted({n.split(".")[0] for n in sys.modules if ROS_MODULE.match(n)})


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--run-slow",
        action="store_true",
        help="with -m: also run the tests marked slow (the full suite, no -m, runs them anyway)",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    markexpr = config.getoption("markexpr")
    if not markexpr or "slow" in markexpr or config.getoption("--run-slow"):
        return
    slow = [item for item in items if item.get_closest_marker("slow")]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if not item.get_closest_marker("slow")]
        config.stash[_SLOW_LEFT_OUT] = len(slow)


def pytest_collection_finish(session: pytest.Session) -> None:
    # After -m/-k deselection: the items that will run.
    session.config.stash[_SELECTS_ROS] = any(i.get_closest_marker("ros") for i in session.items)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if session.config.stash.get(_SELECTS_ROS, True):
        return
    loaded = ros_modules()
    if loaded:
        session.config.stash[_ROS_LEAK] = (
            f"no test marked 'ros' was selected, yet {', '.join(loaded)} got imported: "
            "a core module, or a test without the 'ros' mark, imports ROS"
        )
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    slow = terminalreporter.config.stash.get(_SLOW_LEFT_OUT, 0)
    if slow:
        terminalreporter.write_line(
            f"{slow} tests marked slow left out by -m; add --run-slow to run them too"
        )
    message = terminalreporter.config.stash.get(_ROS_LEAK, None)
    if message:
        terminalreporter.write_sep("=", "ROS imported outside 'ros' tests", red=True, bold=True)
        terminalreporter.write_line(message, red=True)


# -- faults of the file system -------------------------------------------------


class FullDisk:
    """A file system that is full or refuses writes below chosen folders, injected at
    the system calls every output goes through (``os.fsync`` of a written file, the
    ``mkstemp`` of a temporary one), for tests that cannot mount a small tmpfs (no
    root): the error is the kernel's own ``OSError`` (ENOSPC, EACCES)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        import tempfile

        self.full: list[tuple[Path, int]] = []
        real_fsync, real_mkstemp = os.fsync, tempfile.mkstemp

        def fsync(fd: int) -> None:
            code = self._code(Path(os.readlink(f"/proc/self/fd/{fd}")))
            if code is not None:
                raise OSError(code, os.strerror(code))
            real_fsync(fd)

        def mkstemp(*args: object, **kwargs: object) -> tuple[int, str]:
            folder = kwargs.get("dir")
            if folder is not None:
                code = self._code(Path(str(folder)) / "x")
                if code is not None and code != __import__("errno").ENOSPC:
                    raise OSError(code, os.strerror(code), str(folder))
            return real_mkstemp(*args, **kwargs)  # type: ignore[arg-type]

        monkeypatch.setattr(os, "fsync", fsync)
        monkeypatch.setattr(tempfile, "mkstemp", mkstemp)

    def _code(self, path: Path) -> int | None:
        for folder, code in self.full:
            if path.resolve().is_relative_to(folder.resolve()):
                return code
        return None

    def fill(self, folder: Path, code: int | None = None) -> None:
        """From now on writes below ``folder`` fail with ``code`` (default ENOSPC)."""
        import errno

        self.full.append((folder, errno.ENOSPC if code is None else code))

    def free(self) -> None:
        self.full.clear()


@pytest.fixture
def full_disk(monkeypatch: pytest.MonkeyPatch) -> FullDisk:
    """:class:`FullDisk`: ``full_disk.fill(folder)`` makes writes below it fail."""
    return FullDisk(monkeypatch)


# -- fixtures of the 'ros' tests ---------------------------------------------
#
# Shared by the planner's, the sim's and the workspace's ros tests, so the
# session starts the installed planner once. Everything ROS is imported
# inside the fixtures: collecting a ros test module imports no ROS.

BAGS = Path(__file__).resolve().parent / "bags"


@pytest.fixture(scope="session")
def session_domain_id() -> int:
    return int(os.environ["ROS_DOMAIN_ID"])


@pytest.fixture(scope="session")
def default_params(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A params file of the planner's defaults (parameters_yaml of PlannerParameters()),
    set up for lock-step replays: kappa_dot from the sim's accel (``wait_for_accel``)."""
    from lat_planner.planner_parameters import PlannerParameters, parameters_yaml

    path = tmp_path_factory.mktemp("planner") / "planner.yaml"
    path.write_text(parameters_yaml(PlannerParameters(), extra={"wait_for_accel": True}))
    return path


@pytest.fixture(scope="session")
def planner(default_params: Path, session_domain_id: int) -> Iterator[object]:
    """The installed planner node on the session's domain, started once, with its
    default parameters whenever no ``sim`` test runs (``sim`` restores them)."""
    from lat_planner.ros.launch import start_planner

    process = start_planner(default_params, domain_id=session_domain_id)
    yield process
    process.close()


@contextlib.contextmanager
def _sim_node() -> Iterator[object]:
    import rclpy
    from lat_planner.planner_parameters import PlannerParameters
    from lat_sim.ros import sim_node

    defaults = PlannerParameters().as_dict()
    context = sim_node.init_context()
    node = sim_node.SimNode(context=context)
    try:
        node.wait_for_planner(30.0)
        assert node.set_planner_parameters(defaults).successful
        yield node
        assert node.set_planner_parameters(defaults).successful
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.fixture
def sim(planner: object) -> Iterator[object]:
    """A sim node on the session's domain. The planner has its defaults before and
    after: tests that use ``planner`` alone (the replay CLI) see the defaults too."""
    with _sim_node() as node:
        yield node


@pytest.fixture(scope="module")
def module_sim(planner: object) -> Iterator[object]:
    """``sim`` shared by a module's tests that leave the planner as they found it
    (a new node costs up to seconds of discovery)."""
    with _sim_node() as node:
        yield node


@pytest.fixture(scope="session")
def comma_section() -> object:
    """The first prepared section of the committed comma2k19 sample bag."""
    from lat_sim.data.inputs import load_drive_sections

    return load_drive_sections([BAGS / "comma2k19_example1"])[0]
