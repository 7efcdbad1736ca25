"""Why a candidate of a planner spec could not be evaluated (design section 11); no ROS.
Raised by the lock-step replay (:mod:`lat_sim.ros.lockstep_replay`), counted by the
tuner (:mod:`lat_tuner.planner_tuning`)."""

from __future__ import annotations

from lat_sim.errors import SimError


class CandidateFailedError(SimError):
    """A candidate could not be evaluated: no output, a command that is not finite, a
    parameter set the node refused (the message is the one line)."""


class NodeCrashedError(CandidateFailedError):
    """The planner node's process ended during a replay."""


class CandidateRefusedError(CandidateFailedError):
    """The node's parameter callback refused the candidate's values (its reason)."""


class ReplayCancelledError(SimError):
    """The replay was cancelled (Ctrl-C, or the session's ``cancel`` set by another
    thread); not a failure of the candidate."""
