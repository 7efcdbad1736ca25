"""Errors of the simulation package: one base class, one subclass per case."""

from __future__ import annotations


class SimError(Exception):
    """Base class of every error the simulation package raises."""


class SectionFormatError(SimError, ValueError):
    """A prepared-section file is missing, unreadable or inconsistent."""


class EvaluationError(SimError):
    """The closed loop of a section could not be evaluated."""


class BagError(SimError, ValueError):
    """A raw rosbag2 bag is missing, unreadable or breaks the raw-bag contract."""
