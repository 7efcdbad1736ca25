"""The objective through running ROS 2 nodes: lat_planner's nodes through the generic
lock-step replay.

``workers`` planner nodes run side by side, each in a namespace of its own, each with
its replay in this process: :class:`lat_sim.ros.planner_session.PlannerSession` over
the shipped spec ``lat_planner`` (the one protocol ``tune --planner`` and ``replay
--planner`` use, design section 11), its N, Ts and bounds fixed from the sections. A
candidate is evaluated by setting its weights and decay on its worker's planner in one
atomic call through the standard parameter services (what ``ros2 param set`` uses) and
replaying all training sections in lock-step; candidates are spread over the workers.
The cost equals the in-process backend's (tested); it is far slower, and exists to tune,
or check, exactly the planner node that will run in the car.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from lat_planner.weights import WEIGHT_NAMES, DesiredCostFunctionParameters
from lat_sim.closed_loop.section import PreparedSection
from numpy.typing import NDArray

from lat_tuner.errors import TunerError

if TYPE_CHECKING:  # imported where it is used: importing this module starts no ROS
    from lat_sim.ros.planner_session import PlannerSession


class RosBackend:
    """Candidates evaluated by lock-step replays through ``workers`` planner nodes."""

    def __init__(
        self,
        sections: Sequence[PreparedSection],
        dcfp: DesiredCostFunctionParameters,
        workers: int = 1,
        timeout_s: float = 5.0,
        settle_s: float = 0.0,
    ) -> None:
        """``timeout_s``: the wait for each step's plan (a QP the planner cannot solve
        gives no plan: that candidate's J is inf after this wait)."""
        from lat_sim.errors import SimError
        from lat_sim.planners.converters import is_known_output_type
        from lat_sim.planners.spec import resolve_spec
        from lat_sim.ros.planner_session import PlannerSession
        from lat_sim.ros.sim_node import planner_parameters_for, section_geometry

        # Never let DDS leave this machine, whoever started us.
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        if os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] != "LOCALHOST":
            raise TunerError("the ros backend needs ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST")
        self.sections = list(sections)
        self.dcfp = dcfp
        self.steps_per_candidate = sum(s.steps - 1 for s in self.sections)
        from lat_tuner.backends.settle import check_settle

        check_settle(self.sections, settle_s)
        for section in self.sections:
            try:
                section_geometry(section)
            except SimError as err:
                raise TunerError(f"the ros backend cannot replay this data: {err}") from err
        settings = planner_parameters_for(self.sections)
        spec = replace(
            resolve_spec("lat_planner", is_known_output_type),
            fixed={**settings},
            timeout_s=timeout_s,
        )
        self.sessions: list[PlannerSession] = []
        try:
            for i in range(workers):  # in this thread: see lat_planner.node_process
                self.sessions.append(PlannerSession(spec, i, settle_s=settle_s))
        except SimError as err:
            self.close()
            raise TunerError(f"the ros backend's planner did not start: {err}") from err
        except BaseException:
            self.close()
            raise

    @property
    def node_names(self) -> list[str]:
        """Each worker's planner node, fully qualified."""
        return [session.node_name for session in self.sessions]

    def _evaluate(self, session: PlannerSession, row: NDArray[np.float64]) -> float:
        from lat_sim.errors import EvaluationError, SimError
        from lat_sim.planners.failures import (
            CandidateFailedError,
            CandidateRefusedError,
            NodeCrashedError,
            ReplayCancelledError,
        )

        values: dict[str, object] = {
            n: float(v) for n, v in zip(WEIGHT_NAMES, row[:5], strict=True)
        }
        values["decay"] = float(row[5])
        name = session.node_name
        try:
            return float(session.evaluate(self.sections, self.dcfp, values).total_cost)
        except ReplayCancelledError:
            raise
        except CandidateRefusedError as err:
            raise TunerError(f"planner {name} rejected candidate {values}: {err}") from err
        except NodeCrashedError as err:
            raise TunerError(f"planner {name} died: {err}") from err
        except (CandidateFailedError, EvaluationError):
            return float("inf")  # no plan (its QP failed) or the closed loop diverged
        except SimError as err:
            raise TunerError(f"replay through planner {name} failed: {err}") from err

    def costs(self, cfp_rows: NDArray[np.float64]) -> NDArray[np.float64]:
        rows = np.atleast_2d(cfp_rows)
        out = np.empty(len(rows))
        groups = [list(range(i, len(rows), len(self.sessions))) for i in range(len(self.sessions))]

        from lat_sim.planners.failures import ReplayCancelledError

        def run(index: int) -> None:
            for j in groups[index]:
                out[j] = self._evaluate(self.sessions[index], rows[j])

        for session in self.sessions:
            session.cancel.clear()
        pool = ThreadPoolExecutor(len(self.sessions))
        futures = [pool.submit(run, i) for i in range(len(self.sessions))]
        try:
            pending = set(futures)
            while pending:  # short waits: Ctrl-C is seen at once, not after a replay
                done, pending = wait(pending, timeout=0.1, return_when=FIRST_EXCEPTION)
                for future in done:
                    future.result()
        except (KeyboardInterrupt, ReplayCancelledError):
            # Ctrl-C: every replay stops at its next wait (at most 0.1 s), nothing is
            # left running, and the caller's interrupted / --resume message follows.
            for session in self.sessions:
                session.cancel.set()
            pool.shutdown(wait=True, cancel_futures=True)
            raise KeyboardInterrupt from None
        finally:
            pool.shutdown(wait=True)
        return out

    def close(self) -> None:
        # Every node is asked to stop at once, then waited for (a Ctrl-C leaves within a
        # few seconds however many workers run, not one stop time each).
        sessions, self.sessions = self.sessions, []
        for session in sessions:
            session.interrupt_node()
        for session in sessions:
            session.close()
