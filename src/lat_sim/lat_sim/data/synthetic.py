"""Seeded synthetic prepared sections for tests and demos.

Roads are sequences of straights, arcs and clothoids (curvature piecewise
linear in arc length); the vehicle drives the true centre at a smoothly
varying speed. A lane estimate, when noisy, is the true lane displaced by a
cubic ``e(sigma) = a + b sigma + c sigma^2/2 + j sigma^3/6`` in the look-ahead
distance sigma whose coefficients are AR(1) processes in time, so its
errors grow with look-ahead and are correlated from step to step. Small-angle
geometry: the estimate's heading, curvature and curvature slope are the true
ones plus e', e'', e''' and ``Delta_d = -a``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import cumulative_simpson

from lat_sim.closed_loop.section import PreparedSection

GRAVITY_MPS2 = 9.81


@dataclass(frozen=True)
class Road:
    """Curvature piecewise linear in arc length s (m), constant beyond the last knot."""

    knots_s: NDArray[np.float64]
    knots_kappa: NDArray[np.float64]
    heading0: float = 0.0

    def __post_init__(self) -> None:
        if self.knots_s[0] != 0.0 or np.any(np.diff(self.knots_s) <= 0.0):
            raise ValueError("road knots must start at s = 0 and increase")

    @classmethod
    def from_segments(
        cls, segments: list[tuple[float, float, float]], heading0: float = 0.0
    ) -> Road:
        """From ``(length_m, kappa_start, kappa_end)`` per segment: equal ends make a
        straight (0) or an arc, different ends a clothoid."""
        s, kappa = [0.0], [segments[0][1]]
        for length, start, end in segments:
            if start != kappa[-1]:
                raise ValueError("road curvature must be continuous between segments")
            s.append(s[-1] + length)
            kappa.append(end)
        return cls(np.array(s), np.array(kappa), heading0)

    def _segment(self, s: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
        index = np.clip(
            np.searchsorted(self.knots_s, s, side="right") - 1, 0, len(self.knots_s) - 1
        )
        slopes = np.append(np.diff(self.knots_kappa) / np.diff(self.knots_s), 0.0)
        return index, slopes

    def curvature(self, s: ArrayLike) -> NDArray[np.float64]:
        s = np.asarray(s, dtype=np.float64)
        return np.interp(s, self.knots_s, self.knots_kappa)

    def curvature_slope(self, s: ArrayLike) -> NDArray[np.float64]:
        """d kappa / d s, 1/m^2."""
        index, slopes = self._segment(np.asarray(s, dtype=np.float64))
        return slopes[index]

    def heading(self, s: ArrayLike) -> NDArray[np.float64]:
        s = np.asarray(s, dtype=np.float64)
        index, slopes = self._segment(s)
        lengths = np.diff(self.knots_s)
        at_knots = self.heading0 + np.concatenate(
            ([0.0], np.cumsum(self.knots_kappa[:-1] * lengths + slopes[:-1] * lengths**2 / 2))
        )
        ds = s - self.knots_s[index]
        return at_knots[index] + self.knots_kappa[index] * ds + slopes[index] * ds**2 / 2


def road_positions(
    road: Road, length_m: float, spacing_m: float = 0.25
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Arc length, positions (., 2) and heading of the road centre from s = 0, origin at 0."""
    s = np.arange(0.0, length_m + spacing_m, spacing_m)
    heading = road.heading(s)
    # The heading is quadratic within a segment: Simpson integrates cos/sin of it
    # to far below a millimetre per kilometre at this spacing.
    x = cumulative_simpson(np.cos(heading), x=s, initial=0.0)
    y = cumulative_simpson(np.sin(heading), x=s, initial=0.0)
    return s, np.column_stack([x, y]), heading


@dataclass(frozen=True)
class SpeedProfile:
    """v(t) = mean + amplitude sin(2 pi t / period), m/s."""

    mean_mps: float
    amplitude_mps: float = 0.0
    period_s: float = 30.0

    def __call__(self, t: ArrayLike) -> NDArray[np.float64]:
        t = np.asarray(t, dtype=np.float64)
        return self.mean_mps + self.amplitude_mps * np.sin(2.0 * np.pi * t / self.period_s)


@dataclass(frozen=True)
class LaneEstimateNoise:
    """Standard deviations of the lane-estimate error cubic and its correlation time.

    offset_m (a), heading_rad (b), curvature_1pm (c), curvature_slope_1pm2 (j).
    Defaults are in the range of camera lane models on highways.
    """

    offset_m: float = 0.08
    heading_rad: float = 2e-3
    curvature_1pm: float = 1e-4
    curvature_slope_1pm2: float = 2e-6
    correlation_time_s: float = 1.0


def _ar1(
    rng: np.random.Generator, steps: int, std: NDArray[np.float64], rho: float
) -> NDArray[np.float64]:
    """Stationary AR(1) series, shape (steps, len(std))."""
    out = np.empty((steps, std.size))
    out[0] = rng.normal(0.0, std)
    innovation = std * np.sqrt(1.0 - rho**2)
    for k in range(1, steps):
        out[k] = rho * out[k - 1] + rng.normal(0.0, innovation)
    return out


def synthetic_section(
    name: str,
    road: Road,
    speed: SpeedProfile,
    steps: int,
    *,
    horizon_steps: int = 30,
    sample_time_s: float = 0.1,
    noise: LaneEstimateNoise | None = None,
    seed: int = 0,
    u_min: float = -np.inf,
    u_max: float = np.inf,
    initial_error: ArrayLike = (0.0, 0.0, 0.0, 0.0),
    start_time_s: float = 0.0,
) -> PreparedSection:
    """A prepared section of ``steps`` rows along ``road`` (estimate exact if no noise)."""
    ts, n = float(sample_time_s), int(horizon_steps)
    t = start_time_s + ts * np.arange(steps, dtype=np.float64)
    v_sim = speed(t)
    s = np.concatenate(([0.0], np.cumsum(v_sim[:-1] * ts)))
    # Planned speeds are the recorded future speeds; planned positions follow them.
    v_plan = speed(t[:, None] + ts * np.arange(n)[None, :])
    sigma = np.concatenate((np.zeros((steps, 1)), np.cumsum(v_plan * ts, axis=1)), axis=1)
    s_plan = s[:, None] + sigma
    v_at_plan = speed(t[:, None] + ts * np.arange(n + 1)[None, :])
    ref_true = np.column_stack(
        (road.heading(s), road.curvature(s), road.curvature_slope(s) * v_sim)
    )
    ref_plan = np.stack(
        (road.heading(s_plan), road.curvature(s_plan), road.curvature_slope(s_plan) * v_at_plan),
        axis=-1,
    )
    delta_d = np.zeros(steps)
    if noise is not None:
        rng = np.random.default_rng(seed)
        std = np.array(
            [noise.offset_m, noise.heading_rad, noise.curvature_1pm, noise.curvature_slope_1pm2]
        )
        a, b, c, j = _ar1(rng, steps, std, float(np.exp(-ts / noise.correlation_time_s))).T
        sig = sigma
        ref_plan[..., 0] += b[:, None] + c[:, None] * sig + j[:, None] * sig**2 / 2
        ref_plan[..., 1] += c[:, None] + j[:, None] * sig
        ref_plan[..., 2] += j[:, None] * v_at_plan
        delta_d = -a
    x0 = np.array([0.0, ref_true[0, 0], ref_true[0, 1], ref_true[0, 2]]) + np.asarray(
        initial_error, dtype=np.float64
    )
    return PreparedSection(
        name=name,
        t=t,
        v_plan=v_plan,
        ref_plan=ref_plan,
        delta_d=delta_d,
        v_sim=v_sim,
        ref_true=ref_true,
        x0=x0,
        ts=ts,
        u_min=float(u_min),
        u_max=float(u_max),
    )


def minimum_radius_m(
    speed_mps: float, superelevation: float = 0.06, side_friction: float = 0.12
) -> float:
    """Road-design minimum radius R = v^2 / (g (e + f)) for a design speed."""
    return speed_mps**2 / (GRAVITY_MPS2 * (superelevation + side_friction))


def random_road(rng: np.random.Generator, length_m: float, design_speed_mps: float) -> Road:
    """Straights, clothoids and arcs with radii no tighter than road design allows."""
    r_min = minimum_radius_m(design_speed_mps)
    segments: list[tuple[float, float, float]] = []
    kappa, total = 0.0, 0.0
    while total < length_m:
        kind = rng.choice(["straight", "curve"]) if kappa == 0.0 else "exit"
        if kind == "straight":
            length = float(rng.uniform(50.0, 300.0))
            segments.append((length, 0.0, 0.0))
        elif kind == "curve":
            target = float(rng.choice([-1.0, 1.0]) / rng.uniform(r_min, 6.0 * r_min))
            transition = float(rng.uniform(60.0, 150.0))
            segments.append((transition, 0.0, target))
            arc = float(rng.uniform(50.0, 300.0))
            segments.append((arc, target, target))
            kappa = target
            length = transition + arc
        else:
            length = float(rng.uniform(60.0, 150.0))
            segments.append((length, kappa, 0.0))
            kappa = 0.0
        total += length
    return Road.from_segments(segments, heading0=float(rng.uniform(-np.pi, np.pi)))


def random_sections(
    seed: int,
    count: int,
    *,
    duration_s: tuple[float, float] = (6.0, 60.0),
    speed_kmh: tuple[float, float] = (40.0, 100.0),
    noise: LaneEstimateNoise | None = LaneEstimateNoise(),
    sample_time_s: float = 0.1,
    horizon_steps: int = 30,
    u_bound: float = np.inf,
) -> list[PreparedSection]:
    """``count`` seeded sections on random roads, with noisy lane estimates by default."""
    rng = np.random.default_rng(seed)
    sections = []
    for i in range(count):
        duration = float(rng.uniform(*duration_s))
        steps = round(duration / sample_time_s) + 1
        mean = float(rng.uniform(*speed_kmh)) / 3.6
        amplitude = min(float(rng.uniform(0.0, 0.1)) * mean, mean - speed_kmh[0] / 3.6 + 0.5)
        speed = SpeedProfile(mean, max(amplitude, 0.0), float(rng.uniform(20.0, 60.0)))
        length = (duration + horizon_steps * sample_time_s + 1.0) * (mean + amplitude) + 10.0
        road = random_road(rng, length, mean + amplitude)
        initial = rng.normal(0.0, [0.05, 1e-3, 5e-5, 5e-5])
        sections.append(
            synthetic_section(
                f"synthetic_{seed}_{i:03d}",
                road,
                speed,
                steps,
                horizon_steps=horizon_steps,
                sample_time_s=sample_time_s,
                noise=noise,
                seed=int(rng.integers(2**31)),
                u_min=-u_bound,
                u_max=u_bound,
                initial_error=initial,
            )
        )
    return sections
