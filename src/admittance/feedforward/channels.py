"""The lifted realization of (15): fixed ``(A, C)``, the gains ``theta = (F_d, F_w2)`` in ``(B, D)`` only.

:func:`lift` builds the channels ``z1`` and ``z2`` (:class:`Channel`) reduced to
their observable parts; :func:`whitening` rescales the gains by their effect on
the maps; :func:`kyp_channel` balances and truncates a channel for the KYP
program. :func:`dc_null`, :class:`SplitChannel` and :func:`passivity_channel`
handle the structural zero ``T_z2w2(0) = 0`` of a velocity admittance. The
frequency helpers (:func:`frequency_grid`, :func:`local_extrema`,
:func:`distinct`, :func:`gain_curve`, :func:`hermitian_min_curve`) evaluate a
channel on the imaginary axis. See :mod:`admittance.feedforward` for the derivation.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .._lti import SS, frequency_response, output_resolvent
from .._response import ResolventFamily
from ..problem import AdmittanceProblem
from ..tolerances import DC_NULL_TOL, FREQUENCY_MERGE_RTOL, KYP_TRUNCATION, WHITENING_RANK_TOL
from ..tolerances import STAIRCASE_RANK_TOL as RANK_TOL

__all__ = ["RANK_TOL", "KYP_TRUNCATION", "Channel", "lift", "observable_channel", "psd_sqrt", "kyp_channel", "whitening",
           "theta_to_gains", "dc_null", "SplitChannel", "passivity_channel", "frequency_grid", "local_extrema",
           "distinct", "gain_at", "gain_curve", "hermitian_min_curve"]

Matrix = NDArray[np.float64]
#: Order from which the fine-grid screens evaluate a channel through :class:`~admittance._response.ResolventFamily`
#: (set up once per channel) rather than by dense LUs per call (cheaper below it, where call overheads dominate).
HESSENBERG_MIN_ORDER = 24


@dataclass(frozen=True)
class Channel:
    """``C (sI - A)^{-1} (B0 + sum_i phi_i Bt[i]) + D0 + sum_i phi_i Dt[i]`` with ``(C, A)`` observable."""

    A: Matrix
    C: Matrix
    B0: Matrix
    Bt: NDArray[np.float64]  # (p, N, q2)
    D0: Matrix
    Dt: NDArray[np.float64]  # (p, r, q2)

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def reparametrize(self, M: Matrix) -> "Channel":
        """The same channel in new variables ``theta = M phi``."""
        return Channel(self.A, self.C, self.B0, np.einsum("pi,pjk->ijk", M, self.Bt), self.D0,
                        np.einsum("pi,pjk->ijk", M, self.Dt))

    def response(self, w: float) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """``(M0, Mt)`` with ``T(j w; phi) = M0 + sum_i phi_i Mt[i]`` (``w = inf``: the feed-through)."""
        if np.isinf(w):
            return self.D0.astype(complex), self.Dt.astype(complex)
        CX = output_resolvent(self.A, self.C, w)
        p, N, q = self.Bt.shape
        Bm = self._bt_columns  # (N, p q): one product for all the variables
        Mt = (CX.real @ Bm + 1j * (CX.imag @ Bm)).reshape(-1, p, q).transpose(1, 0, 2)
        return CX @ self.B0 + self.D0, Mt + self.Dt

    @functools.cached_property
    def _bt_columns(self) -> Matrix:
        p, N, q = self.Bt.shape
        return np.ascontiguousarray(self.Bt.transpose(1, 0, 2).reshape(N, p * q))

    def values(self, ws: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray[np.complex128]:
        """``T(j w; phi)`` at the finite frequencies ``ws``: an array ``(len(ws), r, q)``."""
        B = self.B0 + np.tensordot(phi, self.Bt, 1)
        D = self.D0 + np.tensordot(phi, self.Dt, 1)
        if self.order >= HESSENBERG_MIN_ORDER:
            return self._resolvent.values(B, D, ws)
        return frequency_response(SS(self.A, B, self.C, D), ws)

    @functools.cached_property
    def _resolvent(self) -> ResolventFamily:
        return ResolventFamily(self.A, self.C)


def lift(problem: AdmittanceProblem, F: Matrix) -> tuple[Channel, Channel]:
    """Channels ``z1`` and ``z2`` of the lifted realization, variables ``theta = [vec(Fd); vec(Fw2)]``.

    ``vec`` stacks columns (Fortran order), as in ``vec(F_d c) = (c^T kron I_m) vec(F_d)``.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The stabilizing state-feedback gain (13).
    """
    P, Dm = problem.plant, problem.desired
    n, m, q2, q3, nd = P.n, P.m, P.q2, P.q3, problem.nd
    Af, Cf = P.A + P.B3 @ F, P.C1 + P.D13 @ F
    nz = nd * m
    N = n + nd + q2 * nz
    p = nz + m * q2
    A = np.zeros((N, N))
    A[:n, :n] = Af
    A[n:n + nd, n:n + nd] = Dm.Ad
    C1 = np.zeros((q3, N))
    C1[:, :n] = Cf
    C1[:, n:n + nd] = -problem.C1d  # (9'): z1 = C1 x - C1d x_d + D13 u
    C2 = np.zeros((q2, N))
    C2[:, :n] = P.Cd
    AdTm = np.kron(Dm.Ad.T, np.eye(m))
    for j in range(q2):
        K = np.kron(Dm.Bd[:, j][None, :], np.eye(m))
        zj = slice(n + nd + j * nz, n + nd + (j + 1) * nz)
        A[:n, zj] = P.B3 @ K
        A[zj, zj] = AdTm
        C1[:, zj] = P.D13 @ K
    B0 = np.zeros((N, q2))
    B0[:n] = P.B2
    B0[n:n + nd] = Dm.Bd
    Bt = np.zeros((p, N, q2))
    Dt = np.zeros((p, q3, q2))
    for i in range(nz):
        for j in range(q2):
            Bt[i, n + nd + j * nz + i, j] = 1.0
    for r in range(m):
        for j in range(q2):
            i = nz + r + m * j
            Bt[i, :n, j] = P.B3[:, r]
            Dt[i, :, j] = P.D13[:, r]
    ch1 = _reduce(A, C1, B0, Bt, np.zeros((q3, q2)), Dt)
    ch2 = _reduce(A, C2, B0, Bt, np.zeros((q2, q2)), np.zeros((p, q2, q2)))
    return ch1, ch2


def _observable_basis(A: Matrix, C: Matrix) -> Matrix:
    """Orthonormal basis of the observable subspace of ``(C, A)`` (block Krylov staircase on ``A^T``)."""
    N = A.shape[0]
    scale = max(_norm2_estimate(A), np.finfo(float).tiny)
    cn = float(np.linalg.norm(C, 2))
    U = np.zeros((N, 0))
    if cn == 0.0:
        return U
    W = C.T / cn
    while U.shape[1] < N:
        for _ in range(2):  # classical Gram-Schmidt, twice
            W = W - U @ (U.T @ W)
        u, s, _ = np.linalg.svd(W, full_matrices=False)
        k = int(np.sum(s > RANK_TOL))
        if k == 0:
            break
        Un = u[:, :k]
        U = np.hstack([U, Un])
        W = A.T @ Un / scale
    return U


def _balanced_observable_basis(A: Matrix, C: Matrix) -> Matrix:
    """:func:`_observable_basis`, also computed after a diagonal balancing of ``A``; the larger one is returned.

    The staircase decides rank relative to ``||A||``; a slow subsystem coupled
    through entries many decades below it (an inertia of ``1e-6`` makes ``A``
    ``1e7`` while the desired model's states move at ``1``) falls below that
    after two Krylov steps and would be dropped as unobservable. In the
    coordinates of :func:`scipy.linalg.matrix_balance` (a diagonal similarity
    ``D``, powers of 2, exact) the couplings are comparable; the subspace found
    there is mapped back by ``D^{-1}`` (the observable subspace of ``(C D, D^{-1} A D)``
    is ``D^{-1}`` times that of ``(C, A)``) and made orthonormal. Where the plain
    staircase finds the whole space or balancing finds no more, its basis is kept.
    """
    from scipy.linalg import matrix_balance

    U = _observable_basis(A, C)
    if U.shape[1] == A.shape[0] or not np.all(np.isfinite(A)):
        return U
    _, (d, _) = matrix_balance(A, permute=False, separate=True)
    Ub = _observable_basis(A * d[None, :] / d[:, None], C * d[None, :])
    if Ub.shape[1] <= U.shape[1]:
        return U
    return np.linalg.qr(Ub / d[:, None])[0]


def _norm2_estimate(A: Matrix, steps: int = 60) -> float:
    """``||A||_2`` within a fraction of a percent, by power iteration on ``A^T A`` (a scale, not a verdict).

    The lifted realization of a 7-joint arm has hundreds of states; its exact
    2-norm (an SVD) cost more than the whole staircase it scales. The estimate
    is the larger of the power iterate (from below) and the largest column norm.
    """
    if A.size == 0:
        return 0.0
    x = np.linspace(1.0, 2.0, A.shape[1])
    x /= np.linalg.norm(x)
    est = 0.0
    for _ in range(steps):
        x = A.T @ (A @ x)
        nx = float(np.linalg.norm(x))
        if nx == 0.0:
            break
        prev, est = est, np.sqrt(nx)
        x /= nx
        if abs(est - prev) <= 1e-6 * est:
            break
    return max(est, float(np.linalg.norm(A, axis=0).max()))


def _reduce(A: Matrix, C: Matrix, B0: Matrix, Bt: NDArray[np.float64], D0: Matrix,
            Dt: NDArray[np.float64]) -> Channel:
    """Observable part of ``(C, A)`` in orthonormal coordinates: the same transfer matrix for every ``phi``."""
    U = _balanced_observable_basis(A, C)
    return Channel(U.T @ A @ U, C @ U, U.T @ B0, U.T @ Bt, D0, Dt)


def observable_channel(A: Matrix, C: Matrix, B0: Matrix, Bt: NDArray[np.float64], D0: Matrix,
                       Dt: NDArray[np.float64]) -> Channel:
    """The channel ``C (sI - A)^{-1} (B0 + sum_i phi_i Bt[i]) + D0 + sum_i phi_i Dt[i]`` reduced to its observable part.

    Parameters
    ----------
    A, C : array
        State and output matrices.
    B0, Bt : array
        Input matrix and its variable parts ``(p, N, q2)``.
    D0, Dt : array
        Feed-through and its variable parts ``(p, r, q2)``.
    """
    return _reduce(A, C, B0, Bt, D0, Dt)


def psd_sqrt(W: Matrix) -> Matrix:
    """A factor ``L`` with ``W = L L^T`` for a symmetric positive semidefinite ``W`` (eigenvalues clipped at 0).

    Parameters
    ----------
    W : (k, k) array
        Symmetric positive semidefinite matrix.
    """
    ev, V = np.linalg.eigh((W + W.T) / 2)
    return V * np.sqrt(np.maximum(ev, 0.0))


def _gramians(ch: Channel) -> tuple[Matrix, Matrix]:
    """Controllability Gramian of the whole input family ``[B0, Bt_1, ..., Bt_p]`` and observability Gramian."""
    Bs = np.hstack([ch.B0, *ch.Bt])
    Wc = sla.solve_continuous_lyapunov(ch.A, -Bs @ Bs.T)
    Wo = sla.solve_continuous_lyapunov(ch.A.T, -ch.C.T @ ch.C)
    return Wc, Wo


def kyp_channel(ch: Channel) -> Channel:
    """The channel for the KYP program: balanced coordinates of the input family, negligible states dropped.

    The realization is balanced for the stacked inputs ``[B0, Bt_1, ..., Bt_p]``
    (``T(phi) = C (sI - A)^{-1} [B0, Bt] [I; phi kron I] + D(phi)``), so the KYP
    variables are well scaled; states with Hankel singular value below
    ``KYP_TRUNCATION`` times the largest are dropped, which changes ``T(phi)`` by
    at most ``2 sum(dropped) sqrt(1 + |phi|^2)`` in the H-infinity norm
    (balanced truncation). Such directions are observable or controllable in
    exact arithmetic but so weakly that the KYP variables are unbounded along
    them and the interior-point solver fails. Only the KYP solve uses this
    channel: the gains are verified, and the lower bound computed, on the exact one.

    Parameters
    ----------
    ch : Channel
        The exact channel.
    """
    if ch.order == 0:
        return ch
    Wc, Wo = _gramians(ch)
    Lc, Lo = psd_sqrt(Wc), psd_sqrt(Wo)
    U, sv, Vt = np.linalg.svd(Lo.T @ Lc)
    r = int(np.sum(sv > KYP_TRUNCATION * sv[0])) if sv[0] > 0 else 0
    S = 1.0 / np.sqrt(sv[:r])
    T = (S[:, None] * U[:, :r].T) @ Lo.T  # z = T x
    Ti = Lc @ Vt[:r].T * S                 # x = Ti z
    return Channel(T @ ch.A @ Ti, ch.C @ Ti, T @ ch.B0, np.einsum("ij,pjk->pik", T, ch.Bt), ch.D0, ch.Dt)


def whitening(ch1: Channel, ch2: Channel) -> Matrix:
    """``M`` with ``theta = M phi``: the directions that change ``T_z1w2`` or ``T_z2w2``, whitened.

    The sensitivity of channel ``j`` to ``theta_i`` is measured by
    ``[Wo^{1/2} Bt_i; Dt_i]`` (``||C (sI-A)^{-1} b||_2 = ||Wo^{1/2} b||``). Directions
    of ``theta`` that change neither map (gains on uncontrollable modes of
    ``(Ad, Bd)``) are dropped; the others are scaled so that a unit step of ``phi``
    is a unit change of the weighted input data, which keeps the programs well
    conditioned whatever the size of the gains.

    Parameters
    ----------
    ch1, ch2 : Channel
        The channels ``z1`` and ``z2`` in the variables ``theta``.
    """
    p = ch1.Bt.shape[0]
    R1 = psd_sqrt(_gramians(ch1)[1]).T
    R2 = psd_sqrt(_gramians(ch2)[1]).T
    S1 = np.hstack([np.einsum("ij,pjk->pik", R1, ch1.Bt).reshape(p, -1), ch1.Dt.reshape(p, -1)]).T
    S2 = np.einsum("ij,pjk->pik", R2, ch2.Bt).reshape(p, -1).T
    blocks = [S / np.linalg.norm(S) for S in (S1, S2) if np.linalg.norm(S) > 0]
    if not blocks:
        return np.zeros((p, 0))
    _, s, Vt = np.linalg.svd(np.vstack(blocks), full_matrices=False)
    k = int(np.sum(s > WHITENING_RANK_TOL * s[0]))
    return Vt[:k].T / s[:k]


def theta_to_gains(theta: NDArray[np.float64], n: int, m: int, q2: int) -> tuple[Matrix, Matrix]:
    """``(Fd, Fw2)`` from ``theta = [vec(Fd); vec(Fw2)]`` (columns stacked, Fortran order).

    Parameters
    ----------
    theta : array
        ``[vec(Fd); vec(Fw2)]``.
    n : int
        Columns of ``Fd`` (desired-model states).
    m : int
        Rows of both gains (inputs ``u``).
    q2 : int
        Columns of ``Fw2`` (interaction inputs).
    """
    Fd = theta[: n * m].reshape((m, n), order="F")
    Fw2 = theta[n * m:].reshape((m, q2), order="F")
    return Fd, Fw2


def dc_null(ch2: Channel) -> Matrix | None:
    """Orthonormal ``U`` with ``(T(0) + T(0)^T) U = 0`` for every gain, or ``None``.

    The velocity admittance of a mechanical joint vanishes at DC whatever the
    feed-forward: ``T_z2w2(0) = 0``. The test is relative to the size of the
    Hermitian part elsewhere on the axis.

    Parameters
    ----------
    ch2 : Channel
        The ``z2`` channel.
    """
    M0, Mt = ch2.response(0.0)
    H = np.vstack([(M0 + M0.T).real] + [(M + M.T).real for M in Mt])
    ref = 0.0
    for w in frequency_grid(ch2, ch2, 9):
        N0, Nt = ch2.response(w)
        ref = max(ref, float(np.abs(N0 + N0.conj().T).max()),
                  float(np.abs(Nt + np.conj(np.swapaxes(Nt, 1, 2))).max(initial=0.0)))
    if ref == 0.0:
        return None
    # Rounding in -C A^{-1} B scales with its factors, not with the result (dense coordinates: 1e-10 of them).
    AiB = np.linalg.solve(ch2.A, np.concatenate([ch2.B0[None], ch2.Bt]).transpose(1, 0, 2).reshape(ch2.order, -1))
    ref = max(ref, float(np.linalg.norm(ch2.C, 2) * np.abs(AiB).max(initial=0.0)))
    _, s, Vt = np.linalg.svd(H)
    U = Vt[int(np.sum(s > DC_NULL_TOL * ref)):].T
    return U if U.shape[1] else None


@dataclass(frozen=True)
class SplitChannel:
    """``T_z2w2`` for the passivity constraints: below ``wc`` through ``-wc^2 S(s)``, above it ``T`` itself.

    With ``T(s) = T(0) + s G1 + s^2 S(s)``, ``G1 = -C A^{-2} B``,
    ``S(s) = C A^{-2} (sI - A)^{-1} B``: if ``T(0) + T(0)^T = 0`` for every gain
    (the velocity admittance vanishes at DC) and ``G1`` is symmetric (an equality
    of :func:`dc_blocks`), then ``T + T^H = -omega^2 (S + S^H)`` exactly. Below
    the crossover ``wc`` (the geometric mean of the pole magnitudes) the
    constraint is imposed on ``-(wc^2) S``: near DC the terms of ``T + T^H`` are of
    order one and their sum of order ``omega^2`` (the sampled constraint is then
    rounding noise, and cuts accumulate towards ``omega = 0``), while those of
    ``S + S^H`` do not cancel. Above ``wc`` the original is better conditioned
    (there ``S + S^H`` cancels to order ``omega^{-4}``). The factor ``wc^2`` makes
    the Hermitian part continuous at ``wc``.
    """

    plain: Channel
    low: Channel
    wc: float

    @property
    def A(self) -> Matrix:
        return self.plain.A

    def _pick(self, w: float) -> Channel:
        return self.low if w < self.wc else self.plain

    def response(self, w: float) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        return self._pick(w).response(w)

    def values(self, ws: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray[np.complex128]:
        ws = np.asarray(ws, dtype=float)
        out = self.plain.values(ws, phi)
        lo = ws < self.wc
        if lo.any():
            out[lo] = self.low.values(ws[lo], phi)
        return out


def passivity_channel(ch2: Channel) -> Channel | SplitChannel:
    """The channel for passivity constraints (:class:`SplitChannel`), or ``ch2`` when ``T_z2w2(0) = 0`` is not structural.

    Parameters
    ----------
    ch2 : Channel
        The ``z2`` channel.
    """
    U = dc_null(ch2)
    if U is None or U.shape[1] < ch2.C.shape[0]:
        return ch2
    mag = np.abs(np.linalg.eigvals(ch2.A))
    mag = mag[mag > 0]
    wc = float(np.sqrt(mag.min() * mag.max())) if mag.size else 1.0
    X = np.linalg.solve(ch2.A.T, np.linalg.solve(ch2.A.T, ch2.C.T)).T  # C A^{-2}
    low = Channel(ch2.A, -wc**2 * X, ch2.B0, ch2.Bt, np.zeros_like(ch2.D0), np.zeros_like(ch2.Dt))
    return SplitChannel(ch2, low, wc)


def frequency_grid(ch1: Channel | SplitChannel, ch2: Channel | SplitChannel, num: int) -> NDArray[np.float64]:
    """``num`` log-spaced frequencies from 1 % of the smallest to 100 times the largest pole magnitude.

    Parameters
    ----------
    ch1, ch2 : Channel or SplitChannel
        The channels whose poles set the range.
    num : int
        Number of frequencies.
    """
    ev = np.concatenate([np.linalg.eigvals(ch1.A), np.linalg.eigvals(ch2.A)])
    mag = np.abs(ev[np.abs(ev) > 0]) if ev.size else np.ones(1)
    if mag.size == 0:
        mag = np.ones(1)
    return np.logspace(np.log10(mag.min()) - 2, np.log10(mag.max()) + 2, num)


def local_extrema(f: Any, grid: NDArray[np.float64], maximize: bool, keep: Any) -> list[float]:
    """Grid local extrema of ``f`` (vectorized over frequencies) that pass ``keep``, refined by zooming.

    Each extremum is bracketed by its grid neighbours and refined by three rounds
    of a 17-point log-spaced sub-grid around the best point (the bracket shrinks
    eightfold per round).

    Parameters
    ----------
    f : callable
        ``w -> values``, vectorized over frequencies.
    grid : array
        Frequencies [rad/s].
    maximize : bool
        Maxima (``True``) or minima.
    keep : callable
        ``value -> bool``: which extrema to refine and return.
    """
    vals = f(grid)
    sgn = 1.0 if maximize else -1.0
    out = []
    for i in range(len(grid)):
        left = vals[i - 1] if i > 0 else -np.inf * sgn
        right = vals[i + 1] if i + 1 < len(grid) else -np.inf * sgn
        if not (sgn * vals[i] >= sgn * left and sgn * vals[i] >= sgn * right and keep(vals[i])):
            continue
        lo, hi = np.log(grid[max(i - 1, 0)]), np.log(grid[min(i + 1, len(grid) - 1)])
        best = np.log(grid[i])
        for _ in range(3):
            u = np.linspace(lo, hi, 17)
            v = sgn * f(np.exp(u))
            k = int(np.argmax(v))
            best = u[k]
            step = u[1] - u[0]
            lo, hi = u[max(k - 1, 0)], u[min(k + 1, 16)]
            if step == 0:
                break
        out.append(float(np.exp(best)))
    return out


def distinct(freqs: list[float], rtol: float = FREQUENCY_MERGE_RTOL) -> list[float]:
    """Sorted nonnegative frequencies (``inf`` allowed), merging those equal to ``rtol``.

    Parameters
    ----------
    freqs : list of float
        Frequencies [rad/s].
    rtol : float
        Relative distance below which two frequencies are merged.
    """
    out: list[float] = []
    for w in sorted(abs(float(w)) for w in freqs if not np.isnan(w)):
        if not out or (np.isinf(w) and not np.isinf(out[-1])) or w - out[-1] > rtol * w:
            out.append(w)
    return out


def gain_curve(ch: Channel | SplitChannel, phi: NDArray[np.float64]) -> Any:
    """``w -> sigma_max(T(j w))``, vectorized.

    Parameters
    ----------
    ch : Channel or SplitChannel
        The channel.
    phi : array
        Whitened gains.
    """
    return lambda ws: np.linalg.svd(ch.values(ws, phi), compute_uv=False)[:, 0]


def gain_at(ch: Channel, phi: NDArray[np.float64], w: float) -> float:
    """``sigma_max(T(j w; phi))`` at one frequency, ``w = inf`` included.

    Parameters
    ----------
    ch : Channel
        The channel.
    phi : array
        Whitened gains.
    w : float
        Frequency [rad/s], ``0`` and ``inf`` allowed.
    """
    M0, Mt = ch.response(w)
    return float(np.linalg.svd(M0 + np.tensordot(phi, Mt, 1), compute_uv=False)[0])


def hermitian_min_curve(ch: Channel | SplitChannel, phi: NDArray[np.float64]) -> Any:
    """``w -> lambda_min(T(j w) + T(j w)^H)``, vectorized.

    Parameters
    ----------
    ch : Channel or SplitChannel
        The channel.
    phi : array
        Whitened gains.
    """
    def f(ws: NDArray[np.float64]) -> NDArray[np.float64]:
        T = ch.values(ws, phi)
        return np.linalg.eigvalsh(T + np.conj(np.swapaxes(T, 1, 2)))[:, 0]
    return f
