"""The KYP semidefinite program of (14): dual bounded-real and positive-real LMIs, DC facial reduction.

:func:`solve_kyp` solves ``min gamma`` subject to the dual bounded-real LMI of
``T_z1w2`` and the dual positive-real LMI of ``T_z2w2`` (with the equality
``Q2 C^T = B(theta)`` and, when ``T_z2w2(0) = 0``, the DC face imposed as an
equality: :func:`_dc_face`); :func:`best_margin_kyp` the largest achievable
passivity margin (for infeasibility); :func:`project_equality` makes the KYP
equality hold exactly. See :mod:`admittance.feedforward` for why the dual KYP
lemma is exact here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .._conic import Cone, conic_solve, make_cone, symmetric_basis
from ..tolerances import MARGIN_SOLVER_TOL
from .channels import Channel, dc_null

__all__ = ["KYPSolution", "solve_kyp", "bounded_real_cone", "positive_real_cones", "best_margin_kyp", "project_equality"]

Matrix = NDArray[np.float64]


@dataclass
class KYPSolution:
    """:func:`solve_kyp`: the status, the whitened gains ``phi``, ``gamma`` and the Lyapunov variable ``Q2``."""

    status: str
    phi: NDArray[np.float64] | None
    gamma: float
    Q2: Matrix | None


def _lyapunov_terms(A: Matrix, E: NDArray[np.float64]) -> NDArray[np.float64]:
    """``A E_k + E_k A^T`` for a stack of symmetric ``E_k``."""
    AE = np.einsum("ij,kjl->kil", A, E)
    return AE + np.swapaxes(AE, 1, 2)


def solve_kyp(ch1: Channel, ch2: Channel, osp: float = 0.0) -> KYPSolution:
    """min gamma s.t. the dual bounded-real LMI (z1) and the dual positive-real LMI (z2).

    Variables ``x = [gamma; phi; Q1 (upper triangle); Q2 (upper triangle)]``. With
    ``osp > 0`` the positive-real part is tightened to output-strict passivity,
    ``[[A Q2 + Q2 A^T, B2], [B2^T, -I/osp]] <= 0`` (``T + T^H >= osp T T^H``).

    Parameters
    ----------
    ch1, ch2 : Channel
        The KYP channels ``z1`` and ``z2``.
    osp : float
        Output-strict-passivity index (0: plain passivity).
    """
    p = ch1.Bt.shape[0]
    N1, N2 = ch1.order, ch2.order
    E1, E2 = symmetric_basis(N1), symmetric_basis(N2)
    o1 = 1 + p
    o2 = o1 + E1.shape[0]
    nvar = o2 + E2.shape[0]
    pcols = np.arange(1, 1 + p)
    c1cols, c2cols = np.arange(o1, o2), np.arange(o2, nvar)
    cones = [bounded_real_cone(ch1, 0, pcols, c1cols, nvar, E1)]
    cones += positive_real_cones(ch2, pcols, c2cols, nvar, E2, osp)
    c = np.zeros(nvar)
    c[0] = 1.0
    status, x, _ = conic_solve(c, cones)
    if x is None:
        return KYPSolution(status, None, np.nan, None)
    Q2 = np.tensordot(x[o2:], E2, 1) if N2 else None
    return KYPSolution(status, x[1:1 + p], float(x[0]), Q2)


def bounded_real_cone(ch1: Channel, gcol: int, pcols: NDArray[np.int_], qcols: NDArray[np.int_], nvar: int,
                      E1: NDArray[np.float64]) -> Cone:
    """The dual bounded-real LMI ``-L1 >= 0`` of ``||T_z1w2||_inf <= gamma`` as one PSD cone.

    ``L1 = [[A Q1 + Q1 A^T, B1, Q1 C^T], [B1^T, -g I, D1^T], [C Q1, D1, -g I]]``, linear in
    ``(gamma, phi, Q1)``.

    Parameters
    ----------
    ch1 : Channel
        The KYP channel ``z1``.
    gcol : int
        Column of ``gamma`` in the variables.
    pcols, qcols : array of int
        Columns of ``phi`` and of ``Q1`` (in the basis ``E1``).
    nvar : int
        Number of variables.
    E1 : array
        :func:`~admittance._conic.symmetric_basis` of ``Q1``.
    """
    p = ch1.Bt.shape[0]
    q2, q3 = ch1.B0.shape[1], ch1.C.shape[0]
    N1 = ch1.order
    K = N1 + q2 + q3
    sb, sd = slice(N1, N1 + q2), slice(N1 + q2, K)

    def frame(n: int) -> NDArray[np.float64]:
        return np.zeros((n, K, K))

    S0 = np.zeros((K, K))
    S0[:N1, sb], S0[sb, :N1] = ch1.B0, ch1.B0.T
    S0[sd, sb], S0[sb, sd] = ch1.D0, ch1.D0.T
    Sg = frame(1)
    Sg[0, sb, sb] = -np.eye(q2)
    Sg[0, sd, sd] = -np.eye(q3)
    Sp = frame(p)
    Sp[:, :N1, sb], Sp[:, sb, :N1] = ch1.Bt, np.swapaxes(ch1.Bt, 1, 2)
    Sp[:, sd, sb], Sp[:, sb, sd] = ch1.Dt, np.swapaxes(ch1.Dt, 1, 2)
    Sq = frame(E1.shape[0])
    Sq[:, :N1, :N1] = _lyapunov_terms(ch1.A, E1)
    ECt = E1 @ ch1.C.T
    Sq[:, :N1, sd], Sq[:, sd, :N1] = ECt, np.swapaxes(ECt, 1, 2)
    return make_cone("psd", -S0, -np.concatenate([Sg, Sp, Sq]), np.r_[[gcol], pcols, qcols], nvar)


def positive_real_cones(ch2: Channel, pcols: NDArray[np.int_], qcols: NDArray[np.int_], nvar: int,
                        E2: NDArray[np.float64], osp: float = 0.0) -> list[Cone]:
    """The dual positive-real LMI of ``T_z2w2`` (output-strict with ``osp > 0``), DC face as an equality.

    ``Q2 C^T = B(phi)``, ``(A Q2 + Q2 A^T) V = 0`` on the DC face (:func:`_dc_face`) and
    ``W^T (A Q2 + Q2 A^T) W <= 0`` on its complement, or with ``osp > 0`` the Schur complement
    ``[[W^T (A Q2 + Q2 A^T) W, W^T B], [B^T W, -I/osp]] <= 0`` (``T + T^H >= osp T T^H``).

    Parameters
    ----------
    ch2 : Channel
        The KYP channel ``z2``.
    pcols, qcols : array of int
        Columns of ``phi`` and of ``Q2`` (in the basis ``E2``).
    nvar : int
        Number of variables.
    E2 : array
        :func:`~admittance._conic.symmetric_basis` of ``Q2``.
    osp : float
        Output-strict-passivity index (0: plain passivity).
    """
    p = ch2.Bt.shape[0]
    q2 = ch2.B0.shape[1]
    N2 = ch2.order
    cones: list[Cone] = []
    if not N2:
        return cones
    c2cols = qcols
    # Q2 C^T - B2(phi) = 0  (the positive-real LMI with D + D^T = 0).
    cones.append(make_cone("eq", -ch2.B0, np.concatenate([-ch2.Bt, E2 @ ch2.C.T]), np.r_[pcols, c2cols], nvar))
    L2 = _lyapunov_terms(ch2.A, E2)
    V = _dc_face(ch2)
    W = np.eye(N2) if V is None else sla.null_space(V.T)
    if V is not None:
        cones.append(make_cone("eq", np.zeros((N2, V.shape[1])), L2 @ V, c2cols, nvar))
    if W.shape[1]:
        L2w = np.einsum("ia,kij,jb->kab", W, L2, W)
        if osp > 0:
            kw = W.shape[1]
            WB0, WBt = W.T @ ch2.B0, np.einsum("ia,kiq->kaq", W, ch2.Bt)
            # The congruence diag(I, sqrt(osp) I) of [[., W^T B], [B^T W, -I/osp]]: the same cone, scaled so that
            # a small index does not put 1/osp beside entries of order one (Clarabel failed for osp = 0.02).
            r = float(np.sqrt(osp))
            T0 = np.block([[np.zeros((kw, kw)), r * WB0], [r * WB0.T, -np.eye(q2)]])
            Tp = np.zeros((p, kw + q2, kw + q2))
            Tp[:, :kw, kw:], Tp[:, kw:, :kw] = r * WBt, r * np.swapaxes(WBt, 1, 2)
            Tq = np.zeros((E2.shape[0], kw + q2, kw + q2))
            Tq[:, :kw, :kw] = L2w
            cones.append(make_cone("psd", -T0, -np.concatenate([Tp, Tq]), np.r_[pcols, c2cols], nvar))
        else:
            cones.append(make_cone("psd", np.zeros(L2w.shape[1:]), -L2w, c2cols, nvar))
    return cones


def _dc_face(ch2: Channel) -> Matrix | None:
    """Directions ``V`` with ``(A Q2 + Q2 A^T) V = 0`` at every feasible point, or ``None``.

    If ``(T(0) + T(0)^T) u = 0`` for every gain (:func:`dc_null`), the identity
    ``T + T^H = C X (-(A Q2 + Q2 A^T)) X^H C^T`` at ``omega = 0`` and
    ``-(A Q2 + Q2 A^T) >= 0`` force ``(A Q2 + Q2 A^T) X(0)^T C^T u = 0``. The LMI
    then has no interior, which interior-point solvers do not tolerate (they
    return gains that violate passivity near DC); imposing the face as an
    equality and the inequality on its complement (facial reduction) restores
    an interior without changing the feasible set.
    """
    U = dc_null(ch2)
    if U is None:
        return None
    return sla.orth(-np.linalg.solve(ch2.A.T, ch2.C.T) @ U)


def best_margin_kyp(ch2: Channel) -> tuple[float, NDArray[np.float64] | None]:
    """``max_phi min_omega lambda_min(T + T^H)`` by the exact (dual) KYP lemma.

    ``T - (mu/2) I`` is positive real iff
    ``[[AQ + QA^T, B - QC^T], [B^T - CQ, mu I]] <= 0``; ``mu <= 0`` because ``T`` is strictly proper.
    Variables ``x = [mu; phi; Q (upper triangle)]``.

    Parameters
    ----------
    ch2 : Channel
        The ``z2`` (KYP) channel.
    """
    p = ch2.Bt.shape[0]
    q2, N2 = ch2.B0.shape[1], ch2.order
    E = symmetric_basis(N2)
    nvar = 1 + p + E.shape[0]
    K = N2 + q2
    S0 = np.zeros((K, K))
    S0[:N2, N2:], S0[N2:, :N2] = ch2.B0, ch2.B0.T
    Sm = np.zeros((1, K, K))
    Sm[0, N2:, N2:] = np.eye(q2)
    Sp = np.zeros((p, K, K))
    Sp[:, :N2, N2:], Sp[:, N2:, :N2] = ch2.Bt, np.swapaxes(ch2.Bt, 1, 2)
    Sq = np.zeros((E.shape[0], K, K))
    Sq[:, :N2, :N2] = _lyapunov_terms(ch2.A, E)
    ECt = E @ ch2.C.T
    Sq[:, :N2, N2:], Sq[:, N2:, :N2] = -ECt, -np.swapaxes(ECt, 1, 2)
    cone = make_cone("psd", -S0, -np.concatenate([Sm, Sp, Sq]), np.arange(nvar), nvar)
    c = np.zeros(nvar)
    c[0] = -1.0
    status, x, _ = conic_solve(c, [cone], MARGIN_SOLVER_TOL)
    if x is None:
        return -np.inf, None
    return float(x[0]), x[1:1 + p]


def project_equality(ch2: Channel, phi: NDArray[np.float64], Q2: Matrix) -> NDArray[np.float64]:
    """Smallest change of ``(Q2, phi)`` that makes ``Q2 C^T = B(phi)`` hold exactly; returns the new ``phi``.

    Parameters
    ----------
    ch2 : Channel
        The ``z2`` (KYP) channel.
    phi : array
        The solver's whitened gains.
    Q2 : array
        The solver's Lyapunov variable.
    """
    N = ch2.order
    Q2 = (Q2 + Q2.T) / 2
    r = Q2 @ ch2.C.T - ch2.B0 - np.tensordot(phi, ch2.Bt, 1)
    iu = np.triu_indices(N)
    cols = []
    for a, b in zip(*iu):
        E = np.zeros((N, N))
        E[a, b] = E[b, a] = 1.0
        cols.append((E @ ch2.C.T).ravel())
    cols.extend((-ch2.Bt[i]).ravel() for i in range(ch2.Bt.shape[0]))
    J = np.array(cols).T
    delta = -np.linalg.lstsq(J, r.ravel(), rcond=None)[0]
    return phi + delta[len(iu[0]):]
