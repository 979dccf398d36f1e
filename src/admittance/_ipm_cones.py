"""The cones of :mod:`admittance._ipm` and their Nesterov-Todd scalings.

One class per cone kind, each holding a group of cones of one kind and size (their rows contiguous):
the nonnegative orthant (:class:`Nonneg`), second-order cones (:class:`SOC`), PSD cones in Clarabel's
``svec`` order (:class:`PSD`) and PSD cones whose data are real embeddings of Hermitian matrices,
computed in complex arithmetic (:class:`HPSD`); :class:`Cones` is the product the interior-point
iteration works with, built by :func:`group_cones`. Each group computes its scaling ``W`` from a
primal-dual pair (``scale``), applies ``W^{-T}`` and forms its part of the normal matrix ``G_hat^T G_hat``
(Vandenberghe, *The CVXOPT linear and quadratic cone program solvers*, 2010, sections 3-5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ._svec import svec_index

__all__ = ["Nonneg", "SOC", "PSD", "HPSD", "Cones", "group_cones", "hermitian_t", "KRON_MAX_ORDER"]

Array = NDArray[np.float64]

#: Largest order of the cones' matrices whose scaled columns are formed by one Kronecker product per cone
#: (fewer, larger matrix products; above it the ``k^4`` Kronecker matrix costs more than two ``k^3`` products).
KRON_MAX_ORDER = 10


class Nonneg:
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


class SOC:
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


class PSD:
    """``b`` PSD cones of order ``k`` (``svec`` rows): ``W^{-T}(X) = R^{-1} X R^{-T}`` (Nesterov-Todd).

    The algebra is written once on the cones' matrices: :meth:`_m` and :meth:`_v`
    convert ``svec`` rows to matrices and back and :meth:`_t` is the adjoint;
    :class:`HPSD` swaps them for complex Hermitian ones.
    """

    _dtype: type = float

    def __init__(self, rows: NDArray[np.intp], k: int) -> None:
        self.rows, self.k, self.b = rows, k, rows.shape[0]
        self.nu = self.b * k
        self.n = k  # order of the matrices of the algebra
        self.I, self.J, self.sc = svec_index(k)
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


class HPSD(PSD):
    """``b`` PSD cones of order ``k = 2 N`` holding real embeddings ``[[A, -B], [B, A]]`` of Hermitian matrices.

    The cone of such embeddings is the image of the Hermitian PSD cone of order
    ``N``, and the Nesterov-Todd scaling of two embeddings is an embedding
    (the embedding is a Jordan-algebra homomorphism), so the iteration of
    :class:`PSD` stays in this subspace; this class computes the same steps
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
        C = (C + hermitian_t(C)) / 2.0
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
        return hermitian_t(X)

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


def hermitian_t(X: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Conjugate transpose of the last two axes."""
    return np.conj(np.swapaxes(X, -1, -2))


@dataclass
class Cones:
    """The cone rows grouped by kind and size, each group's rows contiguous in the internal order."""

    groups: list[Nonneg | SOC | PSD | HPSD]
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


def group_cones(kinds: list[str], sizes: list[int], orders: list[int], offsets: list[int]) -> Cones:
    """The program's cones grouped by kind and size (one group object each), rows contiguous per group.

    Parameters
    ----------
    kinds : list of str
        Each cone's kind: ``"nonneg"``, ``"soc"``, ``"psd"`` or ``"hpsd"``.
    sizes : list of int
        Each cone's number of rows.
    orders : list of int
        Each PSD cone's matrix order (ignored for the other kinds).
    offsets : list of int
        Each cone's first row in the program.

    Returns
    -------
    Cones
        The groups, their slices in the internal order and the permutation to the program's rows.
    """
    keys: dict[tuple[str, int], list[int]] = {}
    for i, kd in enumerate(kinds):
        keys.setdefault((kd, orders[i] if kd in ("psd", "hpsd") else (sizes[i] if kd == "soc" else 1)), []).append(i)
    groups, slices, perm, off = [], [], [], 0
    for (kd, size), idx in sorted(keys.items()):
        rows = np.array([np.arange(offsets[i], offsets[i] + sizes[i]) for i in idx], dtype=np.intp)
        if kd == "nonneg":
            rows = np.concatenate([np.arange(offsets[i], offsets[i] + sizes[i]) for i in idx]).astype(np.intp)
            g: Nonneg | SOC | PSD | HPSD = Nonneg(rows)
        elif kd == "soc":
            g = SOC(rows)
        elif kd == "hpsd":
            g = HPSD(rows, size)
        else:
            g = PSD(rows, size)
        flat = rows.ravel()
        groups.append(g)
        slices.append(slice(off, off + flat.size))
        perm.append(flat)
        off += flat.size
    return Cones(groups, slices, np.concatenate(perm) if perm else np.zeros(0, dtype=np.intp))
