"""The Hamiltonian kernels of Theorem 1: stabilizing solutions of (17), the existence test, ``gamma_opt``.

Internal to :mod:`admittance.robust`. :class:`_HamiltonianData` holds the data
of the two Riccati equations (17) in the form of the standard problem (the
complements of ``D13`` and ``D31``); :func:`_stable_solution` computes a
stabilizing ``P >= 0`` from an ordered real Schur form of the Hamiltonian, or
says why there is none; :func:`_existence_test` is the (corrected) test of
Theorem 1 at one ``gamma`` and :func:`_bisect` the bisection for ``gamma_opt``.
The tolerances are in :mod:`admittance.tolerances` (``HAMILTONIAN_*``, ``BASIS_COND_MAX``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .exceptions import InfeasibleError
from .problem import GeneralizedPlant
from .tolerances import BASIS_COND_MAX
from .tolerances import HAMILTONIAN_AXIS_TOL as AXIS_TOL
from .tolerances import HAMILTONIAN_PSD_TOL as PSD_TOL
from .tolerances import HAMILTONIAN_SYMMETRY_TOL as SYMMETRY_TOL

__all__ = ["_HamiltonianData", "_Test", "_stable_solution", "_existence_test", "_bisect"]

Matrix = NDArray[np.float64]

_gecon = sla.get_lapack_funcs("gecon", dtype=np.float64)


def _complement(D: Matrix, side: str) -> Matrix:
    """Orthonormal complement of a full-rank ``D``, for exactly PSD projected weights.

    ``side="left"`` (``D`` full column rank): columns spanning ``range(D)^⊥``,
    so ``I - D (D'D)^{-1} D' = U⊥ U⊥'``. ``side="right"`` (``D`` full row rank):
    rows spanning ``null(D)``, so ``I - D'(DD')^{-1} D = U⊥' U⊥``.
    """
    if side == "left":
        U, _, _ = np.linalg.svd(D, full_matrices=True)
        return U[:, D.shape[1] :]
    _, _, Vt = np.linalg.svd(D, full_matrices=True)
    return Vt[D.shape[0] :, :]


@dataclass(frozen=True)
class _HamiltonianData:
    """The gamma-independent blocks of the Hamiltonians of (17).

    The X equation is ``Ā'P + PĀ - P (G0 - γ^{-2} W) P + Q̄ = 0`` with
    ``Ā = A - B3 R1^{-1} D13'C1``, ``G0 = B3 R1^{-1} B3'``, ``W = B1 B1'`` and
    ``Q̄ = C1'(I - D13 R1^{-1} D13')C1``; the Y equation is its dual.
    """

    Ax: Matrix
    G0x: Matrix
    Wx: Matrix
    Qx: Matrix
    Ay: Matrix
    G0y: Matrix
    Wy: Matrix
    Qy: Matrix

    @classmethod
    def of(cls, P: GeneralizedPlant) -> "_HamiltonianData":
        A, B1, B3, C1, D13, C3, D31 = P.A, P.B1, P.B3, P.C1, P.D13, P.C3, P.D31
        R1, R3 = P.R1, P.R3
        Ax = A - B3 @ np.linalg.solve(R1, D13.T @ C1)
        G0x = B3 @ np.linalg.solve(R1, B3.T)
        Ux = _complement(D13, "left").T @ C1  # Q̄ = Ux'Ux, exactly PSD
        Ay = A.T - C3.T @ np.linalg.solve(R3, D31 @ B1.T)
        G0y = C3.T @ np.linalg.solve(R3, C3)
        Uy = B1 @ _complement(D31, "right").T  # B1 (I - D31'R3^{-1}D31) B1' = Uy Uy'
        return cls(
            Ax=Ax, G0x=(G0x + G0x.T) / 2, Wx=B1 @ B1.T, Qx=Ux.T @ Ux,
            Ay=Ay, G0y=(G0y + G0y.T) / 2, Wy=C1.T @ C1, Qy=Uy @ Uy.T,
        )


def _schur_eigenvalues(T: Matrix) -> NDArray[np.complex128]:
    """Eigenvalues of a real quasi-triangular Schur factor, in order."""
    k = T.shape[0]
    ev = np.empty(k, dtype=complex)
    i = 0
    while i < k:
        if i + 1 < k and T[i + 1, i] != 0.0:
            a, b, c, d = T[i, i], T[i, i + 1], T[i + 1, i], T[i + 1, i + 1]
            re, disc = (a + d) / 2, ((a - d) / 2) ** 2 + b * c
            im = math.sqrt(max(-disc, 0.0))
            ev[i], ev[i + 1] = complex(re, im), complex(re, -im)
            i += 2
        else:
            ev[i] = T[i, i]
            i += 1
    return ev


def _stable_solution(Abar: Matrix, G: Matrix, Qbar: Matrix) -> tuple[Matrix | None, str]:
    """Stabilizing ``P >= 0`` of ``Ā'P + PĀ - P G P + Q̄ = 0`` from the Hamiltonian, or a reason.

    Ordered real Schur form of the symplectically balanced Hamiltonian
    ``[[Ā, -G], [-Q̄, -Ā']]``; ``P = U2 U1^{-1}`` from the stable invariant
    subspace. Fast and unverified (no residual): used for bisection only.
    """
    n = Abar.shape[0]
    H = np.block([[Abar, -G], [-Qbar, -Abar.T]])
    if not np.all(np.isfinite(H)):
        return None, "the Hamiltonian has non-finite entries"
    # Symplectic diagonal balancing diag(D, D^{-1}), as scipy's solve_continuous_are does.
    M = np.abs(H)
    np.fill_diagonal(M, 0.0)
    _, (sca, _) = sla.matrix_balance(M, separate=True, permute=False)
    lsca = np.log2(sca)
    s = np.round((lsca[n:] - lsca[:n]) / 2)
    d = 2.0 ** np.r_[s, -s]
    Hb = H * d[:, None] / d[None, :]
    try:
        T, U, sdim = sla.schur(Hb, output="real", sort="lhp", check_finite=False)
    except np.linalg.LinAlgError:
        # LAPACK reports reordering that moved an eigenvalue across the sort boundary:
        # an eigenvalue lies within rounding of the imaginary axis.
        return None, "the Hamiltonian has eigenvalues on the imaginary axis (no stabilizing solution)"
    ev = _schur_eigenvalues(T)
    scale = max(float(np.abs(ev).max()), np.finfo(float).tiny)
    if sdim != n or np.abs(ev.real).min() <= AXIS_TOL * scale:
        return None, "the Hamiltonian has eigenvalues on the imaginary axis (no stabilizing solution)"
    U1, U2 = U[:n, :n], U[n:, :n]
    # P = U2 U1^{-1}, i.e. U1' P = U2'; LU of U1' with a 1-norm condition estimate (cheaper than an SVD).
    lu, piv = sla.lu_factor(U1.T, check_finite=False)
    rcond, _ = _gecon(lu, float(np.abs(U1.T).sum(axis=0).max()), norm="1")
    if not rcond * BASIS_COND_MAX > 1.0:
        return None, "the stabilizing solution is unbounded (singular stable-subspace basis)"
    Pb = sla.lu_solve((lu, piv), U2.T, check_finite=False)
    Dn = d[:n]
    Pm = Pb * Dn[:, None] * Dn[None, :]
    nrm = float(np.linalg.norm(Pm))
    if nrm > 0 and np.linalg.norm(Pm - Pm.T) > SYMMETRY_TOL * nrm:
        return None, "the computed solution is not symmetric"
    Pm = (Pm + Pm.T) / 2
    eig = np.linalg.eigvalsh(Pm)
    if eig.min() < -PSD_TOL * max(float(np.abs(eig).max()), np.finfo(float).tiny):
        return None, f"the stabilizing solution is not positive semidefinite (eigenvalue {eig.min():.3g})"
    return Pm, ""


@dataclass(frozen=True)
class _Test:
    """Outcome of the fast existence test; ``rho`` is ``nan`` unless both ``P1, P2`` exist."""

    feasible: bool
    reason: str
    rho: float = math.nan


def _existence_test(H: _HamiltonianData, gamma: float) -> _Test:
    """Theorem 1 (corrected): stabilizing ``P1 >= 0``, ``P2 >= 0`` and ``ρ(P1 P2) < γ²``."""
    g2 = gamma**-2
    P1, why = _stable_solution(H.Ax, H.G0x - g2 * H.Wx, H.Qx)
    if P1 is None:
        return _Test(False, f"(17) for P1: {why}")
    P2, why = _stable_solution(H.Ay, H.G0y - g2 * H.Wy, H.Qy)
    if P2 is None:
        return _Test(False, f"(17) for P2: {why}")
    rho = float(np.abs(np.linalg.eigvals(P1 @ P2)).max())
    if not rho < gamma**2:
        return _Test(False, f"the coupling condition fails: ρ(P1 P2) = {rho:.6g} >= γ² = {gamma**2:.6g}", rho)
    return _Test(True, "", rho)


def _bisect(H: _HamiltonianData, rtol: float) -> float:
    """Smallest feasible gamma to relative tolerance ``rtol`` (returns a feasible value).

    Feasibility is monotone in ``γ``. The bracket ``[lo, hi]`` (``lo``
    infeasible, ``hi`` feasible) is found by expanding steps from ``γ = 1``
    (factors 2, 4, 16, 256, ...: the step squares each time, so any scale is
    bracketed in a few tests), then shrunk in ``log γ`` until
    ``hi / lo - 1 <= rtol``. Where both ``P1`` and ``P2`` exist, the coupling
    gap ``ρ(P1 P2)/γ² - 1`` is smooth in ``γ``; when it is known at the last two
    tests, the next probe is the secant root in ``log γ``, moved by ``rtol/4``
    away from the last test so that, once the root is accurate, the probe
    lands on its far side and closes the bracket. The secant is used only
    while the bracket halves at least every two steps, otherwise the step is
    a plain bisection, so the count stays within about twice that of
    bisection (typically 15 tests instead of 25). Returns ``0.0`` if every
    ``γ`` down to ``1e-150`` passes (``T_z1w1 = 0`` achievable).
    """
    history: list[tuple[float, float]] = []  # (log γ, coupling gap) where both P1, P2 exist

    def feasible(g: float) -> bool:
        test = _existence_test(H, g)
        if math.isfinite(test.rho):
            history.append((math.log(g), test.rho / g**2 - 1.0))
        return test.feasible

    g, step = 1.0, 2.0
    if feasible(g):
        hi = g
        while True:
            g /= step
            if g < 1e-150:
                return 0.0
            if not feasible(g):
                lo = g
                break
            hi = g
            step = min(step * step, 1e16)
    else:
        lo = g
        while True:
            g *= step
            if g > 1e150:
                raise InfeasibleError(
                    "no gamma up to 1e150 passes the existence test of Theorem 1; check "
                    "Assumptions 1 and 3 (admittance.assumptions.check_assumptions)"
                )
            if feasible(g):
                hi = g
                break
            lo = g
            step = min(step * step, 1e16)
    widths = [math.inf, math.inf]
    while hi / lo - 1.0 > rtol:
        width = math.log(hi / lo)
        p = math.sqrt(lo * hi)
        if width <= widths[-2] / 2 and len(history) >= 2:
            (x1, f1), (x2, f2) = history[-2], history[-1]
            if f1 != f2:
                xc = x2 - f2 * (x2 - x1) / (f2 - f1)
                # Shift by rtol/4 away from the last point: once xc is accurate, the
                # probe lands on the far side of the root and closes the bracket.
                xc += rtol / 4 if xc > x2 else -rtol / 4
                if math.log(lo) < xc < math.log(hi):
                    p = math.exp(xc)
        if feasible(p):
            hi = p
        else:
            lo = p
        widths.append(width)
    return hi
