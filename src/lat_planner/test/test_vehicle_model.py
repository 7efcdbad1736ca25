import numpy as np
import pytest
from lat_planner.vehicle_model import discrete_model, step
from scipy.linalg import expm


def continuous_chain(v: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """d' = v theta - v theta_ref, theta' = v kappa, kappa' = kappa_dot, kappa_dot' = u."""
    a = np.zeros((4, 4))
    a[0, 1] = v
    a[1, 2] = v
    a[2, 3] = 1.0
    b = np.array([0.0, 0.0, 0.0, 1.0])
    d = np.array([-v, 0.0, 0.0, 0.0])
    return a, b, d


def zero_order_hold(v: float, ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact ZOH discretisation by the matrix exponential of the augmented system."""
    a, b, d = continuous_chain(v)
    augmented = np.zeros((6, 6))
    augmented[:4, :4] = a
    augmented[:4, 4] = b
    augmented[:4, 5] = d
    phi = expm(augmented * ts)
    return phi[:4, :4], phi[:4, 4], phi[:4, 5]


@pytest.mark.parametrize("v", [0.5, 5.0, 11.1, 20.0, 27.8, 45.0])
@pytest.mark.parametrize("ts", [0.1, 0.05, 0.02])
def test_matrices_equal_exact_zero_order_hold(v: float, ts: float) -> None:
    A, B, D = discrete_model(v, ts)
    A_exact, B_exact, D_exact = zero_order_hold(v, ts)
    np.testing.assert_allclose(A, A_exact, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(B, B_exact, rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(D, D_exact, rtol=1e-13, atol=1e-15)


def test_stacked_speeds_match_single_speeds() -> None:
    speeds = np.array([[10.0, 20.0, 30.0], [12.0, 14.0, 16.0]])
    model = discrete_model(speeds, 0.1)
    assert model.A.shape == (2, 3, 4, 4)
    assert model.B.shape == (2, 3, 4)
    assert model.D.shape == (2, 3, 4)
    single = discrete_model(speeds[1, 2], 0.1)
    np.testing.assert_array_equal(model.A[1, 2], single.A)
    np.testing.assert_array_equal(model.B[1, 2], single.B)


def test_step_is_linear_update() -> None:
    model = discrete_model(20.0, 0.1)
    x = np.array([0.1, 0.02, 1e-3, 1e-4])
    expected = model.A @ x + model.B * 2e-3 + model.D * 0.01
    np.testing.assert_array_equal(step(model, x, 2e-3, 0.01), expected)
    # On the reference with theta = theta_ref and no curvature nothing moves.
    still = np.array([0.0, 0.3, 0.0, 0.0])
    np.testing.assert_allclose(step(model, still, 0.0, 0.3), still, atol=1e-16)


@pytest.mark.parametrize("v", [0.0, 3.5, 13.9, 27.8])
@pytest.mark.parametrize("ts", [0.05, 0.1])
def test_the_kernels_step_model_is_the_discrete_model(v: float, ts: float) -> None:
    """step_model (what the compiled kernels use) gives the entries of discrete_model off
    the unit diagonal, and nothing else is non-zero there."""
    from lat_planner.vehicle_model import step_model

    a01, a02, a03, a12, a13, a23, b0, b1, b2, b3, d0 = step_model(v, ts)
    model = discrete_model(v, ts)
    A = np.eye(4)
    A[0, 1:] = a01, a02, a03
    A[1, 2:] = a12, a13
    A[2, 3] = a23
    np.testing.assert_allclose(model.A, A, rtol=1e-15, atol=0)
    np.testing.assert_allclose(model.B, [b0, b1, b2, b3], rtol=1e-15, atol=0)
    np.testing.assert_allclose(model.D, [d0, 0.0, 0.0, 0.0], rtol=1e-15, atol=0)
