"""Cost function parameters of the planner (CFP, paper eq. 5-6) and of the
desired behaviour (DCFP, paper eq. 12-13)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import astuple, dataclass, fields

import numpy as np
from numpy.typing import NDArray

from lat_planner.errors import ParameterError

WEIGHT_NAMES = (
    "w_lateral_offset",
    "w_heading",
    "w_curvature",
    "w_curvature_rate",
    "w_curvature_accel",
)


@dataclass(frozen=True)
class CostFunctionParameters:
    """CFP of the planner: the weights of tau = 0 and their decay beta (eq. 6).

    ``Q_tau = beta^tau diag(w_lateral_offset, w_heading, w_curvature,
    w_curvature_rate)`` weighs ``[d, theta, kappa, kappa_dot]`` and
    ``R_tau = beta^tau w_curvature_accel`` weighs ``kappa_ddot`` (eq. 5-6).
    """

    w_lateral_offset: float
    w_heading: float
    w_curvature: float
    w_curvature_rate: float
    w_curvature_accel: float
    decay: float = 1.0

    def __post_init__(self) -> None:
        self.validate()

    @classmethod
    def from_weights(cls, weights: Iterable[float], decay: float = 1.0) -> CostFunctionParameters:
        """The CFP of five weights in :data:`WEIGHT_NAMES` order and a decay (eq. 5-6)."""
        w_d, w_theta, w_kappa, w_kappa_dot, w_kappa_ddot = (float(w) for w in weights)
        return cls(w_d, w_theta, w_kappa, w_kappa_dot, w_kappa_ddot, float(decay))

    def validate(self) -> None:
        """Raise :class:`ParameterError` naming the first invalid field."""
        for name in WEIGHT_NAMES:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ParameterError(f"{name} must be a number, got {value!r}")
            if not math.isfinite(value) or value <= 0.0:
                raise ParameterError(f"{name} must be finite and > 0, got {value!r}")
        decay = self.decay
        if not isinstance(decay, (int, float)) or isinstance(decay, bool):
            raise ParameterError(f"decay must be a number, got {decay!r}")
        if not (math.isfinite(decay) and 0.0 < decay <= 1.0):
            raise ParameterError(f"decay must be in (0, 1], got {decay!r}")

    @classmethod
    def from_sequence(cls, values: Sequence[float]) -> CostFunctionParameters:
        """From ``(w_d, w_theta, w_kappa, w_kappa_dot, w_kappa_ddot, beta)``."""
        if len(values) != 6:
            raise ParameterError(
                "a CFP has 6 values W_D,W_THETA,W_KAPPA,W_KAPPA_DOT,W_KAPPA_DDOT,BETA, "
                f"got {len(values)}"
            )
        return cls(*(float(v) for v in values))

    def as_tuple(self) -> tuple[float, ...]:
        return astuple(self)

    def weight_tuple(self) -> tuple[float, float, float, float, float]:
        """The five weights of eq. 5-6 in :data:`WEIGHT_NAMES` order (``as_tuple()[:5]``,
        typed with its length)."""
        return (
            self.w_lateral_offset,
            self.w_heading,
            self.w_curvature,
            self.w_curvature_rate,
            self.w_curvature_accel,
        )

    def state_weights(self) -> NDArray[np.float64]:
        """diag(Q_0): weights of ``[d, theta, kappa, kappa_dot]``."""
        return np.array(
            [self.w_lateral_offset, self.w_heading, self.w_curvature, self.w_curvature_rate]
        )

    def horizon_weights(
        self, horizon_steps: int, speeds_mps: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """diag(Q_tau) for tau = 0..N, shape (N+1, 4), and R_tau for tau = 0..N-1 (eq. 6).

        ``speeds_mps`` (the horizon's planned speeds) is for a speed schedule
        (:class:`SpeedScheduledCFP`); constant weights do not depend on it."""
        decay_powers = self.decay ** np.arange(horizon_steps + 1, dtype=np.float64)
        state = decay_powers[:, None] * self.state_weights()[None, :]
        inputs = decay_powers[:horizon_steps] * self.w_curvature_accel
        return state, inputs

    def scaled(self, factor: float) -> CostFunctionParameters:
        """All five weights times ``factor`` (the argmin of eq. 3 does not change)."""
        w = np.array(self.as_tuple()[:5]) * factor
        return CostFunctionParameters.from_weights(w, decay=self.decay)


STATE_WEIGHT_NAMES = WEIGHT_NAMES[:4]
#: The columns of a CFP row (``CostFunctionParameters.as_tuple()``), as the compiled
#: kernels, the fast evaluator and the search's ``cfp_rows`` lay a population out:
#: the five weights of eq. 5 and the decay beta of eq. 6, named once here.
CFP_COLUMNS = (*WEIGHT_NAMES, "decay")
CFP_WIDTH = len(CFP_COLUMNS)
(W_D, W_THETA, W_KAPPA, W_KAPPA_DOT, W_KAPPA_DDOT, DECAY) = range(CFP_WIDTH)


@dataclass(frozen=True)
class SpeedScheduledCFP:
    """A CFP whose state weights depend on the planned speed (beyond the paper).

    ``speed_breakpoints`` b_1 < ... < b_K (m/s); each state weight has one value per
    breakpoint. At a speed v, log w(v) is linear in v between breakpoints and clamped
    outside: ``w(v) = exp(interp(v, b, log w_i))`` (numpy's ``interp``). ``Q_tau`` uses the
    planned speed of step tau (tau = 0..N-1; the terminal tau = N that of step N-1) and
    decays as eq. 6: ``Q_tau = beta^tau diag(w(v_tau))``; ``R_tau = beta^tau w_curvature_accel``.
    A weight of breakpoint i enters only speeds in (b_{i-1}, b_{i+1}).
    """

    speed_breakpoints: tuple[float, ...]
    w_lateral_offset: tuple[float, ...]
    w_heading: tuple[float, ...]
    w_curvature: tuple[float, ...]
    w_curvature_rate: tuple[float, ...]
    w_curvature_accel: float
    decay: float = 1.0

    def __post_init__(self) -> None:
        for name in ("speed_breakpoints", *STATE_WEIGHT_NAMES):
            object.__setattr__(self, name, tuple(float(x) for x in getattr(self, name)))
        self.validate()

    def validate(self) -> None:
        """Raise :class:`ParameterError` naming the first invalid field and value."""
        breakpoints = self.speed_breakpoints
        k = len(breakpoints)
        if k < 2:
            raise ParameterError(f"speed_breakpoints needs at least 2 speeds, got {k}")
        for i, b in enumerate(breakpoints):
            if not (math.isfinite(b) and b >= 0.0):
                raise ParameterError(f"speed_breakpoints[{i}] must be finite and >= 0, got {b!r}")
            if i and not b > breakpoints[i - 1]:
                raise ParameterError(
                    f"speed_breakpoints must increase: [{i - 1}]={breakpoints[i - 1]!r}, "
                    f"[{i}]={b!r}"
                )
        for name in STATE_WEIGHT_NAMES:
            values = getattr(self, name)
            if len(values) != k:
                raise ParameterError(
                    f"{name} needs one value per speed breakpoint ({k}), got {len(values)}"
                )
            for i, w in enumerate(values):
                if not (math.isfinite(w) and w > 0.0):
                    raise ParameterError(f"{name}[{i}] must be finite and > 0, got {w!r}")
        # The rest as a constant CFP checks it (w_curvature_accel > 0, decay in (0, 1]).
        CostFunctionParameters(1.0, 1.0, 1.0, 1.0, self.w_curvature_accel, self.decay)

    @property
    def breakpoint_count(self) -> int:
        return len(self.speed_breakpoints)

    def state_weights_at(self, speeds_mps: NDArray[np.float64]) -> NDArray[np.float64]:
        """diag(Q_0) at each speed, shape (len(speeds), 4), without the decay."""
        speeds = np.asarray(speeds_mps, dtype=np.float64)
        xp = np.asarray(self.speed_breakpoints)
        return np.column_stack(
            [np.exp(np.interp(speeds, xp, np.log(getattr(self, n)))) for n in STATE_WEIGHT_NAMES]
        )

    def horizon_weights(
        self, horizon_steps: int, speeds_mps: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """diag(Q_tau) for tau = 0..N, (N+1, 4), and R_tau for tau = 0..N-1, at the
        horizon's planned speeds ``speeds_mps`` (N,)."""
        if speeds_mps is None:
            raise ParameterError("speed-scheduled weights need the horizon's planned speeds")
        speeds = np.asarray(speeds_mps, dtype=np.float64)
        if speeds.shape != (horizon_steps,):
            raise ParameterError(f"need {horizon_steps} planned speeds, got {speeds.shape}")
        decay_powers = self.decay ** np.arange(horizon_steps + 1, dtype=np.float64)
        at_step = np.concatenate([speeds, speeds[-1:]])  # tau = N: the speed of step N-1
        state = decay_powers[:, None] * self.state_weights_at(at_step)
        inputs = decay_powers[:horizon_steps] * self.w_curvature_accel
        return state, inputs

    def as_tuple(self) -> tuple[float, ...]:
        """``b_1..b_K, w_d_1..K, w_theta_1..K, w_kappa_1..K, w_kappa_dot_1..K, w_kappa_ddot,
        beta`` (4 K + K + 2 values)."""
        values: list[float] = list(self.speed_breakpoints)
        for name in STATE_WEIGHT_NAMES:
            values += getattr(self, name)
        return (*values, self.w_curvature_accel, self.decay)

    @classmethod
    def constant(
        cls, cfp: CostFunctionParameters, breakpoints: Sequence[float]
    ) -> SpeedScheduledCFP:
        """The schedule with ``cfp``'s weights at every breakpoint (plans as ``cfp``'s)."""
        k = len(breakpoints)
        weights = {n: (getattr(cfp, n),) * k for n in STATE_WEIGHT_NAMES}
        return cls(tuple(breakpoints), **weights, w_curvature_accel=cfp.w_curvature_accel,
                   decay=cfp.decay)  # fmt: skip

    def scaled(self, factor: float) -> SpeedScheduledCFP:
        """All weights times ``factor`` (the argmin of eq. 3 does not change)."""
        weights = {n: tuple(w * factor for w in getattr(self, n)) for n in STATE_WEIGHT_NAMES}
        return SpeedScheduledCFP(
            self.speed_breakpoints,
            **weights,
            w_curvature_accel=self.w_curvature_accel * factor,
            decay=self.decay,
        )

    def at_speed(self, speed_mps: float) -> CostFunctionParameters:
        """The constant CFP of one speed."""
        w = self.state_weights_at(np.array([speed_mps]))[0]
        return CostFunctionParameters.from_weights([*w, self.w_curvature_accel], decay=self.decay)


PlannerWeights = CostFunctionParameters | SpeedScheduledCFP


@dataclass(frozen=True)
class DesiredCostFunctionParameters:
    """DCFP: diag(Q) and R of the closed-loop cost J (paper eq. 12-13)."""

    w_lateral_offset: float
    w_heading: float
    w_curvature: float
    w_curvature_rate: float
    w_curvature_accel: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ParameterError(f"DCFP {f.name} must be a number, got {value!r}")
            # Paper eq. 13: w in R_{>0}^5 (the DCFP's planner is the untuned baseline,
            # and a planner weight must be > 0).
            if not math.isfinite(value) or value <= 0.0:
                raise ParameterError(f"DCFP {f.name} must be finite and > 0, got {value!r}")

    @classmethod
    def from_sequence(cls, values: Sequence[float]) -> DesiredCostFunctionParameters:
        """From ``(w_d, w_theta, w_kappa, w_kappa_dot, w_kappa_ddot)``."""
        if len(values) != 5:
            raise ParameterError(
                "a DCFP has 5 values W_D,W_THETA,W_KAPPA,W_KAPPA_DOT,W_KAPPA_DDOT, "
                f"got {len(values)}"
            )
        return cls(*(float(v) for v in values))

    def as_tuple(self) -> tuple[float, ...]:
        return astuple(self)

    def state_weights(self) -> NDArray[np.float64]:
        """diag(Q) of J: weights of ``[d, theta, kappa, kappa_dot]``."""
        return np.array(self.as_tuple()[:4])

    def as_planner_parameters(self, decay: float = 1.0) -> CostFunctionParameters:
        """The planner that uses the DCFP itself as its CFP (the untuned baseline)."""
        return CostFunctionParameters.from_weights(self.as_tuple(), decay=decay)
