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
  (14) at finite frequencies) computed in complex arithmetic (:class:`~admittance._ipm_cones.HPSD`).

A solution is returned as ``"optimal"`` when the relative primal and dual
residuals, the complementarity and the objectives' gap of the reduced program
meet the tolerance, as ``"optimal_inaccurate"`` when the iteration stalled in
rounding after reaching :data:`~admittance.tolerances.IPM_INACCURATE_TOL`;
anything else is ``"solver_error"`` (and Clarabel answers instead).
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ._ipm_cones import HPSD, Cones, group_cones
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
def _probe(k: int) -> HPSD:
    """A one-cone :class:`HPSD` of order ``k`` (its index maps), for :func:`_kind`."""
    return HPSD(np.arange(k * (k + 1) // 2)[None, :], k)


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
    K = group_cones(kinds, sizes, orders, list(np.r_[0, np.cumsum(sizes)].astype(int)))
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


def _ipm(c: Array, G: Array, h: Array, K: Cones, tol: float, y0: Array | None = None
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


def _newton_step(K: Cones, G: Array, c: Array, y: Array, s: Array, z: Array, rp: Array, rd: Array, gap: float,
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
