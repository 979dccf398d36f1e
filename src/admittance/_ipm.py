"""A dense primal-dual interior-point method for cone programs with few variables and many dense rows.

The frequency-sampled programs of the feed-forward design (14) of a coupled robot
have about a hundred variables (the gains) and thousands of rows, every row
depending on every variable: the passivity LMIs ``T_z2w2 + T_z2w2^H >= 0`` and the
norm constraints at each sampled frequency. A sparse KKT factorization (Clarabel)
gains nothing from sparsity there and spends most of its time on fill-in; the
normal equations ``G^T W^{-1} W^{-T} G dx = r`` of a primal-dual method are a
dense ``n x n`` system whose assembly is one matrix product, and every cone's
scaling is a batched small-matrix computation. This module is that method,
called by :func:`admittance._conic.conic_solve` for programs of this shape, with
Clarabel as the fallback for everything it does not solve (it stops with
``"solver_error"`` instead of deciding infeasibility).

The program is ``min c^T x`` subject to ``s = F0 + Fx x`` in a product of cones
(zero, nonnegative orthant, second-order, PSD in Clarabel's ``svec`` order), as
in :mod:`admittance._conic`; its dual is ``max -F0^T z`` subject to
``Fx^T z = c``, ``z`` in the dual cone. The method (Vandenberghe, *The CVXOPT
linear and quadratic cone program solvers*, 2010, sections 3-5, and Nesterov and
Todd, 1997) is the infeasible-start path-following method with Nesterov-Todd
scaling ``W``, ``W z = W^{-T} s = lambda``, and Mehrotra's predictor-corrector:

* the equality rows are eliminated first (``x = x0 + N y`` on their null space);
* per iteration, ``G_hat = W^{-T} G`` (``G = -Fx`` on the cone rows), the normal
  matrix ``H = G_hat^T G_hat`` by one product, its Cholesky factorization with
  iterative refinement (with the exact operator near the optimum), two solves
  (affine and combined directions);
* separate primal and dual step lengths, 0.99 of the largest feasible steps;
* PSD cones whose data are real embeddings of Hermitian matrices (the blocks of
  (14) at finite frequencies) computed in complex arithmetic (:class:`_HPSD`).

A solution is returned as ``"optimal"`` when the relative primal and dual
residuals, the complementarity and the objectives' gap of the reduced program
meet the tolerance, as ``"optimal_inaccurate"`` when the iteration stalled in
rounding after reaching :data:`~admittance.tolerances.IPM_INACCURATE_TOL`;
anything else is ``"solver_error"`` (and Clarabel answers instead).
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .tolerances import IPM_INACCURATE_TOL as INACCURATE_TOL

__all__ = ["DenseCones", "dense_solve", "DENSE_MAX_VARS", "DENSE_MIN_ROWS_PER_VAR", "DENSE_MIN_DENSITY", "INACCURATE_TOL"]

Array = NDArray[np.float64]

#: Largest number of variables for which the dense normal equations are used (an ``n x n`` Cholesky per
#: iteration, and ``G_hat`` of ``rows x n`` held in memory).
DENSE_MAX_VARS = 600
#: The dense method is chosen when there are at least this many cone rows per variable: below it, the
#: program is sparse-shaped (a KYP program's matrix variables) and Clarabel's sparse KKT system is the right tool.
DENSE_MIN_ROWS_PER_VAR = 8
#: ... and the constraint matrix at least this dense (a sampled program's rows depend on every gain).
DENSE_MIN_DENSITY = 0.3
#: Fraction of the largest feasible step taken (keeps the iterates interior).
_STEP = 0.99
#: Most iterations before giving up (Clarabel then decides).
_MAX_ITER = 80
#: Iterations without a better iterate after which an iteration that has reached :data:`INACCURATE_TOL` stops:
#: past that point rounding only degrades the dual residual (the sampled programs of (14) lost 10 to 15
#: iterations each that way).
_STALL_ITER = 3
#: Largest order of the cones' matrices whose scaled columns are formed by one Kronecker product per cone
#: (fewer, larger matrix products; above it the ``k^4`` Kronecker matrix costs more than two ``k^3`` products).
KRON_MAX_ORDER = 10
#: Iterative-refinement steps per solve of the normal equations (their condition number grows as 1 / mu).
_REFINE = 3
#: Iterates this close to optimal (relative residuals and gap) refine their Newton systems with the exact operator.
_PRECISE_BELOW = 1e-5
_LOG = logging.getLogger(__name__)



@dataclass(frozen=True)
class DenseCones:
    """The cone rows of a program in order: ``kinds[i]`` is ``"eq"``, ``"nonneg"``, ``"soc"`` or ``"psd"``,
    ``sizes[i]`` its number of rows (``k (k + 1) / 2`` for a ``k x k`` PSD cone) and ``orders[i]`` the ``k``."""

    kinds: tuple[str, ...]
    sizes: tuple[int, ...]
    orders: tuple[int, ...]


def _svec_index(k: int) -> tuple[NDArray[np.intp], NDArray[np.intp], Array]:
    """Clarabel's ``svec`` order (upper triangle by columns, off-diagonals times ``sqrt(2)``)."""
    from ._conic import _triu

    return _triu(k)


class _Nonneg:
    """The nonnegative orthant of dimension ``d``: ``W = diag(w)``, ``w = sqrt(s / z)``."""

    #: ``G_hat^T G_hat = sum_g gram_weight X_g X_g^T`` over the groups' :meth:`scaled` columns.
    gram_weight = 1.0

    def __init__(self, rows: NDArray[np.intp]) -> None:
        self.rows, self.nu = rows, rows.size

    def unit(self) -> Array:
        return np.ones(self.rows.size)

    def scale(self, s: Array, z: Array) -> Array:
        self.w = np.sqrt(s / z)
        return np.sqrt(s * z)

    def winv_t(self, v: Array) -> Array:  # W^{-T} on vectors (d,) or column blocks (d, n)
        return v / (self.w[:, None] if v.ndim == 2 else self.w)

    def prepare(self, G: Array) -> None:
        self.G = G

    def scaled(self) -> Array:
        """``(W^{-T} G)^T``: the scaled constraint columns, ``(n, d)``."""
        return (self.G / self.w[:, None]).T

    def full(self, v: Array) -> Array:
        return v

    def packed(self, u: Array) -> Array:
        return u

    def winv(self, v: Array) -> Array:
        return v / self.w

    def w_t(self, v: Array) -> Array:
        return v * self.w

    def jordan(self, u: Array, v: Array) -> Array:
        return u * v

    def jordan_solve(self, lam: Array, r: Array) -> Array:
        return r / lam

    def step(self, lam: Array, d: Array) -> float:
        """``1 / alpha_max`` with ``lam + alpha d >= 0`` for ``alpha <= alpha_max`` (0: unbounded)."""
        return float(max(0.0, np.max(-d / lam, initial=0.0)))

    def margin(self, v: Array) -> float:
        """The smallest eigenvalue of ``v`` in the cone's Jordan algebra."""
        return float(np.min(v, initial=np.inf))


class _SOC:
    """``b`` second-order cones of dimension ``d``: ``W = beta (2 w w^T - J)`` (Nesterov-Todd)."""

    gram_weight = 1.0

    def __init__(self, rows: NDArray[np.intp]) -> None:
        self.rows, self.nu = rows, rows.shape[0]
        self.b, self.d = rows.shape

    def unit(self) -> Array:
        e = np.zeros((self.b, self.d))
        e[:, 0] = 1.0
        return e.ravel()

    @staticmethod
    def _jnorm2(v: Array) -> Array:
        return v[:, 0] ** 2 - np.einsum("ij,ij->i", v[:, 1:], v[:, 1:])

    def scale(self, s: Array, z: Array) -> Array:
        s, z = s.reshape(self.b, self.d), z.reshape(self.b, self.d)
        ss, zz = np.sqrt(self._jnorm2(s)), np.sqrt(self._jnorm2(z))
        sb, zb = s / ss[:, None], z / zz[:, None]
        gamma = np.sqrt((1.0 + np.einsum("ij,ij->i", sb, zb)) / 2.0)
        Jzb = zb.copy()
        Jzb[:, 1:] *= -1.0
        wbar = (sb + Jzb) / (2.0 * gamma[:, None])  # the NT scaling point, normalized (w^T J w = 1)
        # W = beta (2 v v^T - J) with v the Jordan square root of wbar (Vandenberghe 2010, section 4.2).
        wbar[:, 0] += 1.0
        self.wb = wbar / np.sqrt(2.0 * wbar[:, :1])
        self.Jwb = self.wb.copy()
        self.Jwb[:, 1:] *= -1.0
        self.beta = np.sqrt(ss / zz)
        return self._w(z.ravel())

    def _w(self, v: Array) -> Array:  # W v
        v = v.reshape(self.b, self.d)
        Jv = v.copy()
        Jv[:, 1:] *= -1.0
        out = self.beta[:, None] * (2.0 * self.wb * np.einsum("ij,ij->i", self.wb, v)[:, None] - Jv)
        return out.ravel()

    def winv(self, v: Array) -> Array:  # W^{-1} v = (2 J w w^T J - J) v / beta
        if v.ndim == 2:
            n = v.shape[1]
            V = v.reshape(self.b, self.d, n)
            JV = V.copy()
            JV[:, 1:, :] *= -1.0
            out = (2.0 * self.Jwb[:, :, None] * np.einsum("id,idn->in", self.Jwb, V)[:, None, :] - JV)
            return (out / self.beta[:, None, None]).reshape(self.b * self.d, n)
        V = v.reshape(self.b, self.d)
        JV = V.copy()
        JV[:, 1:] *= -1.0
        out = 2.0 * self.Jwb * np.einsum("ij,ij->i", self.Jwb, V)[:, None] - JV
        return (out / self.beta[:, None]).ravel()

    winv_t = winv  # W is symmetric

    def prepare(self, G: Array) -> None:
        self.G = G

    def scaled(self) -> Array:
        return self.winv(self.G).T

    def full(self, v: Array) -> Array:
        return v

    def packed(self, u: Array) -> Array:
        return u

    def w_t(self, v: Array) -> Array:
        return self._w(v)

    def jordan(self, u: Array, v: Array) -> Array:
        u, v = u.reshape(self.b, self.d), v.reshape(self.b, self.d)
        out = u[:, :1] * v + v[:, :1] * u
        out[:, 0] = np.einsum("ij,ij->i", u, v)
        return out.ravel()

    def jordan_solve(self, lam: Array, r: Array) -> Array:
        lam, r = lam.reshape(self.b, self.d), r.reshape(self.b, self.d)
        x0 = (lam[:, 0] * r[:, 0] - np.einsum("ij,ij->i", lam[:, 1:], r[:, 1:])) / self._jnorm2(lam)
        x = (r - x0[:, None] * lam) / lam[:, :1]
        x[:, 0] = x0
        return x.ravel()

    def step(self, lam: Array, d: Array) -> float:
        lam, d = lam.reshape(self.b, self.d), d.reshape(self.b, self.d)
        c = self._jnorm2(lam)
        bq = lam[:, 0] * d[:, 0] - np.einsum("ij,ij->i", lam[:, 1:], d[:, 1:])
        a = self._jnorm2(d)
        disc = bq * bq - a * c
        t = np.where(disc >= 0.0, (-bq + np.sqrt(np.maximum(disc, 0.0))) / c, 0.0)
        return float(max(0.0, np.max(t, initial=0.0)))

    def margin(self, v: Array) -> float:
        v = v.reshape(self.b, self.d)
        return float(np.min(v[:, 0] - np.linalg.norm(v[:, 1:], axis=1), initial=np.inf))


class _PSD:
    """``b`` PSD cones of order ``k`` (``svec`` rows): ``W^{-T}(X) = R^{-1} X R^{-T}`` (Nesterov-Todd).

    The algebra is written once on the cones' matrices: :meth:`_m` and :meth:`_v`
    convert ``svec`` rows to matrices and back and :meth:`_t` is the adjoint;
    :class:`_HPSD` swaps them for complex Hermitian ones.
    """

    _dtype: type = float

    def __init__(self, rows: NDArray[np.intp], k: int) -> None:
        self.rows, self.k, self.b = rows, k, rows.shape[0]
        self.nu = self.b * k
        self.n = k  # order of the matrices of the algebra
        self.I, self.J, self.sc = _svec_index(k)
        pos = np.empty((k, k), dtype=np.intp)
        pos[self.I, self.J] = pos[self.J, self.I] = np.arange(self.I.size)
        self.pos = pos.ravel()  # svec position of each entry of the k x k matrix
        self.fac = 1.0 / self.sc[self.pos]

    def mat(self, v: Array) -> Array:
        """``svec`` rows ``(b * kk,)`` or ``(b * kk, n)`` to matrices ``(b, k, k)`` or ``(b, n, k, k)``."""
        kk, k = self.I.size, self.k
        if v.ndim == 2:
            n = v.shape[1]
            V = v.reshape(self.b, kk, n)[:, self.pos, :] * self.fac[None, :, None]
            return V.transpose(0, 2, 1).reshape(self.b, n, k, k)
        return (v.reshape(self.b, kk)[:, self.pos] * self.fac).reshape(self.b, k, k)

    def vec(self, M: Array) -> Array:
        """Inverse of :meth:`mat` (symmetrizing)."""
        if M.ndim == 4:
            S = (M + np.swapaxes(M, -1, -2)) / 2.0
            return (S[:, :, self.I, self.J] * self.sc).transpose(0, 2, 1).reshape(-1, M.shape[1])
        S = (M + np.swapaxes(M, -1, -2)) / 2.0
        return (S[:, self.I, self.J] * self.sc).ravel()

    def _m(self, v: Array) -> NDArray[np.generic]:
        return self.mat(v)

    def _v(self, M: NDArray[np.generic]) -> Array:
        return self.vec(M)

    @staticmethod
    def _t(X: NDArray[np.generic]) -> NDArray[np.generic]:
        return np.swapaxes(X, -1, -2)

    def unit(self) -> Array:
        return self._v(np.broadcast_to(np.eye(self.n), (self.b, self.n, self.n)).astype(self._dtype))

    def scale(self, s: Array, z: Array) -> Array:
        Ls = np.linalg.cholesky(self._m(s))
        Lz = np.linalg.cholesky(self._m(z))
        U, lam, Vt = np.linalg.svd(self._t(Lz) @ Ls)
        isq = 1.0 / np.sqrt(lam)
        self.R = (Ls @ self._t(Vt)) * isq[:, None, :]
        self.Rinv = isq[:, :, None] * (self._t(U) @ self._t(Lz))
        self.lam = lam
        D = np.zeros((self.b, self.n, self.n), dtype=self._dtype)
        D[:, np.arange(self.n), np.arange(self.n)] = lam
        return self._v(D)

    def _congruence(self, X: NDArray[np.generic], v: Array) -> Array:
        """``X V X^T`` (``X V X^H``) for the matrices ``V`` of ``v`` (``svec`` rows in, ``svec`` rows out)."""
        if v.ndim == 2:
            return self._v(X[:, None] @ self._m(v) @ self._t(X)[:, None])
        return self._v(X @ self._m(v) @ self._t(X))

    def winv_t(self, v: Array) -> Array:
        return self._congruence(self.Rinv, v)

    def winv(self, v: Array) -> Array:
        return self._congruence(self._t(self.Rinv), v)

    def w_t(self, v: Array) -> Array:
        return self._congruence(self.R, v)

    gram_weight = 1.0

    def prepare(self, G: Array) -> None:
        Gm = self._m(G)  # (b, n, k, k), constant
        if self.n <= KRON_MAX_ORDER:
            # vec(R G R^H) = (R kron conj(R)) vec(G) (row-major): one product per cone for all the columns.
            self.Gv = np.ascontiguousarray(Gm.reshape(Gm.shape[0], Gm.shape[1], -1).transpose(0, 2, 1))
        else:
            self.Gm = Gm

    def _scaled_matrices(self) -> NDArray[np.generic]:
        """``R^{-1} G_i R^{-T}`` flattened row-major, ``(n_columns, b k^2)``."""
        R = self.Rinv
        if self.n <= KRON_MAX_ORDER:
            b, n = R.shape[0], self.n
            Kr = (R[:, :, None, :, None] * np.conj(R)[:, None, :, None, :]).reshape(b, n * n, n * n)
            Y = Kr @ self.Gv  # (b, k^2, n_columns)
            return Y.transpose(2, 0, 1).reshape(Y.shape[2], -1)
        X = R[:, None] @ self.Gm @ self._t(R)[:, None]
        return X.transpose(1, 0, 2, 3).reshape(X.shape[1], -1)

    def scaled(self) -> Array:
        """``W^{-T} G`` as full matrices, flattened to ``(n, b k^2)`` (their Frobenius products are svec ones)."""
        return self._scaled_matrices()

    def full(self, v: Array) -> Array:
        return self.mat(v).ravel()

    def packed(self, u: Array) -> Array:
        return self.vec(u.reshape(self.b, self.k, self.k))

    def jordan(self, u: Array, v: Array) -> Array:
        U, V = self._m(u), self._m(v)
        return self._v((U @ V + V @ U) / 2.0)

    def jordan_solve(self, lam: Array, r: Array) -> Array:
        # lam is diagonal (the scaled point): (L X + X L) / 2 = R  ->  X_ij = 2 R_ij / (l_i + l_j)
        l = self.lam
        return self._v(2.0 * self._m(r) / (l[:, :, None] + l[:, None, :]))

    def step(self, lam: Array, d: Array) -> float:
        isq = 1.0 / np.sqrt(self.lam)
        D = self._m(d) * isq[:, :, None] * isq[:, None, :]
        return float(max(0.0, np.max(-np.linalg.eigvalsh(D)[:, 0], initial=0.0)))

    def margin(self, v: Array) -> float:
        return float(np.min(np.linalg.eigvalsh(self._m(v))[:, 0], initial=np.inf))


class _HPSD(_PSD):
    """``b`` PSD cones of order ``k = 2 N`` holding real embeddings ``[[A, -B], [B, A]]`` of Hermitian matrices.

    The cone of such embeddings is the image of the Hermitian PSD cone of order
    ``N``, and the Nesterov-Todd scaling of two embeddings is an embedding
    (the embedding is a Jordan-algebra homomorphism), so the iteration of
    :class:`_PSD` stays in this subspace; this class computes the same steps
    with ``N x N`` complex arithmetic (half the work of ``2N x 2N`` real). Rows,
    inner products (``tr(S Z)`` of the embeddings) and the degree ``2 N b`` are
    those of the real cone.
    """

    _dtype = complex

    def __init__(self, rows: NDArray[np.intp], k: int) -> None:
        super().__init__(rows, k)
        N = self.N = self.n = k // 2
        full = self.pos.reshape(k, k)
        # A = S[:N, :N] and B = S[N:, :N] (= S[:N, N:]^T, off-diagonal entries of S) read from svec positions.
        self.pa, self.fa = full[:N, :N].ravel(), self.fac.reshape(k, k)[:N, :N].ravel()
        self.pb, self.fb = full[N:, :N].ravel(), self.fac.reshape(k, k)[N:, :N].ravel()
        # svec entry (I, J), I <= J, of the embedding of C: Re C in the diagonal blocks, -Im C above them.
        I, J = self.I, self.J
        upper_right = (I < N) & (J >= N)
        self.src = np.where(upper_right, N * N + I * N + (J - N), (I % N) * N + (J % N))
        self.sgn = np.where(upper_right, -1.0, 1.0) * self.sc

    def cmat(self, v: Array) -> NDArray[np.complex128]:
        """``svec`` rows of embeddings to the Hermitian matrices ``A + j B`` (``(b, N, N)`` or ``(b, n, N, N)``)."""
        kk, N = self.I.size, self.N
        if v.ndim == 2:
            n = v.shape[1]
            V = v.reshape(self.b, kk, n)
            C = V[:, self.pa, :] * self.fa[None, :, None] + 1j * (V[:, self.pb, :] * self.fb[None, :, None])
            return C.transpose(0, 2, 1).reshape(self.b, n, N, N)
        V = v.reshape(self.b, kk)
        return (V[:, self.pa] * self.fa + 1j * (V[:, self.pb] * self.fb)).reshape(self.b, N, N)

    def cvec(self, C: NDArray[np.complex128]) -> Array:
        """Inverse of :meth:`cmat` (the Hermitian part of ``C``)."""
        C = (C + _h(C)) / 2.0
        flat = C.reshape(C.shape[:-2] + (-1,))
        both = np.concatenate([flat.real, flat.imag], axis=-1)
        out = both[..., self.src] * self.sgn
        if C.ndim == 4:  # (b, n, N, N) -> rows (b * kk, n)
            return out.transpose(0, 2, 1).reshape(-1, C.shape[1])
        return out.ravel()

    def _m(self, v: Array) -> NDArray[np.complex128]:
        return self.cmat(v)

    def _v(self, M: NDArray[np.generic]) -> Array:
        return self.cvec(M)

    @staticmethod
    def _t(X: NDArray[np.generic]) -> NDArray[np.generic]:
        return _h(X)

    #: ``tr(S Z)`` of two embeddings is ``2 Re tr(S_c^H Z_c)``.
    gram_weight = 2.0

    def scaled(self) -> Array:
        """``R^{-1} G_i R^{-H}`` as interleaved real and imaginary parts (a view), ``(n, 2 b N^2)``."""
        X = np.ascontiguousarray(self._scaled_matrices())
        return X.view(np.float64)

    def full(self, v: Array) -> Array:
        """``v``'s matrices in the layout of :meth:`scaled`, times :attr:`gram_weight`."""
        return 2.0 * np.ascontiguousarray(self.cmat(v)).ravel().view(np.float64)

    def packed(self, u: Array) -> Array:
        return self.cvec(np.ascontiguousarray(u).view(np.complex128).reshape(self.b, self.N, self.N))


def _h(X: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Conjugate transpose of the last two axes."""
    return np.conj(np.swapaxes(X, -1, -2))


@dataclass
class _Cones:
    """The cone rows grouped by kind and size, each group's rows contiguous in the internal order."""

    groups: list[_Nonneg | _SOC | _PSD | _HPSD]
    slices: list[slice]
    perm: NDArray[np.intp]  # internal order -> row of the program (cone rows only)
    nu: int = field(init=False)

    def __post_init__(self) -> None:
        self.nu = int(sum(g.nu for g in self.groups))

    def apply(self, name: str, v: Array) -> Array:
        return np.concatenate([getattr(g, name)(v[sl]) for g, sl in zip(self.groups, self.slices)])

    def pair(self, name: str, u: Array, v: Array) -> Array:
        return np.concatenate([getattr(g, name)(u[sl], v[sl]) for g, sl in zip(self.groups, self.slices)])

    def unit(self) -> Array:
        return np.concatenate([g.unit() for g in self.groups])

    def prepare(self, G: Array) -> None:
        for g, sl in zip(self.groups, self.slices):
            g.prepare(G[sl])

    def scaled(self) -> list[Array]:
        return [g.scaled() for g in self.groups]

    def rmatvec(self, X: list[Array], v: Array) -> Array:
        """``G_hat^T v``."""
        return sum((Xg @ g.full(v[sl]) for Xg, g, sl in zip(X, self.groups, self.slices)), np.zeros(X[0].shape[0]))

    def matvec(self, X: list[Array], y: Array) -> Array:
        """``G_hat y``."""
        return np.concatenate([g.packed(y @ Xg) for Xg, g in zip(X, self.groups)])

    def step(self, lam: Array, d: Array) -> float:
        return max((g.step(lam[sl], d[sl]) for g, sl in zip(self.groups, self.slices)), default=0.0)

    def margin(self, v: Array) -> float:
        return min((g.margin(v[sl]) for g, sl in zip(self.groups, self.slices)), default=np.inf)


def _group(kinds: list[str], sizes: list[int], orders: list[int], offsets: list[int]) -> _Cones:
    keys: dict[tuple[str, int], list[int]] = {}
    for i, kd in enumerate(kinds):
        keys.setdefault((kd, orders[i] if kd in ("psd", "hpsd") else (sizes[i] if kd == "soc" else 1)), []).append(i)
    groups, slices, perm, off = [], [], [], 0
    for (kd, size), idx in sorted(keys.items()):
        rows = np.array([np.arange(offsets[i], offsets[i] + sizes[i]) for i in idx], dtype=np.intp)
        if kd == "nonneg":
            rows = np.concatenate([np.arange(offsets[i], offsets[i] + sizes[i]) for i in idx]).astype(np.intp)
            g: _Nonneg | _SOC | _PSD | _HPSD = _Nonneg(rows)
        elif kd == "soc":
            g = _SOC(rows)
        elif kd == "hpsd":
            g = _HPSD(rows, size)
        else:
            g = _PSD(rows, size)
        flat = rows.ravel()
        groups.append(g)
        slices.append(slice(off, off + flat.size))
        perm.append(flat)
        off += flat.size
    return _Cones(groups, slices, np.concatenate(perm) if perm else np.zeros(0, dtype=np.intp))


def _factor(H: Array) -> tuple[Array, bool, bool]:
    """Cholesky factor of ``H`` (lower), regularized by the smallest diagonal shift that makes it succeed.

    Returns the factor, whether it succeeded and whether a shift was needed.
    """
    shift = 0.0
    base = max(float(np.max(np.abs(np.diag(H)), initial=0.0)), 1e-300)
    for _ in range(12):
        try:
            return sla.cho_factor(H + shift * np.eye(H.shape[0]), lower=True, check_finite=False), True, shift > 0
        except np.linalg.LinAlgError:
            shift = base * (1e-14 if shift == 0.0 else 100.0 * shift / base)
    return (H, True), False, True


@functools.lru_cache(maxsize=32)
def _probe(k: int) -> _HPSD:
    """A one-cone :class:`_HPSD` of order ``k`` (its index maps), for :func:`_kind`."""
    return _HPSD(np.arange(k * (k + 1) // 2)[None, :], k)


def _kind(kind: str, k: int, F0: Array, Fx: Array) -> str:
    """``"hpsd"`` for a PSD cone whose data are all embeddings of Hermitian matrices, else ``kind``."""
    if kind != "psd" or k % 2 or k < 4:
        return kind
    g = _probe(k)
    D = np.c_[F0, Fx]
    # The data are embeddings iff re-embedding their (A, B) parts reproduces them.
    tol = 1e-13 * max(float(np.abs(D).max(initial=0.0)), 1e-300)
    return "hpsd" if float(np.abs(g.cvec(g.cmat(D)) - D).max(initial=0.0)) <= tol else kind


def dense_solve(c: Array, F0: Array, Fx: Array, cones: DenseCones, tol: float, start: Array | None = None
                ) -> tuple[str, Array | None, Array | None]:
    """``min c^T x`` s.t. ``F0 + Fx x`` in the cones; returns ``(status, x, z)`` (module docstring).

    ``z`` holds the multipliers of all rows (Clarabel's sign convention: ``Fx^T z = c``,
    ``z`` in the dual cone). The status is ``"optimal"`` when the primal and dual
    residuals and the gap meet ``tol`` (relative), ``"optimal_inaccurate"`` when the
    iteration stalled in rounding after reaching :data:`INACCURATE_TOL`, else
    ``"solver_error"``.

    Parameters
    ----------
    c : (n,) array
        Objective.
    F0 : (m,) array
        Constant rows.
    Fx : (m, n) array
        Row coefficients (dense).
    cones : DenseCones
        The rows' cones, in order.
    tol : float
        Relative tolerance on the residuals and the gap.
    start : (n,) array, optional
        A primal point to start from instead of the least-squares point (its slacks are shifted into
        the cones' interior like any start). The solution of the same program with fewer rows (a
        cutting-plane method's previous program) took the sampled programs of (14) from 36 to 43
        iterations to 23 to 25.
    """
    m, n = Fx.shape
    offsets = np.r_[0, np.cumsum(cones.sizes)].astype(int)
    eq = np.concatenate([np.arange(offsets[i], offsets[i + 1]) for i, kd in enumerate(cones.kinds) if kd == "eq"]
                        + [np.zeros(0, dtype=int)]).astype(np.intp)
    # 1. Equality rows: x = x0 + N y.
    x0, N = np.zeros(n), np.eye(n)
    if eq.size:
        Ae, be = Fx[eq], -F0[eq]
        U, sv, Vt = np.linalg.svd(Ae, full_matrices=True)
        r = int(np.sum(sv > max(Ae.shape) * np.finfo(float).eps * (sv[0] if sv.size else 0.0)))
        x0 = Vt[:r].T @ ((U[:, :r].T @ be) / sv[:r])
        if np.linalg.norm(Ae @ x0 - be) > tol * max(1.0, float(np.linalg.norm(be))):
            return "solver_error", None, None  # inconsistent equalities: Clarabel decides
        N = Vt[r:].T
    cone_rows = np.setdiff1d(np.arange(m), eq, assume_unique=True)
    kinds = [_kind(kd, k, F0[o:o + sz], Fx[o:o + sz]) for kd, k, sz, o in
             zip(cones.kinds, cones.orders, cones.sizes, offsets) if kd != "eq"]
    sizes = [sz for kd, sz in zip(cones.kinds, cones.sizes) if kd != "eq"]
    orders = [k for kd, k in zip(cones.kinds, cones.orders) if kd != "eq"]
    K = _group(kinds, sizes, orders, list(np.r_[0, np.cumsum(sizes)].astype(int)))
    rows = cone_rows[K.perm]
    # 2. The reduced program min cy'y s.t. s = h + Fy y in K, columns scaled to unit norm (the method is
    #    invariant under the column scaling; it keeps the normal matrix's diagonal near 1). Row scaling per cone
    #    was measured to double the iteration count on the sampled programs of (14).
    Fy = Fx[rows] @ N
    h = F0[rows] + Fx[rows] @ x0
    cy = N.T @ c
    cs = np.linalg.norm(Fy, axis=0)
    cs = np.where(cs > 0, 1.0 / np.maximum(cs, 1e-300), 1.0)
    Fy, cy = Fy * cs, cy * cs
    G = -Fy
    start = None if start is None else np.asarray(start, dtype=float)
    y0 = None if start is None or start.shape != (n,) else (N.T @ (start - x0)) / cs
    status, best = _ipm(cy, G, h, K, tol, y0)
    if best is None:
        return status, None, None
    y, z = best.y, best.z
    # 3. Back to the program's variables and rows.
    x = x0 + N @ (cs * y)
    zfull = np.zeros(m)
    zfull[rows] = z
    if eq.size:
        rest = c - Fx[rows].T @ zfull[rows]
        zfull[eq] = np.linalg.lstsq(Fx[eq].T, rest, rcond=None)[0]
    return status, x, zfull


@dataclass
class _Iterate:
    """An iterate and how far it is from optimal: the largest of the relative residuals and gap."""

    y: Array
    s: Array
    z: Array
    error: float


def _ipm(c: Array, G: Array, h: Array, K: _Cones, tol: float, y0: Array | None = None
         ) -> tuple[str, _Iterate | None]:
    """Primal-dual path following on ``min c'y`` s.t. ``G y + s = h``, ``s`` in ``K`` (module docstring).

    ``y0``: the primal start (else the least-squares point); the dual start is the least-norm one.

    Returns ``("optimal", it)`` when the relative residuals and gap meet ``tol``;
    ``("optimal_inaccurate", it)`` when the iteration broke down (rounding), or made
    no better iterate in :data:`_STALL_ITER` iterations, after reaching
    :data:`INACCURATE_TOL`; else ``("solver_error", None)``.
    """
    m, n = G.shape
    e = K.unit()
    K.prepare(G)
    try:  # normal equations of G (unit columns): y = argmin |G y - h|, z = least-norm solution of G^T z = -c
        fac, ok, _ = _factor(G.T @ G)
        if ok:
            y = sla.cho_solve(fac, G.T @ h, check_finite=False)
            z = -G @ sla.cho_solve(fac, c, check_finite=False)
        if not ok or not (np.all(np.isfinite(y)) and np.all(np.isfinite(z))):
            y = np.linalg.lstsq(G, h, rcond=None)[0]
            z = -np.linalg.lstsq(G.T, c, rcond=None)[0]
    except (np.linalg.LinAlgError, ValueError):
        return "solver_error", None
    if y0 is not None and np.all(np.isfinite(y0)):
        y = y0
    s = h - G @ y
    for v in (s, z):  # shifted into the cone's interior (Vandenberghe 2010, section 5.3)
        a = -K.margin(v)
        if a >= -1e-8 * max(1.0, float(np.linalg.norm(v))):
            v += (1.0 + max(a, 0.0)) * e
    hn, cn = max(1.0, float(np.linalg.norm(h))), max(1.0, float(np.linalg.norm(c)))
    best: _Iterate | None = None
    since = 0
    with np.errstate(all="ignore"):
        for it in range(_MAX_ITER):
            rp = G @ y + s - h
            rd = c + G.T @ z
            gap = float(s @ z)
            pcost, dcost = float(c @ y), float(-h @ z)
            # Relative residuals, complementarity s'z and the objectives' gap (they differ by residual terms).
            scale = max(1.0, abs(pcost), abs(dcost))
            error = max(float(np.linalg.norm(rp)) / hn, float(np.linalg.norm(rd)) / cn,
                        abs(gap) / scale, abs(pcost - dcost) / scale)
            if not np.isfinite(error):
                break
            if best is None or error < best.error:
                best, since = _Iterate(y, s, z, error), 0
            else:
                since += 1
                if since >= _STALL_ITER and best.error <= max(tol, INACCURATE_TOL):
                    break
            if _LOG.isEnabledFor(logging.DEBUG):
                _LOG.debug("ipm %2d pcost %.10g dcost %.10g gap %.2e pres %.2e dres %.2e err %.2e", it, pcost, dcost,
                           gap, np.linalg.norm(rp) / hn, np.linalg.norm(rd) / cn, error)
            if error <= tol:
                return "optimal", best
            try:
                step = _newton_step(K, G, c, y, s, z, rp, rd, gap, e, precise=error <= _PRECISE_BELOW)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError):
                break
            if step is None:
                break
            y, s, z = step
    if best is not None and best.error <= max(tol, INACCURATE_TOL):
        return "optimal_inaccurate", best
    return "solver_error", None


def _newton_step(K: _Cones, G: Array, c: Array, y: Array, s: Array, z: Array, rp: Array, rd: Array, gap: float,
                 e: Array, precise: bool) -> tuple[Array, Array, Array] | None:
    """One predictor-corrector step from ``(y, s, z)``; ``None`` when it cannot make progress.

    ``precise``: refine the normal equations with the exact operator (near the optimum).
    """
    lam = K.pair("scale", s, z)
    if not np.all(np.isfinite(lam)):
        return None
    mu = gap / K.nu
    X = K.scaled()
    H = sum(g.gram_weight * (Xg @ Xg.T) for g, Xg in zip(K.groups, X))
    fac, ok, shifted = _factor(H)
    if not ok:
        return None
    exact = precise or shifted
    wrp = K.apply("winv_t", rp)

    def direction(rc: Array) -> tuple[Array, Array, Array]:
        q = K.pair("jordan_solve", lam, rc)
        base = q + wrp
        rhs = -rd - K.rmatvec(X, base)
        dy = sla.cho_solve(fac, rhs, check_finite=False)
        # Iterative refinement. Near the optimum (or after a regularizing shift), with the residual of the exact
        # operator G_hat^T G_hat, not of the rounded H: H's condition number grows as 1 / mu. Before, one step
        # with H (each exact residual is two passes over G_hat, the largest array of the method).
        if not exact:
            dy = dy + sla.cho_solve(fac, rhs - H @ dy, check_finite=False)
        rn = float(np.linalg.norm(rhs))
        for _ in range(_REFINE if exact else 0):
            res = rhs - K.rmatvec(X, K.matvec(X, dy))
            if float(np.linalg.norm(res)) <= 1e-14 * rn:
                break
            dy = dy + sla.cho_solve(fac, res, check_finite=False)
        dz = K.matvec(X, dy) + base
        return dy, q - dz, dz

    ll = K.pair("jordan", lam, lam)
    dy_a, ds_a, dz_a = direction(-ll)
    ta = max(K.step(lam, ds_a), K.step(lam, dz_a))
    alpha = 1.0 if ta <= 1.0 else 1.0 / ta
    # Mehrotra's centering, sigma = (mu_aff / mu)^3 at the affine step, and second-order correction.
    mu_aff = float((lam + alpha * ds_a) @ (lam + alpha * dz_a)) / K.nu
    sigma = min(1.0, max(0.0, mu_aff / mu)) ** 3
    dy, ds, dz = direction(-ll - K.pair("jordan", ds_a, dz_a) + sigma * mu * e)
    tp, td = K.step(lam, ds), K.step(lam, dz)
    # Separate primal and dual step lengths: the primal residual involves only (y, s), the dual only z.
    ap = min(1.0, _STEP / tp) if tp > 0 else 1.0
    ad = min(1.0, _STEP / td) if td > 0 else 1.0
    if _LOG.isEnabledFor(logging.DEBUG):
        _LOG.debug("    sigma %.2e steps %.3f %.3f", sigma, ap, ad)
    if not (np.isfinite(ap) and np.isfinite(ad)) or min(ap, ad) < 1e-12:
        return None
    return y + ap * dy, s + ap * K.apply("w_t", ds), z + ad * K.apply("winv", dz)
