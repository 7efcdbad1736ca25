"""The ROS descriptors of the planner's parameters (design section 4).

Each parameter's name, description and range are written once, in
:data:`lat_planner.planner_parameters.PARAMETER_SPECS` (weights, horizon, bounds) and
:data:`~lat_planner.planner_parameters.STARTUP_SPECS` (start-up settings); this module
only turns them into ``ParameterDescriptor`` messages (``ros2 param describe`` shows
them, and the tuner reads the ranges from them).
"""

from __future__ import annotations

from dataclasses import fields

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)

from lat_planner.planner_parameters import PARAMETER_SPECS, STARTUP_SPECS, StartupParameters
from lat_planner.solvers import SOLVER_NAMES, SOLVERS
from lat_planner.topic_table import CycleMode
from lat_planner.weights import STATE_WEIGHT_NAMES


def planner_descriptor(name: str) -> ParameterDescriptor:
    """The descriptor of a planner parameter (:class:`PlannerParameters`)."""
    spec = PARAMETER_SPECS[name]
    if name == "speed_breakpoints":
        return ParameterDescriptor(
            name=name,
            type=ParameterType.PARAMETER_DOUBLE_ARRAY,
            description=spec.description,
            additional_constraints=f"increasing, each in [{spec.low:g}, {spec.high:g}] m/s",
        )
    if name in STATE_WEIGHT_NAMES:
        # A double (a constant weight, as every params file before schedules) or a double
        # array of one value per speed breakpoint: typed dynamically, checked by
        # PlannerParameters (the range below applies to a double; an array's elements
        # are checked against the same range there).
        return ParameterDescriptor(
            name=name,
            dynamic_typing=True,
            description=f"{spec.description}; or one per speed_breakpoints value",
            additional_constraints=f"double or double array, each in [{spec.low:g}, {spec.high:g}]",
            floating_point_range=[
                FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)
            ],
        )
    if isinstance(spec.low, int) and isinstance(spec.high, int):
        return ParameterDescriptor(
            name=name,
            type=ParameterType.PARAMETER_INTEGER,
            description=spec.description,
            integer_range=[IntegerRange(from_value=spec.low, to_value=spec.high, step=1)],
        )
    return ParameterDescriptor(
        name=name,
        type=ParameterType.PARAMETER_DOUBLE,
        description=spec.description,
        floating_point_range=[
            FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)
        ],
    )


_STARTUP_DESCRIPTIONS = {
    "qp_solver": "QP solver (the same plans to 1e-9): "
    + "; ".join(f"{e.name}: {e.description}" for e in SOLVERS.values()),
    "publish_path": "publish ~/path for viewers",
    "wait_for_accel": "lockstep: plan a stamp only once accel stamped the same has arrived too "
    "(deterministic kappa_dot in lock-step replays)",
    "autostart": "go through configure and activate at start (default true); false: wait "
    "for the lifecycle services (`ros2 lifecycle set ... configure`)",
    "cycle_mode": "lockstep (default: plan a stamp once its inputs with that stamp arrived; "
    "replays) or timer (plan every sample_time on the node clock from the newest fresh "
    "inputs; a vehicle)",
}


def startup_descriptor(name: str) -> ParameterDescriptor:
    """The descriptor of a start-up setting (:class:`StartupParameters`)."""
    if name == "qp_solver":
        return ParameterDescriptor(
            description=_STARTUP_DESCRIPTIONS[name],
            additional_constraints=f"one of {', '.join(SOLVER_NAMES)}",
        )
    if name == "cycle_mode":
        return ParameterDescriptor(
            description=_STARTUP_DESCRIPTIONS[name],
            additional_constraints=f"one of {', '.join(m.value for m in CycleMode)}",
        )
    if name not in STARTUP_SPECS:
        return ParameterDescriptor(description=_STARTUP_DESCRIPTIONS[name])
    spec = STARTUP_SPECS[name]
    default = next(f.default for f in fields(StartupParameters) if f.name == name)
    description = f"{spec.description} (default {default})"
    if isinstance(spec.low, int) and isinstance(spec.high, int):
        return ParameterDescriptor(
            description=description,
            integer_range=[IntegerRange(from_value=spec.low, to_value=spec.high, step=1)],
        )
    return ParameterDescriptor(
        description=description,
        floating_point_range=[
            FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)
        ],
    )
