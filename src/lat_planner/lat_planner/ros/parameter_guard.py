"""The planner node's parameters as ROS parameters (design section 4): declared with
their descriptors, checked at start, and swapped whole on a successful set.

* At start: every field of :class:`PlannerParameters` and :class:`StartupParameters` is
  declared (:mod:`lat_planner.ros.parameter_descriptors`); a params file without a
  section for this node, or an unknown parameter given by ``-p`` or a file, is refused
  in one line naming it (and the file it is in).
* Live: the on-set callback builds ``active.with_changes(...)``, validates it and either
  takes it in one assignment (the next cycle sees all of a set or nothing) or rejects
  the request with the reason. Start-up settings are declared writable (so that loading
  a dump of the node's parameters succeeds) but a set to another value is rejected.
* No bound is reported as +-the largest double, never inf (which ``ros2 param load``
  cannot read back): normalised at start and before every set.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from lat_planner.errors import ParameterError
from lat_planner.params_files import check_params_files, files_defining
from lat_planner.planner_parameters import PlannerParameters, StartupParameters, ros_bound_value
from lat_planner.ros.parameter_descriptors import planner_descriptor, startup_descriptor
from lat_planner.weights import STATE_WEIGHT_NAMES, PlannerWeights

PLANNER_PARAMETERS = tuple(f.name for f in fields(PlannerParameters))
STARTUP_PARAMETERS = tuple(f.name for f in fields(StartupParameters))
BOUNDS = ("u_min", "u_max")
# Declared by rclpy itself for every node: not unknown when given.
RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})


def weight_type_error(parameter: Parameter) -> str:
    """Why a state weight's new value has the wrong type ("" if it has a right one): a
    double, or a double array (typed dynamically, so the node checks it itself)."""
    if parameter.name not in STATE_WEIGHT_NAMES or parameter.type_ in (
        Parameter.Type.DOUBLE,
        Parameter.Type.DOUBLE_ARRAY,
    ):
        return ""
    return (
        f"Wrong parameter type for {parameter.name}: a double or a double array (one per "
        f"speed_breakpoints value), got {parameter.type_.name.lower()}"
    )


def finite_bounds(parameters: list[Parameter]) -> list[Parameter]:
    """The bounds among ``parameters`` as the node reports them (module docstring)."""
    out = []
    for p in parameters:
        if p.name in BOUNDS and p.type_ == Parameter.Type.DOUBLE:
            p = Parameter(p.name, value=ros_bound_value(p.value))
        out.append(p)
    return out


class ParameterGuard:
    """Declares the node's parameters and holds the ones the next cycle uses."""

    def __init__(self, node: Node, params_files: Sequence[Path]) -> None:
        """Declare on ``node``; :class:`ParameterError` naming a bad or unknown one."""
        defaults = PlannerParameters().as_dict()
        for name in BOUNDS:
            bound = defaults[name]
            if isinstance(bound, (int, float)):  # the bounds are numbers, never arrays
                defaults[name] = ros_bound_value(float(bound))
        for name in PLANNER_PARAMETERS:
            node.declare_parameter(name, defaults[name], planner_descriptor(name))
        for f in fields(StartupParameters):
            node.declare_parameter(f.name, f.default, startup_descriptor(f.name))
        check_params_files(params_files, node.get_fully_qualified_name())
        _refuse_unknown(node, params_files)
        for name in STATE_WEIGHT_NAMES:
            reason = weight_type_error(node.get_parameter(name))
            if reason:
                raise ParameterError(reason)
        values = {name: node.get_parameter(name).value for name in PLANNER_PARAMETERS}
        parameters = PlannerParameters(**values)  # ParameterError on a bad params file
        self.active: tuple[PlannerParameters, PlannerWeights] = (
            parameters,
            parameters.cost_function_parameters(),
        )
        self.startup_values = {n: node.get_parameter(n).value for n in STARTUP_PARAMETERS}
        self.startup = StartupParameters(**self.startup_values)  # ParameterError naming one
        node.set_parameters(finite_bounds([node.get_parameter(n) for n in BOUNDS]))
        node.add_pre_set_parameters_callback(finite_bounds)
        node.add_on_set_parameters_callback(self.on_set)

    def on_set(self, changed: list[Parameter]) -> SetParametersResult:
        """The on-set callback: all of ``changed`` taken, or none with the reason."""
        for p in changed:
            fixed = self.startup_values.get(p.name, p.value)
            if p.name in self.startup_values and p.value != fixed:
                return SetParametersResult(
                    successful=False,
                    reason=f"{p.name} is fixed at start-up ({fixed!r}): restart "
                    f"the node with -p {p.name}:=...",
                )
        for p in changed:
            reason = weight_type_error(p)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        changes = {p.name: p.value for p in changed if p.name in PLANNER_PARAMETERS}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            candidate = self.active[0].with_changes(changes)
            cfp = candidate.cost_function_parameters()
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.active = (candidate, cfp)  # one assignment: the next cycle sees all or nothing
        return SetParametersResult(successful=True)


def _refuse_unknown(node: Any, params_files: Sequence[Path]) -> None:
    # rclpy keeps the overrides of undeclared names in _parameter_overrides (no public API)
    unknown = sorted(set(node._parameter_overrides) - set(node._parameters) - RCLPY_PARAMETERS)
    if not unknown:
        return
    defined = files_defining(params_files, unknown)
    where = ", ".join(
        f"{name} (in {defined[name]})" if name in defined else f"{name} (from -p)"
        for name in unknown
    )
    raise ParameterError(
        f"unknown parameter(s) {where}; `planner --ros-args --help` and "
        "config/planner.yaml list the known ones"
    )
