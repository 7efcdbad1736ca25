"""Argument value types shared by the executables: one clear stderr line on bad input.

The parser and ``fail``/``warn`` are :mod:`lat_planner.command_line`'s (re-exported here).
"""

from __future__ import annotations

import argparse
import math

from lat_planner.command_line import OneLineArgumentParser as OneLineArgumentParser
from lat_planner.command_line import fail as fail
from lat_planner.command_line import warn as warn
from lat_planner.errors import ParameterError
from lat_planner.weights import CostFunctionParameters, DesiredCostFunctionParameters


def finite_float(text: str) -> float:
    """An argparse type: a finite number (``nan`` and ``inf`` are refused by name)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0 (a time-out, a rate)."""
    value = finite_float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def _integer_at_least(text: str, low: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {value}")
    return value


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (a count)."""
    return _integer_at_least(text, 1)


def seed_argument(text: str) -> int:
    """An argparse type: a seed of numpy's generators, an integer >= 0."""
    return _integer_at_least(text, 0)


def _floats(text: str, option: str, count: int, names: str) -> list[float]:
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != count:
        raise argparse.ArgumentTypeError(
            f"{option} needs {count} comma-separated numbers {names}, got {len(parts)}: {text!r}"
        )
    try:
        return [float(p) for p in parts]
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{option}: not a number in {text!r} ({err})") from err


def cfp_argument(text: str) -> CostFunctionParameters:
    """``W_D,W_THETA,W_KAPPA,W_KAPPA_DOT,W_KAPPA_DDOT,BETA`` to a validated CFP."""
    values = _floats(text, "--cfp", 6, "W_D,W_THETA,W_KAPPA,W_KAPPA_DOT,W_KAPPA_DDOT,BETA")
    try:
        return CostFunctionParameters.from_sequence(values)
    except ParameterError as err:
        raise argparse.ArgumentTypeError(f"--cfp: {err}") from err


def dcfp_argument(text: str) -> DesiredCostFunctionParameters:
    """``W_D,W_THETA,W_KAPPA,W_KAPPA_DOT,W_KAPPA_DDOT`` to a validated DCFP."""
    values = _floats(text, "--dcfp", 5, "W_D,W_THETA,W_KAPPA,W_KAPPA_DOT,W_KAPPA_DDOT")
    try:
        return DesiredCostFunctionParameters.from_sequence(values)
    except ParameterError as err:
        raise argparse.ArgumentTypeError(f"--dcfp: {err}") from err
