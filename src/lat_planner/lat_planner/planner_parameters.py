"""Parameters of the planner node (design section 4) as one validated value.

The node declares one ROS parameter per field of :class:`PlannerParameters`
(name, type, description and range from :data:`PARAMETER_SPECS`, so each is
written once) and swaps the whole value on a successful set: the on-set
callback builds ``current.with_changes(...)``, validates it and either takes
it or rejects the request with the reason, changing nothing. This module
imports no ROS.
"""

from __future__ import annotations

import math
import sys
from array import array
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, NamedTuple

import yaml

from lat_planner.errors import ParameterError
from lat_planner.solvers import SOLVER_NAMES
from lat_planner.topic_table import CYCLE_MODES
from lat_planner.weights import (
    STATE_WEIGHT_NAMES,
    WEIGHT_NAMES,
    CostFunctionParameters,
    PlannerWeights,
    SpeedScheduledCFP,
)

# "No bound" as a ROS parameter: |u| >= NO_BOUND. A parameter file may say .inf (rcl's
# loader reads it), but `ros2 param load` reads files with rclpy's loader, which turns
# .inf into the string "inf" and is refused for a double; so the node declares and
# reports NO_BOUND, and a dump of its parameters loads back.
# The node reports "no bound" as the largest double, whose repr (1.7976931348623157e+308)
# YAML reads back as a float (PyYAML reads "1e+300", without a dot, as a string).
NO_BOUND = 1e300
NO_BOUND_REPORTED = sys.float_info.max


def bound_value(value: float) -> float:
    """An input bound as the planner uses it: +-inf where |value| >= NO_BOUND."""
    return math.copysign(math.inf, value) if abs(value) >= NO_BOUND else float(value)


def ros_bound_value(value: float) -> float:
    """An input bound as the node declares and reports it: +-the largest double for none."""
    return math.copysign(NO_BOUND_REPORTED, value) if abs(value) >= NO_BOUND else float(value)


class ParameterSpec(NamedTuple):
    """What the node declares for one field (ranges are inclusive, as ROS's)."""

    description: str
    low: float | int
    high: float | int


# Ranges exclude what passes "> 0" but cannot work. Weights: the tuner searches
# log10(w) in [-8, 8] around DCFPs scaled to w_kappa_ddot ~ 1e4, so [1e-12, 1e12]
# holds every candidate; 5e-324 (subnormal) made every cycle fail. Decay: the
# tuner's box is [0.5, 1]; below 0.1 the weights of the horizon's end fall under
# 1e-30 of its start (1e-300 underflowed to 0 and every cycle failed).
# horizon_steps: 200 steps (20 s at 0.1 s) is far beyond any lane camera's view;
# 1000 took 16 s per cycle and blocked the node.
WEIGHT_RANGE = (1e-12, 1e12)
PARAMETER_SPECS: dict[str, ParameterSpec] = {
    "w_lateral_offset": ParameterSpec(
        "w_d of Q_0 (paper eq. 5-6): weight of d^2, 1/m^2", *WEIGHT_RANGE
    ),
    "w_heading": ParameterSpec(
        "w_theta of Q_0: weight of the heading error^2, 1/rad^2", *WEIGHT_RANGE
    ),
    "w_curvature": ParameterSpec(
        "w_kappa of Q_0: weight of the curvature error^2, m^2", *WEIGHT_RANGE
    ),
    "w_curvature_rate": ParameterSpec(
        "w_kappa_dot of Q_0: weight of the curvature-rate error^2, m^2 s^2", *WEIGHT_RANGE
    ),
    "w_curvature_accel": ParameterSpec(
        "w_kappa_ddot = R_0: weight of the input kappa_ddot^2, m^2 s^4", *WEIGHT_RANGE
    ),
    "decay": ParameterSpec("beta of Q_tau = beta^tau Q_0, R_tau = beta^tau R_0", 0.1, 1.0),
    "u_min": ParameterSpec(
        "lower bound of the input kappa_ddot, 1/(m s^2); <= -1e300 (or -.inf) for none; < u_max",
        -math.inf,
        math.inf,
    ),
    "u_max": ParameterSpec(
        "upper bound of the input kappa_ddot, 1/(m s^2); >= 1e300 (or .inf) for none; > u_min",
        -math.inf,
        math.inf,
    ),
    "horizon_steps": ParameterSpec(
        "planning horizon N, steps; longitudinal_plan must carry N+1 points",
        1,
        200,
    ),
    "sample_time": ParameterSpec(
        "sample time Ts, s; /longitudinal_plan time_from_start must be tau Ts", 1e-3, 10.0
    ),
    "speed_breakpoints": ParameterSpec(
        "speeds b_1 < ... < b_K, m/s, of a speed schedule of w_lateral_offset, w_heading, "
        "w_curvature, w_curvature_rate (each then one value, or one per breakpoint; log-linear "
        "between breakpoints, clamped outside, at each horizon step's planned speed)",
        0.0,
        200.0,
    ),
}


@dataclass(frozen=True)
class PlannerParameters:
    """CFP, input bounds, horizon and sample time of the planner (design section 4).

    Weights and decay as in :class:`~lat_planner.weights.CostFunctionParameters`;
    ``u_min``/``u_max`` in 1/(m s^2) (infinite: no bound); ``horizon_steps`` N;
    ``sample_time`` Ts in s. The defaults are the paper's DCFP set A used as
    CFP, no bounds, N = 30, Ts = 0.1 s (the same as ``config/planner.yaml``).
    """

    w_lateral_offset: float | tuple[float, ...] = 14.9
    w_heading: float | tuple[float, ...] = 3.38e4
    w_curvature: float | tuple[float, ...] = 1.61e6
    w_curvature_rate: float | tuple[float, ...] = 2.34e5
    w_curvature_accel: float = 8.46e3
    decay: float = 1.0
    u_min: float = -math.inf
    u_max: float = math.inf
    horizon_steps: int = 30
    sample_time: float = 0.1
    speed_breakpoints: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        for name in ("u_min", "u_max"):  # +-NO_BOUND and +-inf are one value: no bound
            value = getattr(self, name)
            if isinstance(value, float) and not math.isnan(value):
                object.__setattr__(self, name, bound_value(value))
        # A ROS array (list, array.array) as a tuple; a weight of one value is that value.
        for name in (*STATE_WEIGHT_NAMES, "speed_breakpoints"):
            value = getattr(self, name)
            if isinstance(value, Sequence | array) and not isinstance(value, str):
                value = tuple(value)
                if name != "speed_breakpoints" and len(value) == 1:
                    value = value[0]
                object.__setattr__(self, name, value)
        self.validate()

    def validate(self) -> None:
        """Raise :class:`ParameterError` naming the first invalid parameter and its value."""
        self._validate_schedule()
        for f in fields(self):
            if f.name == "speed_breakpoints" or (
                f.name in STATE_WEIGHT_NAMES and isinstance(getattr(self, f.name), tuple)
            ):
                continue  # checked element by element above
            value = getattr(self, f.name)
            wanted = int if f.name == "horizon_steps" else float
            if isinstance(value, bool) or not isinstance(
                value, (int, float) if wanted is float else int
            ):
                raise ParameterError(
                    f"{f.name} must be {'an integer' if wanted is int else 'a number'}, "
                    f"got {value!r} ({type(value).__name__})"
                )
        self.cost_function_parameters()  # weights > 0 and finite, decay in (0, 1]
        for name in ("u_min", "u_max"):
            if math.isnan(getattr(self, name)):
                raise ParameterError(f"{name} must not be NaN")
        if not self.u_min < self.u_max:
            raise ParameterError(
                f"u_min must be < u_max, got u_min={self.u_min!r}, u_max={self.u_max!r}"
            )
        for name, spec in PARAMETER_SPECS.items():  # the node's ranges, inclusive
            value = getattr(self, name)
            if name in ("u_min", "u_max", "speed_breakpoints") or isinstance(value, tuple):
                continue
            if not spec.low <= value <= spec.high:
                raise ParameterError(
                    f"{name} must be in [{spec.low:g}, {spec.high:g}], got {value!r}"
                )
        if not (math.isfinite(self.sample_time) and self.sample_time > 0.0):
            raise ParameterError(f"sample_time must be finite and > 0 s, got {self.sample_time!r}")

    def _validate_schedule(self) -> None:
        """Breakpoints: numbers in range, increasing; each state weight one value or K."""
        breakpoints = self.speed_breakpoints
        if not isinstance(breakpoints, tuple) or not breakpoints:
            raise ParameterError(
                f"speed_breakpoints must be an array of 1 or more speeds, got {breakpoints!r}"
            )
        spec = PARAMETER_SPECS["speed_breakpoints"]
        for i, b in enumerate(breakpoints):
            if isinstance(b, bool) or not isinstance(b, int | float):
                raise ParameterError(f"speed_breakpoints[{i}] must be a number, got {b!r}")
            if not spec.low <= b <= spec.high:
                raise ParameterError(
                    f"speed_breakpoints[{i}] must be in [{spec.low:g}, {spec.high:g}] m/s, "
                    f"got {b!r}"
                )
            if i and not b > breakpoints[i - 1]:
                raise ParameterError(
                    f"speed_breakpoints must increase: [{i - 1}]={breakpoints[i - 1]!r}, "
                    f"[{i}]={b!r}"
                )
        low, high = WEIGHT_RANGE
        for name in STATE_WEIGHT_NAMES:
            values = getattr(self, name)
            if not isinstance(values, tuple):
                continue
            if len(values) != len(breakpoints):
                raise ParameterError(
                    f"{name} has {len(values)} values: give one, or one per speed breakpoint "
                    f"({len(breakpoints)})"
                )
            for i, w in enumerate(values):
                if isinstance(w, bool) or not isinstance(w, int | float):
                    raise ParameterError(f"{name}[{i}] must be a number, got {w!r}")
                if not low <= w <= high:
                    raise ParameterError(f"{name}[{i}] must be in [{low:g}, {high:g}], got {w!r}")

    @property
    def scheduled(self) -> bool:
        """Whether a state weight depends on the speed (has one value per breakpoint)."""
        return any(isinstance(getattr(self, n), tuple) for n in STATE_WEIGHT_NAMES)

    def cost_function_parameters(self) -> PlannerWeights:
        """The CFP part: constant weights (:class:`CostFunctionParameters`) or, when a state
        weight has one value per breakpoint, a :class:`SpeedScheduledCFP` (single values
        at every breakpoint)."""
        if not self.scheduled:
            weights = (getattr(self, n) for n in WEIGHT_NAMES)
            return CostFunctionParameters.from_weights(list(weights), decay=float(self.decay))
        k = len(self.speed_breakpoints)
        per_breakpoint = {
            n: v if isinstance(v := getattr(self, n), tuple) else (v,) * k
            for n in STATE_WEIGHT_NAMES
        }
        return SpeedScheduledCFP(
            self.speed_breakpoints,
            **per_breakpoint,
            w_curvature_accel=float(self.w_curvature_accel),
            decay=float(self.decay),
        )

    def with_changes(self, changes: Mapping[str, Any]) -> PlannerParameters:
        """A new, validated instance with ``changes`` applied; raise ParameterError otherwise."""
        unknown = sorted(set(changes) - {f.name for f in fields(self)})
        if unknown:
            raise ParameterError(f"unknown planner parameter(s): {', '.join(unknown)}")
        return replace(self, **dict(changes))

    def as_dict(self) -> dict[str, float | int | list[float]]:
        """Name -> value as a ROS parameter holds it (arrays as lists)."""
        return {
            f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
            for f in fields(self)
        }

    @classmethod
    def from_cfp(cls, cfp: PlannerWeights, **others: float | int) -> PlannerParameters:
        """From a CFP (constant or speed-scheduled) and (optionally) bounds, horizon and
        sample time."""
        if isinstance(cfp, SpeedScheduledCFP):
            weights: dict[str, Any] = {n: getattr(cfp, n) for n in STATE_WEIGHT_NAMES}
            weights["speed_breakpoints"] = cfp.speed_breakpoints
            weights["w_curvature_accel"] = cfp.w_curvature_accel
            weights["decay"] = cfp.decay
        else:
            weights = dict(zip((*WEIGHT_NAMES, "decay"), cfp.as_tuple(), strict=True))
        arguments: dict[str, Any] = {**weights, **others}
        return cls(**arguments)


# Start-up settings of the node (fixed for its life; design section 4). Ages and spans in
# s. Defaults: odometry at 50 Hz may lose a few messages (0.1 s); a 15 Hz lane estimate
# delivered 60 ms late is 0.13 s old at worst (0.5 s, the lock-step default since the
# start); a plan at 10 Hz (0.5 s); stamps of processes on one clock agree (0.05 s ahead at
# most); 1 s of odometry covers any camera latency; 10000 lane poses bound a cycle's work.
STARTUP_SPECS: dict[str, ParameterSpec] = {
    "max_lane_age": ParameterSpec(
        "oldest lane estimate used, s before the cycle's stamp (lockstep) or time (timer)",
        0.0,
        60.0,
    ),
    "max_odom_age": ParameterSpec(
        "timer mode: oldest odometry planned from, s before the cycle time", 0.0, 10.0
    ),
    "max_plan_age": ParameterSpec(
        "timer mode: oldest longitudinal_plan used, s before the cycle time (older: the "
        "constant-acceleration profile)",
        0.0,
        10.0,
    ),
    "max_future_stamp": ParameterSpec(
        "timer mode: inputs stamped more than this many s ahead of the node clock are refused",
        0.0,
        10.0,
    ),
    "odom_history": ParameterSpec(
        "timer mode: s of odometry kept to move a lane estimate in the vehicle frame into "
        "odom at its stamp; older input stamps are refused",
        0.05,
        60.0,
    ),
    "max_lane_points": ParameterSpec(
        "lane_model messages with more poses are refused (bounded work per cycle)", 2, 1_000_000
    ),
}


@dataclass(frozen=True)
class StartupParameters:
    """The node's start-up settings (read once; a set to another value is refused).

    ``qp_solver`` one of :data:`lat_planner.solvers.SOLVER_NAMES`; ``cycle_mode`` one of
    ``lockstep`` (default) or ``timer`` (:class:`lat_planner.topic_table.CycleMode`); the numbers as
    :data:`STARTUP_SPECS` says (seconds, a count)."""

    qp_solver: str = "osqp"
    publish_path: bool = True
    wait_for_accel: bool = False
    cycle_mode: str = "lockstep"
    autostart: bool = True
    max_lane_age: float = 0.5
    max_odom_age: float = 0.1
    max_plan_age: float = 0.5
    max_future_stamp: float = 0.05
    odom_history: float = 1.0
    max_lane_points: int = 10000

    def __post_init__(self) -> None:
        if self.qp_solver not in SOLVER_NAMES:
            raise ParameterError(
                f"qp_solver must be one of {', '.join(SOLVER_NAMES)}, got {self.qp_solver!r}"
            )
        if self.cycle_mode not in CYCLE_MODES:
            raise ParameterError(
                f"cycle_mode must be one of {', '.join(CYCLE_MODES)}, got {self.cycle_mode!r}"
            )
        for name, spec in STARTUP_SPECS.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ParameterError(f"{name} must be a number, got {value!r}")
            if not (math.isfinite(value) and spec.low <= value <= spec.high):
                raise ParameterError(
                    f"{name} must be in [{spec.low:g}, {spec.high:g}], got {value!r}"
                )


def yaml_value(value: float | int | Sequence[float]) -> str:
    """A parameter value as ROS parameter YAML reads it back exactly (also
    for ``-p name:=value``): integers stay integers, infinities are ``.inf``, arrays
    ``[a, b, ...]``."""
    if isinstance(value, Sequence):
        return "[" + ", ".join(yaml_value(float(v)) for v in value) + "]"
    if isinstance(value, int):
        return str(value)
    if math.isinf(value):
        return ".inf" if value > 0 else "-.inf"
    return repr(float(value))


def parameters_yaml(
    parameters: PlannerParameters,
    node_name: str = "/**",
    extra: Mapping[str, str | bool | int | float] | None = None,
) -> str:
    """A ROS 2 parameter file (``--ros-args --params-file``) holding ``parameters`` and
    ``extra`` (e.g. ``qp_solver``) for ``node_name``. PyYAML writes floats with
    ``repr`` precision and infinities as ``.inf``, which ROS's loader reads back exactly."""
    values: dict[str, object] = dict(parameters.as_dict())
    values.update(extra or {})
    text: str = yaml.safe_dump({node_name: {"ros__parameters": values}}, sort_keys=False)
    return text
