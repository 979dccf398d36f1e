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

"Stabilizing" is decided three-way (:func:`admittance._lti.stability_verdict`): each
closed-loop pole is compared with its rounding level, estimated from the condition
numbers of the matching eigenvalue of the balanced Hamiltonian
``[[A - B R^{-1} S', -B R^{-1} B'], [-(Q - S R^{-1} S'), -(A - B R^{-1} S')']]``
(:func:`admittance._lti.eigenvalue_rounding`) plus the distance between the two. A pole
within a few rounding levels of the axis is neither stable nor unstable:
:class:`~admittance.exceptions.UndecidedStabilityError`. CAREX 11 (Benner, Laub &
Mehrmann 1995; SciPy's test case 10), whose exact closed-loop poles are ``±j``, is such a
case: SciPy returns poles ``-3.8e-8 ± j``, within ``sqrt(eps)`` of the axis, as a
Jordan block of the Hamiltonian splits in rounding; CAREX 14, with exact poles
``-5.0e-13 ± j`` of well-conditioned Hamiltonian eigenvalues (rounding ``~1e-15``), is
decided stabilizing.

When SciPy refuses on its own symmetry test of the stable subspace ("eigenvalues too
close to the imaginary axis"), the ordered real Schur form of the diagonally balanced
Hamiltonian is tried and its answer verified like any other: that test is relative to
the size of the solution, and a solution that is zero in exact arithmetic (the filter
(17) with a square ``D31``, whose weight ``B1 (I - D31' R3^{-1} D31) B1'`` vanishes
and is left as rounding by the cross-term form) is rounding noise of every shape. For
the same reason the symmetry of a solution is judged by the effect of its skew part on
the equation, relative to the equation's terms, when it is not small relative to the
solution itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ._lti import eigenvalue_rounding, stability_verdict
from .exceptions import InvalidInputError, RiccatiError, UndecidedStabilityError
from .tolerances import BASIS_COND_MAX, CARE_PSD_TOL, CARE_SYMMETRY_TOL, RESIDUAL_TOL, RESIDUAL_WARN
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


def _residual_terms(A: Matrix, B: Matrix, Q: Matrix, R: Matrix, S: Matrix, X: Matrix) -> tuple[float, float]:
    """``(||Res||_F, sum of the Frobenius norms of the equation's terms)``."""
    XBS = X @ B + S
    corr = XBS @ np.linalg.solve(R, XBS.T)
    res = A.T @ X + X @ A - corr + Q
    scale = (
        np.linalg.norm(A.T @ X) + np.linalg.norm(X @ A) + np.linalg.norm(Q) + np.linalg.norm(corr)
    )
    return float(np.linalg.norm(res)), float(scale)


def care_residual(A: Matrix, B: Matrix, Q: Matrix, R: Matrix, S: Matrix, X: Matrix) -> float:
    """Relative Frobenius residual of ``A'X + XA - (XB+S) R^{-1} (XB+S)' + Q = 0``."""
    res, scale = _residual_terms(A, B, Q, R, S, X)
    return res / max(scale, np.finfo(float).tiny)


def _hamiltonian(A: Matrix, B: Matrix, Q: Matrix, R: Matrix, S: Matrix) -> Matrix:
    """``[[Ab, -G], [-Qb, -Ab']]`` with ``Ab = A - B R^{-1} S'``, ``G = B R^{-1} B'``, ``Qb = Q - S R^{-1} S'``."""
    RiBt, RiSt = np.linalg.solve(R, B.T), np.linalg.solve(R, S.T)
    Ab, G, Qb = A - B @ RiSt, B @ RiBt, Q - S @ RiSt
    return np.block([[Ab, -(G + G.T) / 2], [-(Qb + Qb.T) / 2, -Ab.T]])


def _schur_solution(H: Matrix) -> tuple[Matrix | None, str]:
    """``X = U2 U1^{-1}`` from the ordered real Schur form of the diagonally balanced Hamiltonian ``H``.

    The balancing ``D^{-1} H D`` (not restricted to the symplectic ``diag(D1, D1^{-1})``)
    maps the stable subspace ``[U1; U2]`` to ``D^{-1} [U1; U2]``, undone before the solve.
    Unverified: the caller checks the answer. ``None`` and a reason when the ordering gives
    the wrong number of stable eigenvalues or the basis ``U1`` is singular.
    """
    n = H.shape[0] // 2
    _, (d, _) = sla.matrix_balance(H, permute=False, separate=True)
    Hb = H / d[:, None] * d[None, :]
    try:
        _, U, sdim = sla.schur(Hb, output="real", sort="lhp", check_finite=False)
    except (np.linalg.LinAlgError, ValueError) as exc:
        return None, f"its ordered Schur form failed ({exc})"
    if sdim != n:
        return None, f"its Hamiltonian has {sdim} eigenvalues in the open left half-plane, not {n}"
    U1, U2 = d[:n, None] * U[:n, :n], d[n:, None] * U[n:, :n]
    if not np.linalg.cond(U1) < BASIS_COND_MAX:
        return None, "the stable-subspace basis of its Hamiltonian is singular (no finite solution)"
    return np.linalg.solve(U1.T, U2.T).T, ""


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
    UndecidedStabilityError
        (a :class:`RiccatiError`) A closed-loop pole is within its rounding level of
        the imaginary axis: whether the solution is stabilizing is not known.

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
        # SciPy's own checks are relative to the solution (its basis condition, the symmetry of the
        # stable subspace): the ordered Schur form of the balanced Hamiltonian is another route, and its
        # answer is verified below like any other.
        X, why = _schur_solution(_hamiltonian(A, B, Q, R, S))
        if X is None:
            raise RiccatiError(
                f"Riccati equation {equation} has no stabilizing solution (scipy: {exc}; the ordered Schur "
                f"form: {why}); this happens when the associated Hamiltonian has eigenvalues on the imaginary "
                "axis, i.e. a stabilizability/detectability or rank assumption fails"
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
    skew = float(np.linalg.norm(X - X.T))
    asym = skew / xscale
    X = (X + X.T) / 2
    K = np.linalg.solve(R, B.T @ X + S.T)
    Acl = A - B @ K
    if asym > CARE_SYMMETRY_TOL:
        # Not small next to X; it may still be rounding next to the equation: replacing X by its symmetric
        # part changes the residual by about ||Acl' E + E Acl|| <= ||Acl|| ||X - X'|| (E the skew part).
        _, terms = _residual_terms(A, B, Q, R, S, X)
        effect = float(np.linalg.norm(Acl)) * skew / max(terms, np.finfo(float).tiny)
        if effect > CARE_SYMMETRY_TOL:
            raise RiccatiError(
                f"Riccati equation {equation}: the solution is not symmetric (relative asymmetry {asym:.2e}, "
                f"{effect:.2e} relative to the terms of the equation)"
            )
    res = care_residual(A, B, Q, R, S, X)
    if not res <= residual_tol:
        raise RiccatiError(
            f"Riccati equation {equation}: relative residual {res:.2e} exceeds {residual_tol:.0e}; "
            "the problem is badly scaled or nearly violates an assumption"
        )
    poles = np.linalg.eigvals(Acl)
    # The closed-loop poles are the stable eigenvalues of the Hamiltonian: their rounding is that of the
    # matching Hamiltonian eigenvalues (from the data) plus the distance to them (from the computed X).
    lam, lam_err = eigenvalue_rounding(_hamiltonian(A, B, Q, R, S))
    near = np.abs(poles[:, None] - lam[None, :]).argmin(axis=1) if lam.size else np.zeros(0, dtype=int)
    rounding = np.abs(poles - lam[near]) + lam_err[near]
    verdict = stability_verdict(Acl, poles, rounding)
    if verdict.verdict == "unstable":
        raise RiccatiError(
            f"Riccati equation {equation}: the solution is not stabilizing (closed-loop eigenvalue "
            f"{verdict.pole:.6g}, beyond its rounding level {verdict.threshold:.2g}); check "
            "stabilizability/detectability and the rank conditions of Assumption 3"
        )
    if verdict.verdict == "undecided":
        raise UndecidedStabilityError(
            f"Riccati equation {equation}: whether the solution is stabilizing is undecided at this rounding: "
            f"the closed-loop eigenvalue {verdict.pole:.6g} is within {verdict.threshold:.2g} of the imaginary "
            "axis, its rounding level estimated from the Hamiltonian's eigenvalue condition numbers; the "
            "Hamiltonian has (nearly) imaginary eigenvalues, so the problem is at the limit of its "
            "stabilizability/detectability or rank assumptions: move the data away from that limit",
            pole=verdict.pole, threshold=verdict.threshold,
        )
    if require_psd:
        eig = np.linalg.eigvalsh(X)
        if eig.min() < -CARE_PSD_TOL * max(1.0, abs(eig).max()):
            raise RiccatiError(
                f"Riccati equation {equation}: the stabilizing solution is not positive semidefinite "
                f"(smallest eigenvalue {eig.min():.6g})"
            )
    return RiccatiSolution(X=X, K=K, residual=res, closed_loop_poles=poles, equation=equation)
