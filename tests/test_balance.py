"""Tests for workbench.lti.balance (the one square-root balancing)."""

import numpy as np
import pytest

from workbench.lti.balance import shifted_balancing, sqrt_balancing
from workbench.lti.realize import gramian_factor


def _system(n=5, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) - 3.0 * np.eye(n)
    return A, rng.standard_normal((n, 2)), rng.standard_normal((3, n))


def test_sqrt_balancing_equalizes_the_gramians():
    A, B, C = _system()
    Lc, Lo = gramian_factor(A, B), gramian_factor(A.T, C.T)
    T, Ti, hsv = sqrt_balancing(Lc, Lo)
    np.testing.assert_allclose(Ti @ T, np.eye(5), atol=1e-10)
    Wc, Wo = Ti @ (Lc @ Lc.T) @ Ti.T, T.T @ (Lo @ Lo.T) @ T
    np.testing.assert_allclose(Wc, np.diag(hsv), atol=1e-10 * hsv[0])
    np.testing.assert_allclose(Wo, np.diag(hsv), atol=1e-10 * hsv[0])


def test_sqrt_balancing_truncates_the_non_minimal_part():
    A, B, C = _system()
    B = np.vstack([B[:3], np.zeros((2, 2))])          # states 4, 5 not reachable from u
    A[3:, :3] = 0.0
    T, Ti, hsv = sqrt_balancing(gramian_factor(A, B), gramian_factor(A.T, C.T), rank_rtol=1e-13)
    assert T.shape == (5, 3) and Ti.shape == (3, 5) and hsv.size == 5
    np.testing.assert_allclose(Ti @ T, np.eye(3), atol=1e-10)


def test_sqrt_balancing_refuses_an_ill_conditioned_transform():
    Lc = np.diag([1.0, 1e-15])
    with pytest.raises(np.linalg.LinAlgError, match="ill-conditioned"):
        sqrt_balancing(Lc, np.eye(2), max_cond=1e14)
    T, Ti, _ = sqrt_balancing(Lc, np.eye(2), s_floor=1e-3)   # floored: invertible
    assert np.all(np.isfinite(Ti))


@pytest.mark.parametrize("method", ["sqrt", "product"])
def test_shifted_balancing_keeps_the_transfer_function_of_an_unstable_system(method):
    A, B, C = _system()
    A = A + 4.0 * np.eye(5)                           # unstable: only the shifted Gramians exist
    T, Ti = shifted_balancing(A, B, C, "auto" if method == "sqrt" else 10.0, method=method)
    np.testing.assert_allclose(Ti @ T, np.eye(5), atol=1e-8)
    s = 0.7j
    G = C @ np.linalg.solve(s * np.eye(5) - A, B)
    Gb = (C @ T) @ np.linalg.solve(s * np.eye(5) - Ti @ A @ T, Ti @ B)
    np.testing.assert_allclose(Gb, G, rtol=1e-8)


def test_shifted_balancing_rejects_unknown_options():
    A, B, C = _system()
    with pytest.raises(ValueError, match="method"):
        shifted_balancing(A, B, C, method="magic")
    with pytest.raises(ValueError, match="shift"):
        shifted_balancing(A, B, C, "fast")
