"""Riccati solver checks, on published and hand-derived cases."""

import numpy as np
import pytest

from admittance import RiccatiError, UndecidedStabilityError
from admittance._lti import is_stable, stability_verdict, unstable_pole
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


# ----------------------------------------------------------------------------- the three-way stability rule
# CAREX: P. Benner, A. J. Laub, V. Mehrmann, "A collection of benchmark examples for the numerical
# solution of algebraic Riccati equations I: continuous-time case", TU Chemnitz SPC 95_22 (1995); the
# data as in SciPy's scipy/linalg/tests/test_solvers.py (TestSolveContinuousAre, cases 10 and 13).


def test_carex11_is_undecided_not_certified_stabilizing():
    # CAREX 11: the exact solution is X = [[2, 1], [1, 1]] and A - B B' X = [[0, -1], [1, 0]] has the
    # eigenvalues exactly +-j, so no stabilizing solution exists. SciPy returns
    # closed-loop poles -3.8e-8 +- j (a Jordan block of the Hamiltonian split by rounding, ~sqrt(eps)),
    # which the two-way rule (STABILITY_RTOL |p| = 1e-10) certified as stabilizing.
    A = np.array([[3.0, 1.0], [4.0, 2.0]])
    B = np.array([[1.0], [1.0]])
    Q = np.array([[-11.0, -5.0], [-5.0, -2.0]])
    Xe = np.array([[2.0, 1.0], [1.0, 1.0]])
    assert care_residual(A, B, Q, np.eye(1), np.zeros((2, 1)), Xe) == 0.0  # the exact solution
    np.testing.assert_allclose(np.linalg.eigvals(A - B @ B.T @ Xe).real, 0.0, atol=1e-15)
    with pytest.raises(UndecidedStabilityError, match="undecided at this rounding") as info:
        solve_care(A, B, Q, np.eye(1), equation="CAREX 11", require_psd=False)
    assert "CAREX 11" in str(info.value)
    # The pole is within its threshold of the axis, and the threshold is far below the unit scale.
    assert abs(info.value.pole.real) <= info.value.threshold < 1e-3
    assert isinstance(info.value, RiccatiError)  # callers that refuse any Riccati failure still do


def test_carex14_near_axis_but_decidably_stabilizing():
    # CAREX 14 (eps = 1e-6): exact closed-loop poles -5.0e-13 +- j, of Hamiltonian eigenvalues
    # with condition numbers ~1 (rounding ~1e-15). The two-way rule refused it as "not stabilizing".
    e = 1e-6
    A = np.array([[-e, 1.0, 0.0, 0.0], [-1.0, -e, 0.0, 0.0], [0.0, 0.0, e, 1.0], [0.0, 0.0, -1.0, e]])
    B = np.ones((4, 1))
    sol = solve_care(A, B, np.ones((4, 4)), np.eye(1), equation="CAREX 14")
    near = sol.closed_loop_poles[np.argsort(np.abs(sol.closed_loop_poles.real))[:2]]
    np.testing.assert_allclose(near.real, -5.0e-13, rtol=1e-2)  # reference: -4.998e-13 (this solve, SciPy)
    assert np.all(sol.closed_loop_poles.real < 0)
    assert sol.residual < 1e-14


def test_stability_verdict_three_ways():
    A = np.array([[-1e-12, 1.0], [-1.0, -1e-12]])
    poles = np.linalg.eigvals(A)
    assert stability_verdict(A, poles, 1e-15).verdict == "stable"
    assert stability_verdict(A, poles, 1e-12).verdict == "undecided"
    assert stability_verdict(-A, -poles, 1e-15).verdict == "unstable"
    assert stability_verdict(A, poles).verdict == "undecided"  # the package's margin without a rounding estimate
    assert unstable_pole(A, poles) is not None and is_stable(-np.eye(2))
