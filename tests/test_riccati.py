"""Riccati solver checks, on published and hand-derived cases."""

import numpy as np
import pytest

from admittance import RiccatiError
from admittance.riccati import care_residual, solve_care


def test_scalar_closed_form():
    # a x + x a - x^2 b^2 / r + q = 0 with a = 1, b = 1, r = 1, q = 3: x = a + sqrt(a^2 + q) = 3.
    sol = solve_care(np.array([[1.0]]), np.array([[1.0]]), np.array([[3.0]]), np.array([[1.0]]), equation="t")
    np.testing.assert_allclose(sol.X, [[3.0]], rtol=1e-14)
    np.testing.assert_allclose(sol.closed_loop_poles, [-2.0], rtol=1e-14)
    assert sol.residual < 1e-14


def test_cross_term_matches_completed_square():
    # With S the equation equals the S-free one for A - B R^-1 S', Q - S R^-1 S'.
    rng = np.random.default_rng(0)
    n, m = 4, 2
    A = rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((3, n))
    D = rng.standard_normal((3, m))
    Q, R, S = C.T @ C, D.T @ D, C.T @ D
    sol = solve_care(A, B, Q, R, S, equation="t")
    Ri = np.linalg.inv(R)
    sol2 = solve_care(A - B @ Ri @ S.T, B, Q - S @ Ri @ S.T, R, equation="t2")
    np.testing.assert_allclose(sol.X, sol2.X, rtol=1e-9, atol=1e-11 * np.abs(sol.X).max())
    assert care_residual(A, B, Q, R, S, sol.X) < 1e-10


def test_unstabilizable_is_reported_by_equation_name():
    # An unstable mode (eigenvalue +1) that B cannot reach.
    A = np.diag([1.0, -1.0])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(RiccatiError, match=r"\(13\) control"):
        solve_care(A, B, np.eye(2), np.eye(1), equation="(13) control")


def test_no_stabilizing_solution_with_unobservable_axis_mode():
    # An undamped oscillator with zero state weight: the Hamiltonian has eigenvalues on the axis.
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(RiccatiError, match="filter"):
        solve_care(A, B, np.zeros((2, 2)), np.eye(1), equation="filter")
