"""The objective through running ROS 2 nodes: planner processes and sim nodes.

``workers`` planner/sim pairs run side by side, each in its own namespace
(``/lat_tuner_w<i>``: ``__ns`` moves every topic of the pair, no remaps): the planner
is the installed ``lat_planner planner`` executable, started as a process;
the sim node lives in this process. A candidate is evaluated by setting its
weights and decay on its pair's planner through the standard parameter
services (SetParametersAtomically, what ``ros2 param set`` uses) and replaying
all training sections in lock-step; candidates are spread over the pairs.
The cost equals the in-process backend's (tested); it is far slower, and
exists to tune, or check, exactly the planner node that will run in the car.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from typing import TYPE_CHECKING

import numpy as np
from lat_planner.errors import PlannerError
from lat_planner.planner_parameters import yaml_value
from lat_planner.ros.launch import PlannerProcess, installed_executable, start_planner
from lat_planner.weights import WEIGHT_NAMES, DesiredCostFunctionParameters
from lat_sim.closed_loop.section import PreparedSection
from numpy.typing import NDArray

from lat_tuner.errors import TunerError

if TYPE_CHECKING:  # imported where it is used: importing this module starts no ROS
    from lat_sim.ros.sim_node import SimNode

# The planner's own settings for a lock-step replay: kappa_dot from the sim's accel
# (deterministic), as the sim node checks at every step.
REPLAY_SETTINGS = {"wait_for_accel": "true"}
STOP_TIMEOUT_S = 3.0  # after SIGTERM, then SIGKILL


class RosBackend:
    """Candidates evaluated by lock-step replays through ``workers`` planner nodes."""

    def __init__(
        self,
        sections: Sequence[PreparedSection],
        dcfp: DesiredCostFunctionParameters,
        workers: int = 1,
        timeout_s: float = 20.0,
        settle_s: float = 0.0,
    ) -> None:
        from lat_sim.errors import SimError
        from lat_sim.ros.sim_node import (
            SimNode,
            init_context,
            planner_parameters_for,
            section_geometry,
        )

        # Never let DDS leave this machine, whoever started us.
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        if os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] != "LOCALHOST":
            raise TunerError("the ros backend needs ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST")
        self.sections = list(sections)
        self.dcfp = dcfp
        self.steps_per_candidate = sum(s.steps - 1 for s in self.sections)
        self.timeout_s = timeout_s
        from lat_tuner.backends.settle import check_settle

        self.first_rows = check_settle(self.sections, settle_s)
        settings = planner_parameters_for(self.sections)
        for section in self.sections:
            try:
                section_geometry(section)
            except SimError as err:
                raise TunerError(f"the ros backend cannot replay this data: {err}") from err
        try:
            installed_executable()
        except PlannerError as err:
            raise TunerError(f"the ros backend needs the built workspace: {err}") from err
        self.context = init_context()
        self.pairs: list[tuple[PlannerProcess, SimNode, str]] = []
        try:
            for i in range(workers):
                namespace = f"/lat_tuner_w{i}"
                process = start_planner(
                    namespace=namespace,
                    parameters={
                        **{k: yaml_value(v) for k, v in settings.items()},
                        **REPLAY_SETTINGS,
                    },
                )
                node = SimNode(context=self.context, namespace=namespace)
                self.pairs.append((process, node, f"{namespace}/lat_planner"))
            for process, node, name in self.pairs:
                self._wait_for_pair(process, node, name.rsplit("/", 1)[0])
        except Exception:
            self.close()
            raise

    def _wait_for_pair(self, process: PlannerProcess, node: SimNode, namespace: str) -> None:
        """Until the pair's planner subscribes to its inputs and publishes its answers."""
        from lat_sim.errors import SimError

        if process.poll() is not None:
            raise TunerError(f"planner {namespace}/lat_planner exited: {process.exit_reason()}")
        try:
            node.wait_for_planner(self.timeout_s)
        except SimError as err:
            reason = process.exit_reason() if process.poll() is not None else ""
            raise TunerError(f"planner {namespace}/lat_planner not ready: {err} {reason}") from err

    def _evaluate(self, pair: tuple[PlannerProcess, SimNode, str], row: NDArray) -> float:
        from lat_sim.closed_loop.evaluation import section_cost
        from lat_sim.errors import EvaluationError, SimError
        from lat_sim.ros.sim_node import (
            PlannerRefusedError,
            ReplayInterruptedError,
            SectionReplay,
            replay,
        )

        process, node, name = pair
        values: dict[str, object] = {
            n: float(v) for n, v in zip(WEIGHT_NAMES, row[:5], strict=True)
        }
        values["decay"] = float(row[5])
        result = node.set_planner_parameters(values, name, self.timeout_s)
        if not result.successful:
            raise TunerError(f"planner {name} rejected candidate {values}: {result.reason}")
        try:
            runs: list[SectionReplay] = []
            replay(node, self.sections, self.dcfp, self.timeout_s, replays=runs)
            # J of the replayed closed loops from the settled rows on (--settle; 0: all).
            return float(
                sum(
                    section_cost(section.name, run.result, self.dcfp, first).cost
                    for section, run, first in zip(
                        self.sections, runs, self.first_rows, strict=True
                    )
                )
            )
        except (PlannerRefusedError, EvaluationError):
            return float("inf")  # the candidate's QP failed or its closed loop diverged
        except ReplayInterruptedError:
            raise
        except SimError as err:
            if process.poll() is not None:
                raise TunerError(f"planner {name} died: {err} {process.exit_reason()}") from err
            raise TunerError(f"replay through planner {name} failed: {err}") from err

    def costs(self, cfp_rows: NDArray[np.float64]) -> NDArray[np.float64]:
        rows = np.atleast_2d(cfp_rows)
        out = np.empty(len(rows))
        groups = [list(range(i, len(rows), len(self.pairs))) for i in range(len(self.pairs))]

        from lat_sim.ros.sim_node import ReplayInterruptedError

        def run(pair_index: int) -> None:
            for j in groups[pair_index]:
                out[j] = self._evaluate(self.pairs[pair_index], rows[j])

        for _, node, _ in self.pairs:
            node.cancel.clear()
        pool = ThreadPoolExecutor(len(self.pairs))
        futures = [pool.submit(run, i) for i in range(len(self.pairs))]
        try:
            pending = set(futures)
            while pending:  # short waits: Ctrl-C is seen at once, not after a replay
                done, pending = wait(pending, timeout=0.1, return_when=FIRST_EXCEPTION)
                for future in done:
                    future.result()
        except (KeyboardInterrupt, ReplayInterruptedError):
            # Ctrl-C: every replay stops at its next wait (at most 0.1 s), nothing is
            # left running, and the caller's interrupted / --resume message follows.
            for _, node, _ in self.pairs:
                node.cancel.set()
            pool.shutdown(wait=True, cancel_futures=True)
            raise KeyboardInterrupt from None
        finally:
            pool.shutdown(wait=True)
        return out

    def close(self) -> None:
        # All planners are asked to stop at once, then waited for (a Ctrl-C leaves
        # within a few seconds however many pairs run, not one stop timeout each).
        for process, node, _ in self.pairs:
            try:
                node.destroy_node()
            finally:
                if process.poll() is None:
                    process.popen.terminate()
        for process, _, _ in self.pairs:
            process.stop(timeout_s=STOP_TIMEOUT_S)
            process.close()
        self.pairs = []
        import rclpy

        rclpy.try_shutdown(context=self.context)
