"""Algebraic Riccati equations with cross terms, solved and checked.

Every Riccati equation of the method has the form

.. math::

    A' X + X A - (X B + S) R^{-1} (X B + S)' + Q = 0,

with the stabilizing solution ``X`` (``A - B K`` Hurwitz, ``K = R^{-1}(B' X + S')``):

* (13), control:  ``A, B3, Q = C1'C1, R = R1, S = C1'D13``  gives ``Π1`` and ``F = -K``;
* (13), filter:   ``A', C3', Q = B1 B1', R = R3, S = B1 D31'`` gives ``Π2`` and ``L = -K'``;
* (17), the H-infinity equations, with an indefinite ``R`` (see :mod:`admittance.robust`).

:func:`solve_care` wraps :func:`scipy.linalg.solve_continuous_are` (an
ordered-QZ solver of the extended pencil, which it balances first: that is
the scaling step, so the data need no rescaling here) and verifies what it
returns: finite, symmetric, stabilizing, small relative residual and, where
the theory says so, positive semidefinite. A failure raises
:class:`~admittance.exceptions.RiccatiError` naming the equation and the check.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ._lti import unstable_pole
from .exceptions import InvalidInputError, RiccatiError
from .tolerances import CARE_PSD_TOL, CARE_SYMMETRY_TOL, RESIDUAL_TOL, RESIDUAL_WARN
from .validation import as_matrix

__all__ = ["RiccatiSolution", "solve_care", "RESIDUAL_TOL", "RESIDUAL_WARN"]

Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class RiccatiSolution:
    """A verified stabilizing solution of a continuous-time algebraic Riccati equation.

    Attributes
    ----------
    X
        The symmetric stabilizing solution.
    K
        The gain ``R^{-1} (B' X + S')``; ``A - B K`` is Hurwitz.
    residual
        Relative residual ``||Res||_F / (||A'X||_F + ||XA||_F + ||Q||_F + ||(XB+S) R^{-1} (XB+S)'||_F)``.
    closed_loop_poles
        Eigenvalues of ``A - B K``.
    equation
        Name of the equation, for messages.
    """

    X: Matrix
    K: Matrix
    residual: float
    closed_loop_poles: NDArray[np.complex128]
    equation: str


def care_residual(A: Matrix, B: Matrix, Q: Matrix, R: Matrix, S: Matrix, X: Matrix) -> float:
    """Relative Frobenius residual of ``A'X + XA - (XB+S) R^{-1} (XB+S)' + Q = 0``."""
    XBS = X @ B + S
    corr = XBS @ np.linalg.solve(R, XBS.T)
    res = A.T @ X + X @ A - corr + Q
    scale = (
        np.linalg.norm(A.T @ X) + np.linalg.norm(X @ A) + np.linalg.norm(Q) + np.linalg.norm(corr)
    )
    return float(np.linalg.norm(res) / max(scale, np.finfo(float).tiny))


def solve_care(
    A: Matrix,
    B: Matrix,
    Q: Matrix,
    R: Matrix,
    S: Matrix | None = None,
    *,
    equation: str,
    require_psd: bool = True,
    residual_tol: float = RESIDUAL_TOL,
) -> RiccatiSolution:
    """Stabilizing solution of ``A'X + XA - (XB + S) R^{-1} (XB + S)' + Q = 0``, verified.

    Parameters
    ----------
    A : (n, n) array
    B : (n, m) array
    Q : (n, n) symmetric array
    R : (m, m) symmetric nonsingular array (may be indefinite, as in (17))
    S : (n, m) array, optional
        Cross term; zero if omitted.
    equation
        Name used in error messages, e.g. ``"(13) control"``.
    require_psd
        Also require ``X >= 0`` (true for (13) and, when a solution exists, (17)).
    residual_tol
        Largest accepted relative residual.

    Returns
    -------
    RiccatiSolution

    Raises
    ------
    InvalidInputError
        The matrices have inconsistent shapes or non-finite entries.
    RiccatiError
        No stabilizing solution exists (the Hamiltonian has imaginary-axis
        eigenvalues), or the computed one is not symmetric, not stabilizing,
        not positive semidefinite or not accurate enough.

    Examples
    --------
    >>> import numpy as np
    >>> sol = solve_care(np.array([[1.0]]), np.array([[1.0]]), np.array([[3.0]]),
    ...                  np.array([[1.0]]), equation="scalar")
    >>> round(float(sol.X[0, 0]), 12)  # 2x - x^2 + 3 = 0  ->  x = 3
    3.0
    """
    # Bad data is an input error, named as such, before SciPy sees it (its ValueError is not a numerical failure).
    A = as_matrix(f"A of Riccati equation {equation}", A, (None, None))
    n = A.shape[0]
    A = as_matrix(f"A of Riccati equation {equation}", A, (n, n))
    B = as_matrix(f"B of Riccati equation {equation}", B, (n, None))
    m = B.shape[1]
    Q = as_matrix(f"Q of Riccati equation {equation}", Q, (n, n))
    R = as_matrix(f"R of Riccati equation {equation}", R, (m, m))
    S = np.zeros_like(B) if S is None else as_matrix(f"S of Riccati equation {equation}", S, (n, m))
    Q = (Q + Q.T) / 2
    R = (R + R.T) / 2
    try:
        X = sla.solve_continuous_are(A, B, Q, R, s=S, balanced=True)
    except np.linalg.LinAlgError as exc:
        raise RiccatiError(
            f"Riccati equation {equation} has no stabilizing solution (scipy: {exc}); this happens "
            "when the associated Hamiltonian has eigenvalues on the imaginary axis, i.e. a "
            "stabilizability/detectability or rank assumption fails"
        ) from None
    except ValueError as exc:  # not a LinAlgError (a ValueError subclass, caught above)
        if "reorder" not in str(exc).lower():  # SciPy refused the data
            raise InvalidInputError(f"Riccati equation {equation}: invalid data ({exc})") from None
        # The QZ reordering of the Hamiltonian pencil failed (a numerical failure, not bad data): the
        # pencil without balancing is another route; its answer is verified below like any other.
        try:
            X = sla.solve_continuous_are(A, B, Q, R, s=S, balanced=False)
        except ValueError as exc2:
            # Last route: the ordered real Schur form of the (symplectically balanced) Hamiltonian.
            from ._hamiltonian import _stable_solution

            Ri = np.linalg.inv(R)
            Xh, why = _stable_solution(A - B @ Ri @ S.T, B @ Ri @ B.T, Q - S @ Ri @ S.T)
            if Xh is None:
                raise RiccatiError(
                    f"Riccati equation {equation}: the Hamiltonian pencil is too ill-conditioned to order its "
                    f"stable eigenvalues, with or without balancing (scipy: {exc2}), and its real Schur form "
                    f"gives no solution either ({why}); this happens when the plant has modes very close to "
                    "the imaginary axis or its data span many decades: rescale the states or move the weights "
                    "away from the rank limits") from None
            X = Xh
    if not np.all(np.isfinite(X)):
        raise RiccatiError(f"Riccati equation {equation}: the solver returned non-finite entries")
    xscale = max(np.linalg.norm(X), np.finfo(float).tiny)
    asym = np.linalg.norm(X - X.T) / xscale
    if asym > CARE_SYMMETRY_TOL:
        raise RiccatiError(
            f"Riccati equation {equation}: the solution is not symmetric (relative asymmetry {asym:.2e})"
        )
    X = (X + X.T) / 2
    K = np.linalg.solve(R, B.T @ X + S.T)
    poles = np.linalg.eigvals(A - B @ K)
    worst = unstable_pole(A - B @ K, poles)
    if worst is not None:
        raise RiccatiError(
            f"Riccati equation {equation}: the solution is not stabilizing (closed-loop eigenvalue "
            f"{worst:.6g}); check stabilizability/detectability and the rank conditions of Assumption 3"
        )
    if require_psd:
        eig = np.linalg.eigvalsh(X)
        if eig.min() < -CARE_PSD_TOL * max(1.0, abs(eig).max()):
            raise RiccatiError(
                f"Riccati equation {equation}: the stabilizing solution is not positive semidefinite "
                f"(smallest eigenvalue {eig.min():.6g})"
            )
    res = care_residual(A, B, Q, R, S, X)
    if not res <= residual_tol:
        raise RiccatiError(
            f"Riccati equation {equation}: relative residual {res:.2e} exceeds {residual_tol:.0e}; "
            "the problem is badly scaled or nearly violates an assumption"
        )
    return RiccatiSolution(X=X, K=K, residual=res, closed_loop_poles=poles, equation=equation)
