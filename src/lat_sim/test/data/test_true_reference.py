import numpy as np
from lat_sim.data.synthetic import Road
from lat_sim.data.true_reference import CurvatureFilterModel, smooth_path_states


def test_kf_rts_recovers_curvature_rate_on_clothoids() -> None:
    """Known truth along straights, clothoids and arcs; noisy heading and curvature.

    Measured here (q = 1e-7): RMS errors 4.2e-4 rad in theta, 2.5e-5 1/m in
    kappa, 8.0e-5 1/(m s) in kappa_dot against a true kappa_dot of up to
    9.6e-4 that jumps at every clothoid end.
    """
    road = Road.from_segments(
        [
            (200.0, 0.0, 0.0),
            (100.0, 0.0, 0.004),
            (300.0, 0.004, 0.004),
            (150.0, 0.004, -0.002),
            (300.0, -0.002, -0.002),
            (100.0, -0.002, 0.0),
            (400.0, 0.0, 0.0),
        ],
        heading0=3.0,  # wraps past +pi on the first curve
    )
    ts, v = 0.1, 22.0 + 2.0 * np.sin(np.arange(700) * 0.01)
    s = np.concatenate(([0.0], np.cumsum(v[:-1] * ts)))
    theta, kappa = road.heading(s), road.curvature(s)
    kappa_dot = road.curvature_slope(s) * v
    rng = np.random.default_rng(8)
    model = CurvatureFilterModel()
    heading_meas = np.angle(np.exp(1j * (theta + rng.normal(0, model.heading_std_rad, s.size))))
    kappa_meas = kappa + rng.normal(0, model.curvature_std_1pm, s.size)
    states = smooth_path_states(v, heading_meas, kappa_meas, ts, model)
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    assert rms(states.heading_rad - theta) < 1e-3
    assert rms(states.curvature_1pm - kappa) < 4e-5
    assert rms(states.curvature_rate_1pms - kappa_dot) < 1.2e-4
    assert np.abs(kappa_dot).max() > 9e-4  # the truth is not trivially zero
