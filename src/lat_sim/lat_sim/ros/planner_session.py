"""One worker of a replay or a tuning through a planner spec (design section 11): the
node's process, started in a namespace of its own, and the lock-step replay beside it.

* :meth:`PlannerSession.start` starts the node (``command`` + the tool's ``--ros-args``),
  waits for it in the graph and sets the spec's ``fixed`` values once;
* :meth:`PlannerSession.evaluate` sets a candidate's parameters in one atomic call and
  replays the sections (``reset: clock``: one process, the clock jumps back to each
  section's start; ``reset: restart``: a fresh process per section). A node that
  crashes is restarted and the candidate tried once more; a second crash is the
  candidate's failure (:class:`~lat_sim.ros.lockstep_replay.NodeCrashedError`);
* :meth:`PlannerSession.close` stops the node (SIGINT, SIGTERM, SIGKILL of its group)
  and the replay node, whatever happened.
"""

from __future__ import annotations

import itertools
import os
import signal
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import rclpy
from lat_planner.node_process import NodeProcess, ros_arguments, use_lockstep_profiles
from lat_planner.weights import DesiredCostFunctionParameters

from lat_sim.closed_loop.cost import settle_rows
from lat_sim.closed_loop.driving_dynamics import driving_dynamics, section_dynamics, settled
from lat_sim.closed_loop.evaluation import Evaluation, section_cost, total
from lat_sim.closed_loop.ride_limits import figures_of_dynamics
from lat_sim.closed_loop.section import PreparedSection
from lat_sim.closed_loop.simulation import ClosedLoopResult
from lat_sim.errors import SimError
from lat_sim.planners.converters import converter_for
from lat_sim.planners.failures import CandidateFailedError, NodeCrashedError
from lat_sim.planners.spec import DeclaredParameter, PlannerSpec, Reset
from lat_sim.ros.lockstep_replay import LockstepReplay

START_TIMEOUT_S = 60.0
_SESSIONS = itertools.count()


_CONTEXTS: dict[int | None, Any] = {}
_CONTEXTS_LOCK = threading.Lock()


def shared_context(domain_id: int | None = None) -> Any:
    """This process's rclpy context for the sessions of a domain, made once: every context
    is a DDS participant, and a process that made one per session (a test session, a
    long tuning with restarts) ran out of them (a fresh node then never appeared in the
    graph). The lock-step Fast DDS profile is set before the first one."""
    with _CONTEXTS_LOCK:
        context = _CONTEXTS.get(domain_id)
        if context is None or not context.ok():
            use_lockstep_profiles()  # before the context's DDS participant exists
            context = rclpy.context.Context()
            rclpy.init(args=[], context=context, domain_id=domain_id)
            _CONTEXTS[domain_id] = context
        return context


def worker_namespace(worker: int) -> str:
    """A namespace no other worker, run or user on this domain has."""
    return f"/lat_tuning_{os.getpid()}_{next(_SESSIONS)}_w{worker}"


class PlannerSession:
    """A planner node of a spec and its replay, in one namespace (module docstring)."""

    def __init__(
        self,
        spec: PlannerSpec,
        worker: int = 0,
        params_file: str | Path | None = None,
        domain_id: int | None = None,
        start_timeout_s: float = START_TIMEOUT_S,
        settle_s: float = 0.0,
    ) -> None:
        """``settle_s``: the first seconds of every section that J leaves out (they run)."""
        self.spec = spec
        self.settle_s = settle_s
        self.worker = worker
        self.params_file = params_file
        self.start_timeout_s = start_timeout_s
        self.converter = converter_for(spec.output.type_name)
        self.cancel = threading.Event()  # set by another thread: the replay stops
        self.crashes = 0  # restarts after a crash, in all
        self._context = shared_context(domain_id)
        self.replay: LockstepReplay | None = None
        self._applied: dict[str, Any] = {}
        try:
            self.start()
        except BaseException:
            self.close()
            raise

    @property
    def namespace(self) -> str:
        return self.live.get_namespace()

    @property
    def node_name(self) -> str:
        """The planner node's fully qualified name (of its current start)."""
        return self.live.node_fqn

    def interrupt_node(self) -> None:
        """SIGINT to the node's process group, not waiting (:meth:`close` waits)."""
        replay = self.replay
        if replay is not None and replay.process is not None and replay.process.poll() is None:
            try:
                os.killpg(replay.process.pid, signal.SIGINT)
            except ProcessLookupError:
                pass

    @property
    def live(self) -> LockstepReplay:
        if self.replay is None:
            raise SimError(f"planner session of {self.spec.node} is closed")
        return self.replay

    def start(self) -> None:
        """Start the node's process and wait for it; the fixed values set. Every start is
        in a namespace of its own, with a replay node of its own: a crashed node's readers
        stay in DDS's discovery for seconds, and a writer that matched them would wait
        for their acknowledgement."""
        self.stop_node()
        namespace = worker_namespace(self.worker)
        self.replay = LockstepReplay(self.spec, namespace, self._context, self.cancel)
        command = [*self.spec.command, *ros_arguments(self.namespace, self.params_file)]
        try:
            self.replay.process = NodeProcess(command)
        except OSError as err:
            raise SimError(f"planner spec {self.spec.source}: {err}") from err
        self.replay.wait_for_planner(self.start_timeout_s)
        self._applied = {}
        if self.spec.fixed:
            self.live.set_planner_parameters(dict(self.spec.fixed))

    def stop_node(self) -> None:
        """Stop the node's process and remove its replay node."""
        replay, self.replay = self.replay, None
        if replay is None:
            return
        try:
            if replay.process is not None:
                replay.process.close()
        finally:
            replay.destroy_node()

    def declared_parameters(self) -> dict[str, DeclaredParameter]:
        return self.live.planner_declarations()

    def apply(self, values: Mapping[str, Any]) -> None:
        """Set a candidate's values (one atomic call; only what differs from the last)."""
        changed = {k: v for k, v in values.items() if self._applied.get(k, object()) != v}
        self.live.set_planner_parameters(changed)
        self._applied.update(changed)

    def _replay(
        self,
        sections: Sequence[PreparedSection],
        values: Mapping[str, Any],
        rows: int | None,
        on_section: Callable[[int], None] | None,
    ) -> list[ClosedLoopResult]:
        results = []
        for index, section in enumerate(sections):
            if index and self.spec.reset is Reset.RESTART:
                self.start()
            self.apply(values)
            results.append(self.live.run_section(section, self.converter, rows))
            if on_section is not None:
                on_section(index)
        return results

    def closed_loops(
        self,
        sections: Sequence[PreparedSection],
        values: Mapping[str, Any] | None = None,
        rows: int | None = None,
        on_section: Callable[[int], None] | None = None,
    ) -> list[ClosedLoopResult]:
        """The closed loop of every section with the node at ``values`` (None: as it
        started); a crash restarts the node and the candidate runs once more."""
        values = dict(values or {})
        for attempt in (1, 2):
            try:
                if self.spec.reset is Reset.RESTART or not self._node_alive():
                    self.start()
                return self._replay(sections, values, rows, on_section)
            except NodeCrashedError:
                self.crashes += 1
                self.start()  # the next candidate (or this one's retry) finds a node
                if attempt == 2:
                    raise
        raise AssertionError("unreachable")

    def _node_alive(self) -> bool:
        replay = self.replay
        return replay is not None and replay.process is not None and replay.process.poll() is None

    def evaluate(
        self,
        sections: Sequence[PreparedSection],
        dcfp: DesiredCostFunctionParameters,
        values: Mapping[str, Any] | None = None,
        rows: int | None = None,
    ) -> Evaluation:
        """J of the node at ``values`` over ``sections`` (the JSON of ``evaluate``)."""
        return self.evaluate_with_figures(sections, dcfp, values, rows, figures=False)[0]

    def evaluate_with_figures(
        self,
        sections: Sequence[PreparedSection],
        dcfp: DesiredCostFunctionParameters,
        values: Mapping[str, Any] | None = None,
        rows: int | None = None,
        figures: bool = True,
    ) -> tuple[Evaluation, dict[str, float]]:
        """J and the driving-dynamics figures that ``--limit`` knows (pooled over the
        sections' settled rows; empty with ``figures`` false), from one replay."""
        started = time.perf_counter()
        results = self.closed_loops(sections, values, rows)
        first = [settle_rows(self.settle_s, s.ts) for s in sections]
        costs = [
            section_cost(s.name, r, dcfp, f)
            for s, r, f in zip(sections, results, first, strict=True)
        ]
        evaluation = total(costs, time.perf_counter() - started)
        if not figures:
            return evaluation, {}
        drives = [
            settled(section_dynamics(s, r), f)
            for s, r, f in zip(sections, results, first, strict=True)
        ]
        return evaluation, figures_of_dynamics(driving_dynamics(drives))

    def state_warning(
        self, sections: Sequence[PreparedSection], dcfp: DesiredCostFunctionParameters
    ) -> str | None:
        """Replay the shortest section twice with the node as started: a warning where
        the two costs differ (the node keeps state across sections), else None. With
        ``reset: restart`` every section has a fresh node: nothing to check."""
        if self.spec.reset is Reset.RESTART:
            return None
        first = [min(sections, key=lambda s: s.steps)]
        a = self.evaluate(first, dcfp).total_cost
        b = self.evaluate(first, dcfp).total_cost
        if a == b:
            return None
        return (
            f"node {self.spec.node} gave J {a:.6g}, then {b:.6g} on section {first[0].name} "
            "replayed twice: it keeps state across sections; `reset: restart` in the spec "
            "gives every section a fresh node (slower, but each candidate then starts alike)"
        )

    def close(self) -> None:
        """Stop the node and remove the replay node (the process's context stays)."""
        self.stop_node()

    def __enter__(self) -> PlannerSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["CandidateFailedError", "NodeCrashedError", "PlannerSession", "worker_namespace"]
