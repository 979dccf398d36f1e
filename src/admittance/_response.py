"""Frequency-response evaluators set up once for many single frequencies ``G(jw)``.

The level-set algorithms of :mod:`admittance.analysis` and the fine-grid screens of the
feed-forward design (14) evaluate one realization at hundreds of frequencies, one at a time.
Each evaluator here factors the state matrix once and then costs one triangular or banded solve
per frequency:

* :class:`FrequencyResponse` — from a complex Schur form (:func:`complex_schur`), with an
  estimate of its rounding error;
* :class:`HessenbergResponse` — from a Hessenberg form (:func:`hessenberg_band`,
  :func:`band_resolvent`), cheaper to set up; values and poles only;
* :class:`ResolventFamily` — ``C (jwI - A)^{-1} B + D`` for many input matrices ``B`` with
  ``(A, C)`` fixed (modal when well conditioned, else Hessenberg).

The single-shot evaluations (:func:`~admittance._lti.frequency_response`,
:func:`~admittance._lti.output_resolvent`) stay with the state-space basics in :mod:`admittance._lti`.
"""

from __future__ import annotations

import cmath
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._lti import SS
from .tolerances import MODAL_COND_MAX

__all__ = ["FrequencyResponse", "HessenbergResponse", "ResolventFamily", "hessenberg_band", "band_resolvent",
           "complex_schur"]

Matrix = NDArray[np.floating[Any]]
_EPS = float(np.finfo(float).eps)


def complex_schur(A: Matrix) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Complex Schur form ``A = Z T Z^H`` via the real Schur form.

    Each 2x2 block of the real Schur form is triangularized by one complex
    Givens rotation built from an eigenvalue of the block (closed form), applied
    to the rows and columns it touches. Same result as
    :func:`scipy.linalg.rsf2csf`, without a LAPACK call per block, and about half
    the cost of a complex Schur decomposition of ``A``.
    """
    import scipy.linalg as sla  # deferred: keeps `import admittance` light

    Tr, Zr = sla.schur(A, output="real", check_finite=False)
    T = Tr.astype(complex)
    Z = Zr.astype(complex)
    sub = np.flatnonzero(Tr.diagonal(-1) != 0.0)
    for k in sub:  # each rotation touches rows and columns k, k+1 only
        a, b, c, d = Tr[k, k], Tr[k, k + 1], Tr[k + 1, k], Tr[k + 1, k + 1]
        half = 0.5 * (a - d)
        mu = 0.5 * (a + d) + cmath.sqrt(half * half + b * c)  # an eigenvalue of the block
        # v = (mu - d, c) is an eigenvector of the block; a unitary G with
        # G^H e1 = v/|v| makes the rotated block upper triangular.
        x, y = mu - d, c
        r = math.hypot(abs(x), abs(y))
        cg, sg = x / r, y / r
        G = np.array([[cg.conjugate(), sg.conjugate()], [-sg, cg]])
        T[k:k + 2, k:] = G @ T[k:k + 2, k:]
        T[:k + 2, k:k + 2] = T[:k + 2, k:k + 2] @ G.conj().T
        Z[:, k:k + 2] = Z[:, k:k + 2] @ G.conj().T
        T[k + 1, k] = 0.0
    return T, Z


class FrequencyResponse:
    """Cheap evaluation of ``G(jw)`` from a complex Schur form of ``A``, computed once.

    ``A = Z T Z^H`` with ``T`` upper triangular, so ``G(jw) = C Z (jwI - T)^{-1} Z^H B + D``
    costs one triangular solve per frequency (``O(n^2 m)``) instead of an LU.

    Parameters
    ----------
    sys
        The realization.
    """

    def __init__(self, sys: SS) -> None:
        from scipy.linalg.lapack import ztrtrs  # deferred: keeps `import admittance` light

        self._trtrs = ztrtrs
        A, B, C, D = sys
        self.sys = sys
        self.n = A.shape[0]
        self.D = D.astype(complex)
        self._dnorm = float(np.linalg.norm(D))
        if self.n:
            Tc, Zc = complex_schur(A)
            self.poles = np.diag(Tc).copy()
            self._negT = np.ascontiguousarray(-Tc)
            self._B = np.asfortranarray(Zc.conj().T @ B)
            self._C = C @ Zc
            self._cnorm = float(np.linalg.norm(self._C))
            self._diag = np.arange(self.n)
        else:
            self.poles = np.zeros(0, dtype=complex)

    def __call__(self, w: float) -> NDArray[np.complex128]:
        """``G(jw)``; ``w = inf`` gives ``D``; ``nan`` entries if ``jw`` is exactly a pole."""
        if self.n == 0 or math.isinf(w):
            return self.D
        X = self._solve(w)
        return self.D + (self._C @ X if X is not None else np.nan)

    def evaluate(self, w: float) -> tuple[NDArray[np.complex128], float]:
        """``G(jw)`` and an estimate of its absolute rounding error (spectral norm)."""
        if self.n == 0 or math.isinf(w):
            return self.D, _EPS * self._dnorm
        X = self._solve(w)
        if X is None:
            return np.full(self.D.shape, np.nan + 0j), math.inf
        err = 8.0 * (self.n + 1) * _EPS * (self._cnorm * float(np.linalg.norm(X)) + self._dnorm)
        return self._C @ X + self.D, err

    def _solve(self, w: float) -> NDArray[np.complex128] | None:
        M = self._negT.copy()
        M[self._diag, self._diag] += 1j * w
        X, info = self._trtrs(M, self._B)
        return X if info == 0 else None


_BAND: dict[int, tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]] = {}
_HESS_LWORK: dict[int, tuple[int, int]] = {}


def _band_indices(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """Rows and columns of the Hessenberg pattern of order ``n`` and their rows in band storage (cached)."""
    idx = _BAND.get(n)
    if idx is None:
        rows, cols = np.triu_indices(n, -1)
        idx = _BAND[n] = (rows, cols, n + rows - cols)  # 1 + ku + i - j with ku = n - 1
    return idx


def hessenberg_band(A: Matrix) -> tuple[NDArray[np.complex128], int, Matrix]:
    """``-H`` in LAPACK band storage for ``zgbsv`` (``kl = 1``, ``ku = n - 1``), ``ku`` and ``Q``: ``A = Q H Q^T``.

    LAPACK directly, workspace sizes cached per order (``scipy.linalg.hessenberg``
    queries them and checks its input on every call: a third of the set-up at ``n = 10``).
    The band has ``kl`` extra rows for the LU's fill-in; the entries of ``H`` below its
    subdiagonal hold the reflectors and are not read.

    Parameters
    ----------
    A : (n, n) array
        The matrix.
    """
    import scipy.linalg as sla  # deferred: keeps `import admittance` light
    from scipy.linalg.lapack import dgehrd, dorghr

    n = A.shape[0]
    lw = _HESS_LWORK.get(n)
    if lw is None:
        from scipy.linalg.lapack import dgehrd_lwork, dorghr_lwork

        w1, i1 = dgehrd_lwork(n)
        w2, i2 = dorghr_lwork(n)
        lw = _HESS_LWORK[n] = (max(int(w1.real) if i1 == 0 else n, n, 1),
                               max(int(w2.real) if i2 == 0 else n, n, 1))
    if n <= 1:
        H, Q = A, np.ones((n, n))
    else:
        H, tau, info = dgehrd(A, lwork=lw[0])
        if info == 0:
            Q, info = dorghr(H, tau, lwork=lw[1])
        if info != 0:  # an illegal argument: not expected; the general routine decides
            H, Q = sla.hessenberg(A, calc_q=True, check_finite=False)
    ku = max(n - 1, 0)
    rows, cols, brow = _band_indices(n)
    band = np.zeros((2 + ku + 1, n), dtype=complex)
    band[brow, cols] = -H[rows, cols]
    return band, ku, Q


def band_resolvent(band: NDArray[np.complex128], ku: int, w: float, B: NDArray[np.complex128],
                   C: Matrix) -> NDArray[np.complex128]:
    """``C (jwI - H)^{-1} B`` from ``-H`` in the band storage of :func:`hessenberg_band` (one banded LU).

    ``nan`` entries if ``jwI - H`` is exactly singular.

    Parameters
    ----------
    band : array
        ``-H`` in LAPACK band storage (:func:`hessenberg_band`).
    ku : int
        Its number of superdiagonals.
    w : float
        Frequency [rad/s], finite.
    B : array
        Input matrix in the Hessenberg coordinates (complex, Fortran order).
    C : array
        Output matrix in the Hessenberg coordinates.
    """
    from scipy.linalg.lapack import zgbsv

    ab = band.copy()
    ab[1 + ku] += 1j * w
    X, info = zgbsv(1, ku, ab, B, overwrite_ab=1)[2:4]
    return C @ X if info == 0 else np.full((C.shape[0], B.shape[1]), np.nan, dtype=complex)


class HessenbergResponse:
    """Evaluation of ``G(jw)`` from a Hessenberg form of ``A``: cheaper to set up than :class:`FrequencyResponse`.

    ``A = Q H Q^T`` with ``H`` upper Hessenberg (orthogonal, backward stable), so
    ``G(jw) = C Q (jwI - H)^{-1} Q^T B + D`` costs one banded LU with partial pivoting
    (one subdiagonal: ``O(n^2)`` per frequency, growth at most ``n``). Setting up costs a
    Hessenberg reduction and the eigenvalues of ``A`` (no Schur vectors, no complex
    rotations): about half of a complex Schur form at ``n = 100``. Used by the
    H-infinity norm, which needs only values and poles.

    Parameters
    ----------
    sys
        The realization.
    """

    def __init__(self, sys: SS) -> None:
        import scipy.linalg as sla  # deferred: keeps `import admittance` light
        from scipy.linalg.lapack import dgeev

        A, B, C, D = sys
        self.sys = sys
        self.n = n = A.shape[0]
        self.D = D.astype(complex)
        if n == 0:
            self.poles = np.zeros(0, dtype=complex)
            return
        wr, wi, _, _, info = dgeev(A, compute_vl=0, compute_vr=0)
        if info != 0:
            self.poles = sla.eigvals(A, check_finite=False)
        else:
            self.poles = wr + 1j * wi
        self._band: NDArray[np.complex128] | None = None  # the Hessenberg form, at the first evaluation

    def _setup(self) -> NDArray[np.complex128]:
        """Hessenberg form of ``A`` in LAPACK band storage, ``Q^T B`` and ``C Q``.

        Deferred to the first evaluation: the H-infinity norm of a small system often needs none
        (its batches of frequencies are evaluated from ``A`` directly).
        """
        A, B, C, _ = self.sys
        self._band, self._ku, Q = hessenberg_band(A)
        self._B = np.asfortranarray((Q.T @ B).astype(complex))
        self._C = C @ Q
        return self._band

    def __call__(self, w: float) -> NDArray[np.complex128]:
        """``G(jw)``; ``w = inf`` gives ``D``; ``nan`` entries if ``jw I - A`` is exactly singular."""
        if self.n == 0 or math.isinf(w):
            return self.D
        band = self._setup() if self._band is None else self._band
        return self.D + band_resolvent(band, self._ku, w, self._B, self._C)


class ResolventFamily:
    """``C (jwI - A)^{-1} B + D`` for many input matrices ``B`` and frequencies, ``(A, C)`` fixed.

    The family ``T(jw; phi)`` of the feed-forward design (14) shares ``(A, C)`` and
    changes ``B`` with the gains; its fine-grid screens evaluate hundreds of
    frequencies per iterate. Set up once:

    * modal, when ``A = V diag(l) V^{-1}`` with ``cond(V) <= MODAL_COND_MAX``:
      ``(C V) diag(1 / (jw - l)) (V^{-1} B)``, all frequencies in one product;
    * else from a Hessenberg form ``A = Q H Q^T``, one banded LU of ``jwI - H``
      per frequency (``O(n^2)``, as :class:`HessenbergResponse`).

    Parameters
    ----------
    A : (n, n) array
        State matrix.
    C : (p, n) array
        Output matrix.
    """

    def __init__(self, A: Matrix, C: Matrix) -> None:
        self.n = n = A.shape[0]
        self._modal = False
        if n:
            lam, V = np.linalg.eig(A)
            sv = np.linalg.svd(V, compute_uv=False)
            if sv[-1] > 0 and sv[0] / sv[-1] <= MODAL_COND_MAX:
                self._modal, self._lam, self._CV, self._Vinv = True, lam, C @ V, np.linalg.inv(V)
                return
        self._band, self._ku, Q = hessenberg_band(A)
        self._Qt, self._C = Q.T, C @ Q

    def values(self, B: Matrix, D: Matrix, w: ArrayLike) -> NDArray[np.complex128]:
        """``C (jwI - A)^{-1} B + D`` at the frequencies ``w``: ``(len(w), p, m)`` (``inf`` gives ``D``).

        Parameters
        ----------
        B : (n, m) array
            Input matrix.
        D : (p, m) array
            Feed-through.
        w : array_like
            Frequencies [rad/s].
        """
        ws = np.asarray(w, dtype=float).ravel()
        out = np.empty((ws.size,) + D.shape, dtype=complex)
        fin = np.isfinite(ws)
        out[~fin] = D
        if self.n == 0:
            out[fin] = D
            return out
        if self._modal:
            R = 1.0 / (1j * ws[fin, None] - self._lam[None, :])  # (k, n)
            VB = self._Vinv @ B
            out[fin] = np.einsum("pn,kn,nm->kpm", self._CV, R, VB, optimize=True) + D
            return out
        Bq = np.asfortranarray((self._Qt @ B).astype(complex))
        for k in np.flatnonzero(fin):
            out[k] = D + band_resolvent(self._band, self._ku, ws[k], Bq, self._C)
        return out
