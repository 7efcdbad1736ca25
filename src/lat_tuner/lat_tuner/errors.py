"""Errors of the tuner package."""

from __future__ import annotations


class TunerError(Exception):
    """Base class of every error the tuner package raises."""


class CheckpointError(TunerError):
    """A checkpoint is missing, unreadable or belongs to another tuning."""
