"""Imaginary-axis poles of a positive real candidate (step 2 of :func:`admittance.analysis.passivity`).

The paper's Remark 1 allows poles on the imaginary axis; ``G`` is then positive real iff
they are simple with Hermitian positive semidefinite residues (Anderson & Vongpanitlerd 1973,
Section 5.1). The axis modes are split off with an ordered Schur form and a Sylvester
equation (:func:`ordered_split`), grouped by frequency and tested through their Laurent
coefficients (:func:`axis_clusters`); the admissible ones form the lossless part
``sum R_k / (s - j w_k)`` (:func:`lossless_part`), which does not change ``G + G^H`` on the axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from .._lti import SS
from ..exceptions import NumericalError
from ..tolerances import RESIDUE_TOL

__all__ = ["AxisCluster", "ordered_split", "schur_select", "axis_clusters", "residue_factor", "lossless_part",
           "hermitian_part"]

_TINY = float(np.finfo(float).tiny)


def hermitian_part(M: np.ndarray) -> np.ndarray:
    """``M + M^H`` (twice the Hermitian part)."""
    return M + M.conj().T


@dataclass(frozen=True)
class AxisCluster:
    omega: float           # >= 0
    status: str            # "ok", "nonsimple", "nonhermitian", "indefinite"
    residue_norm: float
    zero: bool             # residue zero: an uncontrollable or unobservable (hidden) mode
    detail: float          # the failing measure (relative)
    residue: np.ndarray | None = None   # the residue at +j omega (m x m, complex)
    scale: float = 0.0     # ||C_k|| ||B_k|| of the cluster, the residue's rounding scale


_Block = tuple[np.ndarray, np.ndarray, np.ndarray]


def ordered_split(T: np.ndarray, Z: np.ndarray, k: int, B: np.ndarray,
                   C: np.ndarray) -> tuple[_Block, _Block]:
    """Split an ordered Schur form ``A = Z T Z^H`` after its leading ``k x k`` block.

    ``T11 X - X T22 = -T12`` makes ``[[I, X], [0, I]]`` block-diagonalize ``T``.
    """
    T11, T12, T22 = T[:k, :k], T[:k, k:], T[k:, k:]
    if k < T.shape[0]:
        X = sla.solve_sylvester(T11, -T22, -T12)
    else:
        X = np.zeros((k, 0), dtype=T.dtype)
    Bt, Ct = Z.conj().T @ B, C @ Z
    B1, B2 = Bt[:k] - X @ Bt[k:], Bt[k:]
    C1, C2 = Ct[:, :k], Ct[:, :k] @ X + Ct[:, k:]
    return (T11, B1, C1), (T22, B2, C2)


def schur_select(A: np.ndarray, select: Any, output: str) -> tuple[np.ndarray, np.ndarray, int]:
    """Schur form of ``A`` with the eigenvalues ``select`` accepts leading; a failed reordering is a NumericalError."""
    try:
        return sla.schur(A, output=output, sort=select)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise NumericalError(
            f"reordering the Schur form to split off the imaginary-axis poles failed ({exc}); "
            "the axis poles are too close to other poles: try a larger axis_tol or a minimal realization"
        ) from None


def axis_clusters(T11: np.ndarray, B1: np.ndarray, C1: np.ndarray, normA: float,
                   ctol: float) -> list[AxisCluster]:
    """Group the axis eigenvalues by frequency and test each group's Laurent coefficients."""
    lam = np.linalg.eigvals(T11)
    order = np.argsort(lam.imag)
    im = lam.imag[order]
    groups: list[list[float]] = [[float(im[0])]]
    for v in im[1:]:
        if v - groups[-1][-1] <= ctol:
            groups[-1].append(float(v))
        else:
            groups.append([float(v)])
    out = []
    T11c = T11.astype(complex)
    for grp in groups:
        wc = float(np.mean(grp))
        radius = 0.5 * (grp[-1] - grp[0]) + ctol
        if wc < -radius:
            continue  # the conjugate of a group at +|wc|
        wc = max(wc, 0.0) if abs(wc) <= radius else wc
        Tc, Zc, kc = schur_select(T11c, lambda z, wc=wc, r=radius: abs(z - 1j * wc) <= r, "complex")
        (Tk, Bk, Ck), _ = ordered_split(Tc, Zc, kc, B1.astype(complex), C1.astype(complex))
        sc = float(np.linalg.norm(Ck, 2)) * float(np.linalg.norm(Bk, 2))
        N = Tk - 1j * wc * np.eye(kc)
        status, detail = "ok", 0.0
        P = Bk
        for j in range(1, kc):
            P = N @ P
            lj = float(np.linalg.norm(Ck @ P, 2))
            if lj > 1e-6 * sc * max(normA, _TINY) ** j:
                status, detail = "nonsimple", lj / max(sc, _TINY)
                break
        Rk = Ck @ Bk
        rn = float(np.linalg.norm(Rk, 2))
        if status == "ok":
            herr = float(np.linalg.norm(Rk - Rk.conj().T, 2))
            lmin = float(np.linalg.eigvalsh(0.5 * hermitian_part(Rk))[0])
            if herr > RESIDUE_TOL * sc:
                status, detail = "nonhermitian", herr / max(rn, _TINY)
            elif lmin < -RESIDUE_TOL * sc:
                status, detail = "indefinite", lmin
        out.append(AxisCluster(wc, status, rn, status == "ok" and rn <= RESIDUE_TOL * sc, detail, Rk, sc))
    return out


def residue_factor(cl: AxisCluster) -> np.ndarray:
    """``W`` with ``W W^H`` the residue of an admissible cluster, its rank cut at :data:`RESIDUE_TOL`."""
    R = cl.residue if cl.residue is not None else np.zeros((0, 0), dtype=complex)
    R = 0.5 * hermitian_part(R.real.astype(complex) if cl.omega == 0.0 else R)
    lam, V = np.linalg.eigh(R)
    keep = lam > RESIDUE_TOL * cl.scale
    return V[:, keep] * np.sqrt(lam[keep])


def lossless_part(clusters: list[AxisCluster], m: int) -> SS:
    """Minimal real realization of the axis part ``sum R_k / (s - j w_k)`` (with the conjugate terms).

    Each admissible cluster has ``R = W W^H`` of rank ``r``: ``r`` integrator states at
    ``w = 0`` (``A = 0``, ``B = W'``, ``C = W``) and ``2 r`` states at ``w > 0``
    (``A = [[0, -w I], [w I, 0]]``, ``B = sqrt(2) [Re W'; -Im W']``, ``C = sqrt(2) [Re W, -Im W]``:
    twice the real part of ``W (s - j w)^{-1} W^H``).
    """
    As, Bs, Cs = [], [], []
    for cl in clusters:
        W = residue_factor(cl)
        r = W.shape[1]
        if r == 0:
            continue
        if cl.omega == 0.0:
            Wr = W.real
            As.append(np.zeros((r, r)))
            Bs.append(Wr.T)
            Cs.append(Wr)
        else:
            Wr, Wi, I = W.real, W.imag, np.eye(r)
            As.append(np.block([[np.zeros((r, r)), -cl.omega * I], [cl.omega * I, np.zeros((r, r))]]))
            Bs.append(math.sqrt(2.0) * np.vstack([Wr.T, -Wi.T]))
            Cs.append(math.sqrt(2.0) * np.hstack([Wr, -Wi]))
    if not As:
        return SS(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((m, 0)), np.zeros((m, m)))
    return SS(sla.block_diag(*As), np.vstack(Bs), np.hstack(Cs), np.zeros((m, m)))
