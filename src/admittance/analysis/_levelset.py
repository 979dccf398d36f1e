"""Level-set kernel: extremal values of Hermitian quadratic forms on the imaginary axis.

For a real realization ``G(s) = C (sI - A)^{-1} B + D`` (``p x m``) and a real
symmetric weight ``Pi = [[Q, S], [S', R]]`` consider the para-Hermitian form

.. math::

    \\Psi(s) = [G(-s)^T, I] \\, \\Pi \\, [G(s); I]
             = G^\\sim Q G + G^\\sim S + S^T G + R ,

which on the axis is ``Psi(jw) = [G(jw); I]^H Pi [G(jw); I]``. With
``x = (sI - A)^{-1} B u``, ``y = C x + D u``, ``v = Q y + S u`` and the adjoint
state ``p = (-sI - A^T)^{-1} C^T v``, the equation ``Psi(s) u = 0`` reads

.. math::

    s \\begin{bmatrix} I & & \\\\ & I & \\\\ & & 0 \\end{bmatrix}
      \\begin{bmatrix} x \\\\ p \\\\ u \\end{bmatrix} =
    \\begin{bmatrix} A & 0 & B \\\\ -C^T Q C & -A^T & -C^T (Q D + S) \\\\
                     (Q D + S)^T C & B^T & R' \\end{bmatrix}
      \\begin{bmatrix} x \\\\ p \\\\ u \\end{bmatrix},
    \\qquad R' = D^T Q D + D^T S + S^T D + R,

so the frequencies where ``Psi(jw)`` is singular are the imaginary-axis
generalized eigenvalues of this extended Hamiltonian pencil (Boyd, Balakrishnan
& Kabamba 1989; Bruinsma & Steinbuch 1990, where ``Pi = diag(I, -g^2 I)``); its
other eigenvalues (modes of a stable ``A`` hidden from ``Psi`` and their mirror
images) lie off the axis. The pencil needs no inverse of ``R'``, so strictly
proper passivity problems (``D + D' = 0``) are handled as they are;
:class:`CrossingSolver` eliminates ``u`` exactly when ``R'`` is well
conditioned, which turns QZ on ``2n + m`` into QR on ``2n`` (about three times
cheaper) with the same eigenvalues. The sign conventions are checked
numerically by ``tests/test_norms.py::test_pencil_eigenvalue_at_singular_frequency``.

:func:`maximize_on_axis` runs the level-set iteration on a pointwise value
``g(w)``: evaluate candidates, polish the best one (Brent), set the level just
above the best value, find every crossing, evaluate the midpoints between
crossings, and stop when there is no crossing or no midpoint exceeds the level.
Between two consecutive true crossings ``g - level`` has one sign, so if
``sup g`` exceeded the level some midpoint would exceed it: the stop is a
certificate that ``sup g < level``. Extra (spurious) crossings, such as the
permanent ones of a zero of ``G`` at ``s = 0``, only add evaluations. The
certificate assumes ``g`` is evaluated where it is needed; a pointwise value
marked unreliable (``nan``) is replaced by the quarter points of its interval.

The certificate also assumes that no crossing is missed, and one kind is
easily missed: a crossing ``w_c`` near ``0`` (or near ``inf``) is a pair
``+/- j w_c`` about to collide with its mirror image at the origin (or at
infinity), where the pair is as sensitive as a double eigenvalue: rounding
``eps * scale`` moves it off the axis by about ``eps * scale^2 / w_c`` (and
by ``sqrt(eps) * scale`` once ``w_c`` is that small, typically onto the real
line), so the relative axis test drops it. Losing it loses a *single*
crossing, which breaks the sign pattern above (a missed pair only loses what
``g`` exceeds the level by between the two, of the order of the rounding).
It happens at the first level when the best start is ``g(inf)``
(``sigma_max(D)`` for the norm) and ``g`` tends to ``g(inf)`` from above:
``R'`` is then nearly singular, the reciprocal route is chosen, and on it
the crossing near infinity is the collision at the origin. Hence three
safeguards: an eigenvalue in the collision zone (:data:`COLLISION_RTOL`)
counts as a crossing at ``|lambda|`` whatever its phase; on the reciprocal
route one at the origin sends the solve to QZ on the original pencil, which
places such a crossing better (a large finite eigenvalue there, still in
its own collision zone at infinity); and the interval beyond the last
crossing is probed even when ``g(inf)`` is known. The starting candidates
(:func:`candidate_frequencies`) also cover two decades beyond the poles, so
that the first level is rarely ``g(inf)`` when the peak is finite.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray
from scipy.linalg.lapack import dgeev, dgeev_lwork, dsyevd, zgesdd, zheevd

from .._lti import SS
from .._response import FrequencyResponse, HessenbergResponse, complex_schur
from ..tolerances import COLLISION_RTOL, ELIMINATION_LIMIT
from ..tolerances import CROSSING_AXIS_RTOL as AXIS_RTOL

__all__ = [
    "FrequencyResponse",
    "HessenbergResponse",
    "LevelSetResult",
    "CrossingSolver",
    "GainCrossingSolver",
    "crossing_frequencies",
    "candidate_frequencies",
    "brent_maximize",
    "maximize_on_axis",
    "balance",
    "complex_schur",
    "sigma_max",
    "gains",
    "BATCH_ORDER",
    "min_eig_hermitian_part",
]

Matrix = NDArray[np.float64]
_EPS = float(np.finfo(float).eps)
_TINY = float(np.finfo(float).tiny)


_LWORK: dict[int, int] = {}


def fro(M: NDArray[np.float64]) -> float:
    """Frobenius norm of a real array (``np.linalg.norm`` without its dispatch: it is called often)."""
    v = M.ravel()
    return math.sqrt(float(v @ v))


def _eigvals(H: Matrix) -> NDArray[np.complex128]:
    """Eigenvalues of a real square matrix: LAPACK ``dgeev`` directly, optimal workspace cached per order.

    (:func:`scipy.linalg.eigvals` queries the workspace and checks its input on every call, a
    large part of the cost for the small pencils of the level-set iteration.)
    """
    N = H.shape[0]
    lwork = _LWORK.get(N)
    if lwork is None:
        work, info = dgeev_lwork(N, compute_vl=0, compute_vr=0)
        lwork = _LWORK[N] = max(int(work.real) if info == 0 else 4 * N, 4 * N, 1)
    wr, wi, _, _, info = dgeev(H, compute_vl=0, compute_vr=0, lwork=lwork)
    if info != 0:  # QR did not converge: the general driver (balancing, its own workspace) decides
        return sla.eigvals(H, check_finite=False)
    return wr + 1j * wi


def sigma_max(G: NDArray[np.complex128]) -> float:
    """Largest singular value (``nan`` if ``G`` is not finite); LAPACK directly, it is called often."""
    if not np.isfinite(G).all():
        return math.nan
    s, info = zgesdd(G, compute_uv=0)[1:4:2]
    return float(s[0]) if info == 0 else float(np.linalg.svd(G, compute_uv=False)[0])


#: Up to this order :func:`gains` evaluates its frequencies with one batched dense LU of ``jwI - A``
#: (numpy) instead of one banded LU of the Hessenberg form each: measured (CPU time, 8 and 30
#: frequencies) 1.8x and 2.5x cheaper at n = 10, 1.1-1.5x at n = 20, even at n = 30, slower at 50.
BATCH_ORDER = 20
_EYE: dict[int, Matrix] = {}


def gains(fr: HessenbergResponse, ws: Sequence[float]) -> list[float]:
    """``sigma_max(G(jw))`` at each ``w >= 0`` of ``ws`` (``inf`` allowed; ``nan`` where not computable).

    Up to :data:`BATCH_ORDER` states one batched LU (partial pivoting, backward stable, as the
    banded LU of :class:`~admittance._response.HessenbergResponse`) and one batched SVD; above it, or
    if some ``jwI - A`` is exactly singular, ``fr`` at each frequency.
    """
    n = fr.n
    if n == 0 or n > BATCH_ORDER or len(ws) < 2:
        return [sigma_max(fr(w)) for w in ws]
    A, B, C, D = fr.sys
    w = np.asarray(ws, dtype=float)
    fin = np.isfinite(w)
    out = np.empty(w.size)
    if not fin.all():
        out[~fin] = sigma_max(fr.D)
    wf = w[fin]
    if wf.size:
        eye = _EYE.get(n)
        if eye is None:
            eye = _EYE[n] = np.eye(n)
            eye.flags.writeable = False
        M = (1j * wf)[:, None, None] * eye - A
        try:
            X = np.linalg.solve(M, B.astype(complex))
        except np.linalg.LinAlgError:  # an exactly singular jwI - A: one at a time, nan there
            return [sigma_max(fr(x)) for x in ws]
        G = C @ X + D
        try:
            s = np.linalg.svd(G, compute_uv=False)[:, 0]
        except np.linalg.LinAlgError:
            s = np.full(wf.size, np.nan)
        bad = ~np.isfinite(s)
        if bad.any():  # overflow or no convergence: one at a time (nan where G(jw) is not finite)
            s[bad] = [sigma_max(g) for g in G[bad]]
        out[fin] = s
    return out.tolist()


def min_eig_hermitian_part(G: NDArray[np.complex128]) -> float:
    """``lambda_min(G + G^H)`` (``nan`` if ``G`` is not finite)."""
    if not np.isfinite(G).all():
        return math.nan
    w, info = zheevd(G + G.conj().T, compute_v=0)[0:3:2]
    return float(w[0]) if info == 0 else float(np.linalg.eigvalsh(G + G.conj().T)[0])


def balance(sys: SS) -> SS:
    """Scale the state so that ``|B| = |C|``; ``G`` is unchanged, the pencils are better scaled."""
    A, B, C, D = sys
    nb, nc = fro(B), fro(C)
    if nb == 0.0 or nc == 0.0:
        return sys
    a = math.sqrt(nc / nb)
    return SS(A, B * a, C / a, D)


def _pencil_blocks(sys: SS, Q: Matrix, S: Matrix, R: Matrix) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    """``Mzz, Mzu, Muz, R'`` of the extended Hamiltonian pencil (module docstring)."""
    A, B, C, D = sys
    n = A.shape[0]
    QDS = Q @ D + S
    Rp = D.T @ Q @ D + D.T @ S + S.T @ D + R
    Mzz = np.zeros((2 * n, 2 * n))
    Mzz[:n, :n] = A
    Mzz[n:, :n] = -C.T @ (Q @ C)
    Mzz[n:, n:] = -A.T
    Mzu = np.vstack([B, -C.T @ QDS])
    Muz = np.hstack([QDS.T @ C, B.T])
    return Mzz, Mzu, Muz, 0.5 * (Rp + Rp.T)


def _axis_frequencies(lam: NDArray[np.complex128], scale: float) -> tuple[NDArray[np.float64], bool]:
    """Crossing frequencies of a spectrum; the flag says whether any eigenvalue collides at the origin.

    ``|Im lambda|`` for the nearly imaginary eigenvalues (:data:`AXIS_RTOL`),
    ``|lambda|`` for those in the collision zone (:data:`COLLISION_RTOL`,
    module docstring), whose phase means nothing.
    """
    mag = np.abs(lam)
    re = np.abs(lam.real)
    axis = re <= AXIS_RTOL * mag + 1e-9 * scale
    sc = scale if 0.0 < scale < math.inf else max(float(np.max(mag, initial=0.0)), _TINY)
    lr, lm = re / sc, mag / sc  # the tests on l = lambda / scale
    near_zero = lr * lm <= COLLISION_RTOL**2
    near_inf = (lr <= COLLISION_RTOL**2 * lm**3) & ~axis
    w = np.concatenate((np.abs(lam[axis & ~near_zero].imag), mag[near_zero | near_inf]))
    return w, bool(np.any(near_zero))


class CrossingSolver:
    """Frequencies ``w >= 0`` where ``[G(jw); I]^H [[Q, S], [S', R]] [G(jw); I]`` is singular.

    Three exact routes to the imaginary-axis eigenvalues of the pencil, in
    order of cost:

    1. ``R'`` well conditioned relative to its coupling: eliminate ``u`` (an
       exact Schur complement) and solve the ``2n`` Hamiltonian matrix by QR;
    2. otherwise the same on the reciprocal system ``G~(l) = G(1/l)``
       (realization ``(A^-1, A^-1 B, -C A^-1, G(0))``; crossings map by
       ``w = 1/w~``), whose ``R'`` is built from ``G(0)`` instead of ``D``: the
       extremum of a passivity or norm problem often sits at ``w = inf``, making
       ``R'`` singular there, but rarely also at ``w = 0``. Not if the
       reciprocal spectrum has an eigenvalue in the collision zone at the
       origin (:data:`COLLISION_RTOL`): that is a crossing near ``w = inf``
       the reciprocal route can only place within a factor of a few
       (module docstring);
    3. otherwise QZ on the full ``(2n + m)`` pencil, which never inverts ``R'``
       and resolves crossings near infinity as large finite eigenvalues.

    Parameters
    ----------
    sys
        Realization of ``G`` with ``n >= 1`` states (balance it first, :func:`balance`).
    route
        Force one route (``"hamiltonian"``, ``"reciprocal"`` or ``"qz"``; for
        tests); ``None`` picks the cheapest well-conditioned one. A forced
        elimination route still needs a nonsingular ``R'``.

    Attributes
    ----------
    routes
        The route taken by each call (``"hamiltonian"``, ``"reciprocal"``, ``"qz"``).
    """

    def __init__(self, sys: SS, route: str | None = None) -> None:
        self.sys = sys
        self.route = route
        self.routes: list[str] = []
        self._recip: SS | None | bool = False  # False: not built yet; None: unusable

    def _reciprocal(self) -> SS | None:
        if self._recip is False:
            A, B, C, D = self.sys
            try:
                lu = sla.lu_factor(A, check_finite=False)
                Ai = sla.lu_solve(lu, np.eye(A.shape[0]), check_finite=False)
            except (np.linalg.LinAlgError, ValueError):
                self._recip = None
                return None
            cond = float(np.linalg.norm(A, 1)) * float(np.linalg.norm(Ai, 1))
            # A^-1 loses log10(cond) digits; crossings are only breakpoints but keep it modest.
            self._recip = balance(SS(Ai, Ai @ B, -C @ Ai, D - C @ (Ai @ B))) if cond < 1e8 else None
        return self._recip

    @staticmethod
    def _eliminate(blocks: tuple[Matrix, Matrix, Matrix, Matrix],
                   force: bool = False) -> tuple[NDArray[np.complex128], float] | None:
        Mzz, Mzu, Muz, Rp = blocks
        r, U = np.linalg.eigh(Rp)
        rmin = float(np.min(np.abs(r)))
        nzz = max(fro(Mzz), _TINY)
        coupling = fro(Mzu) * fro(Muz)
        if not (rmin > 0 and (force or coupling <= ELIMINATION_LIMIT * rmin * nzz)):
            return None
        # u = -R'^{-1} Muz z: the exact Schur complement, a Hamiltonian matrix.
        H = Mzz - (Mzu @ U) @ ((U.T @ Muz) / r[:, None])
        # The scale of the rounding errors: the terms before any cancellation in H.
        scale = max(fro(H), nzz, coupling / rmin)
        return _eigvals(H), scale

    def __call__(self, Q: Matrix, S: Matrix, R: Matrix) -> NDArray[np.float64]:
        """Sorted distinct crossing frequencies for the weight ``[[Q, S], [S', R]]``.

        A superset: eigenvalues that are nearly imaginary are included
        (see :data:`AXIS_RTOL`), and so are those in the collision zones at the
        origin and at infinity, at their modulus (see :data:`COLLISION_RTOL`).
        """
        blocks = _pencil_blocks(self.sys, Q, S, R)
        out = None
        if self.route in (None, "hamiltonian"):
            out = self._eliminate(blocks, self.route == "hamiltonian")
        if out is not None:
            self.routes.append("hamiltonian")
            w, _ = _axis_frequencies(*out)
        else:
            rec = self._reciprocal() if self.route in (None, "reciprocal") else None
            out = (self._eliminate(_pencil_blocks(rec, Q, S, R), self.route == "reciprocal")
                   if rec is not None else None)
            w = None
            if out is not None:
                v, collision = _axis_frequencies(*out)
                if not collision or self.route == "reciprocal":
                    self.routes.append("reciprocal")
                    w = 1.0 / v[v > 0]
            if w is None:
                self.routes.append("qz")
                Mzz, Mzu, Muz, Rp = blocks
                n2 = Mzz.shape[0]
                M = np.block([[Mzz, Mzu], [Muz, Rp]])
                E = np.zeros_like(M)
                E[np.arange(n2), np.arange(n2)] = 1.0
                scale = float(np.linalg.norm(M))
                alpha, beta = sla.eigvals(M, E, homogeneous_eigvals=True, overwrite_a=True,
                                          check_finite=False)
                # Infinite eigenvalues (beta ~ 0) come out with |lambda| ~ scale / eps.
                # (alpha, beta) = (0, 0) marks a singular pencil (Psi singular at every s).
                fin = (np.abs(beta) > 0) & (np.abs(alpha) <= 1e12 * max(scale, 1.0) * np.abs(beta))
                w, _ = _axis_frequencies(alpha[fin] / beta[fin], scale)
        return _distinct(w)


def _distinct(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sorted frequencies with near-duplicates (relative ``1e-12``) removed."""
    w = np.sort(w)
    if w.size > 1:
        keep = np.concatenate(([True], np.diff(w) > 1e-12 * np.maximum(w[1:], 1e-300)))
        w = w[keep]
    return w


class GainCrossingSolver:
    """Frequencies ``w >= 0`` where ``level`` is a singular value of ``G(jw)``: the H-infinity pencil.

    The same pencil, routes and eigenvalue tests as :class:`CrossingSolver` with
    the weight ``diag(I / level, -level I)`` (``Pi`` scaled as in
    :mod:`~admittance.analysis.norms`), with the level-independent products
    ``C'C``, ``C'D`` and the eigen-decomposition ``D'D = V diag(s^2) V'`` formed
    once: then ``R' = V diag((s^2 - level^2) / level) V'`` and the elimination
    route builds the ``2n`` Hamiltonian from ``n x m`` blocks, with no
    ``(2n + m)`` block matrix, no symmetric eigensolver and no norm of a
    ``2n x 2n`` block per level (at ``n = 10`` those were half the cost of a
    level). Where that route is not well conditioned the call goes to
    :class:`CrossingSolver` (reciprocal system, QZ), unchanged.

    Parameters
    ----------
    sys
        Realization of ``G`` with ``n >= 1`` states (balanced, :func:`balance`).

    Attributes
    ----------
    routes
        The route taken by each call (as :attr:`CrossingSolver.routes`).
    """

    def __init__(self, sys: SS) -> None:
        A, B, C, D = sys
        self.n = A.shape[0]
        self.p, self.m = D.shape
        self.general = CrossingSolver(sys)
        self.routes = self.general.routes
        self._A = A
        self._mAt = -A.T
        self._CtC = C.T @ C
        s2, V, info = dsyevd(D.T @ D, compute_v=1)[:3]
        if info != 0:
            s2, V = np.linalg.eigh(D.T @ D)
        self._s2 = s2
        CtDV = C.T @ (D @ V)
        self._top = np.vstack([B @ V, -CtDV])           # Mzu V, the C'D part times 1 / level
        self._left = np.hstack([CtDV.T, (B @ V).T])      # V' Muz, the D'C part times 1 / level
        self._fa2, self._fctc2 = fro(A) ** 2, fro(self._CtC) ** 2
        self._fb2, self._fctd2 = fro(B) ** 2, fro(CtDV) ** 2

    def __call__(self, level: float) -> NDArray[np.float64]:
        """Sorted distinct crossing frequencies of ``level`` (a superset, as :meth:`CrossingSolver.__call__`)."""
        n, g = self.n, level
        r = (self._s2 - g * g) / g  # eigenvalues of R' = D'D / g - g I
        rmin = min(abs(x) for x in r.tolist())
        nzz = max(math.sqrt(2.0 * self._fa2 + self._fctc2 / g / g), _TINY)
        fz = math.sqrt(self._fb2 + self._fctd2 / g / g)  # ||Mzu||_F = ||Muz||_F
        coupling = fz * fz
        if not (rmin > 0 and coupling <= ELIMINATION_LIMIT * rmin * nzz):
            return self.general(np.eye(self.p) / g, np.zeros((self.p, self.m)), -g * np.eye(self.m))
        H = np.empty((2 * n, 2 * n))
        H[:n, :n] = self._A
        H[:n, n:] = 0.0
        np.multiply(self._CtC, -1.0 / g, out=H[n:, :n])
        H[n:, n:] = self._mAt
        top = self._top.copy()
        top[n:] /= g
        left = self._left.copy()
        left[:, :n] /= g
        H -= (top / r) @ left
        scale = max(fro(H), nzz, coupling / rmin)
        self.routes.append("hamiltonian")
        w, _ = _axis_frequencies(_eigvals(H), scale)
        return _distinct(w)


def crossing_frequencies(sys: SS, Q: Matrix, S: Matrix, R: Matrix) -> NDArray[np.float64]:
    """One-shot :class:`CrossingSolver` call (see there)."""
    return CrossingSolver(sys)(Q, S, R)


def candidate_frequencies(poles: NDArray[np.complex128], k: int = 8,
                          per_decade: float = 2.0, beyond: float = 2.0) -> list[float]:
    """Starting frequencies: ``inf``, ``0``, the ``k`` least damped poles, a log grid around the poles.

    For the ``k`` least damped poles, their modulus and imaginary part; then
    ``per_decade`` log-spaced points per decade from ``beyond`` decades below
    the smallest pole modulus to ``beyond`` decades above the largest (and
    five points across the poles). The grid is what keeps the first level off
    ``g(inf)`` when a peak lies outside the pole range (for example where a
    zero lifts ``sigma_max(G)`` above ``sigma_max(D)`` at high frequency):
    such a level is where a crossing near infinity is hardest to resolve (see
    the module docstring). Each point costs one evaluation, ``O(n^2 m)``, far
    less than one ``O(n^3)`` pencil solve.

    ``inf`` comes first so that ties (a peak reached both at a finite frequency
    and at infinity) report infinity, as the strictly proper passivity margin
    requires.
    """
    out: list[float] = [math.inf, 0.0]
    if poles.size:
        mag = np.abs(poles)
        up = poles[(poles.imag >= 0) & (mag > 0)]
        if up.size:
            zeta = -up.real / np.abs(up)
            sel = up[np.argsort(zeta)[:k]]
            out += [float(v) for v in np.abs(sel)]
            out += [float(v) for v in sel.imag if v > 0]
            lo, hi = float(np.abs(up).min()), float(np.abs(up).max())
            if hi > lo:
                out += [float(v) for v in np.geomspace(lo, hi, 5)]
            decades = math.log10(hi / lo) + 2.0 * beyond
            num = max(int(math.ceil(per_decade * decades)) + 1, 2)
            out += [float(v) for v in np.geomspace(lo * 10.0 ** -beyond, hi * 10.0 ** beyond, num)]
    seen: set[float] = set()
    uniq = []
    for v in out:
        if v not in seen:
            seen.add(v)
            uniq.append(v)
    return uniq


def brent_maximize(f: Callable[[float], float], a: float, b: float, x: float, fx: float,
                   *, xrtol: float = 1e-9, max_eval: int = 60) -> tuple[float, float]:
    """Local maximum of ``f`` on ``[a, b]`` by Brent's method, started at ``x`` (``f(x) = fx``).

    Golden-section steps with parabolic interpolation when it is safe; ``nan``
    values count as ``-inf``. Returns the best point evaluated and its value.
    """
    cgold = 0.3819660112501051

    def g(t: float) -> float:
        v = f(t)
        return math.inf if not (v == v) else -v  # nan -> worst

    gx = -fx if fx == fx else math.inf
    w = v = x
    gw = gv = gx
    d = e = 0.0
    xabs = 1e-12 * (b - a) + 1e-300
    for _ in range(max_eval):
        m = 0.5 * (a + b)
        tol = xrtol * abs(x) + xabs
        t2 = 2.0 * tol
        if abs(x - m) <= t2 - 0.5 * (b - a):
            break
        p = q = r = 0.0
        if abs(e) > tol and math.isfinite(gx) and math.isfinite(gw) and math.isfinite(gv):
            r = (x - w) * (gx - gv)
            q = (x - v) * (gx - gw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0:
                p = -p
            else:
                q = -q
            r, e = e, d
        if abs(p) < abs(0.5 * q * r) and q * (a - x) < p < q * (b - x):
            d = p / q
            u = x + d
            if (u - a) < t2 or (b - u) < t2:
                d = tol if x < m else -tol
        else:
            e = (b - x) if x < m else (a - x)
            d = cgold * e
        u = x + (d if abs(d) >= tol else math.copysign(tol, d))
        gu = g(u)
        if gu <= gx:
            if u < x:
                b = x
            else:
                a = x
            v, gv, w, gw, x, gx = w, gw, x, gx, u, gu
        else:
            if u < x:
                a = u
            else:
                b = u
            if gu <= gw or w == x:
                v, gv, w, gw = w, gw, u, gu
            elif gu <= gv or v == x or v == w:
                v, gv = u, gu
    return x, -gx


@dataclass(frozen=True)
class LevelSetResult:
    """Outcome of :func:`maximize_on_axis`.

    Attributes
    ----------
    value
        Best value of ``g`` found.
    frequency
        Where it was found (``inf`` allowed).
    level
        The last level tested; when ``certified``, ``sup g < level``.
    certified
        The iteration stopped on its rigorous criterion (not on ``max_iter``).
    solves
        Number of pencil eigenvalue problems solved.
    evaluations
        Number of evaluations of ``g``.
    """

    value: float
    frequency: float
    level: float
    certified: bool
    solves: int
    evaluations: int


def maximize_on_axis(value: Callable[[float], float],
                     crossings: Callable[[float], NDArray[np.float64]],
                     candidates: Sequence[float],
                     delta: Callable[[float], float],
                     *, max_iter: int = 30, xrtol: float = 1e-9, polish_at_zero: bool = True,
                     more_if_infinite: Callable[[], Sequence[float]] | None = None,
                     values: Callable[[Sequence[float]], Sequence[float]] | None = None) -> LevelSetResult:
    """Maximize ``g(w)`` over ``w in [0, inf]`` by the level-set iteration.

    Parameters
    ----------
    value
        ``g(w)``, even in ``w``; ``nan`` marks a value that cannot be computed
        reliably there (it never counts as an improvement).
    crossings
        ``level -> frequencies`` where some branch of ``g`` equals ``level``
        (from :func:`crossing_frequencies`).
    candidates
        Frequencies evaluated first; ``inf`` should be among them when ``g(inf)``
        is known, and ties keep the earliest.
    delta
        ``best -> step`` above the best value at which the next level is set;
        on a certified stop the answer is within ``delta(best)`` of ``sup g``.
    max_iter
        Largest number of pencil solves.
    xrtol
        Relative accuracy in ``w`` of the local polish (Brent) of a new best value.
    polish_at_zero
        ``False``: no polish when the best start is ``w = 0``, where the even ``g`` is
        stationary (the iteration still finds a higher peak nearby through its crossings).
    more_if_infinite
        Extra starting frequencies, evaluated only if the best start is ``w = inf``
        (a level at ``g(inf)`` is where a crossing near infinity is hardest to resolve).
    values
        ``[w1, w2, ...] -> [g(w1), g(w2), ...]`` (``w >= 0``), the same values as ``value``
        computed together (cheaper for small systems); used for the candidates and the
        midpoints between crossings. ``None``: ``value`` at each point.

    Only the cost depends on the candidates and the polish: the stop is the same
    certificate whatever they are.
    """
    nev = 0

    def improves(v: float, ref: float) -> bool:
        if ref == -math.inf:
            return v > ref
        return v > ref + 1e-3 * delta(ref)

    def g(w: float) -> float:
        nonlocal nev
        nev += 1
        return value(abs(w))

    def gs(ws: Sequence[float]) -> Sequence[float]:
        nonlocal nev
        if values is None:
            return [g(w) for w in ws]
        nev += len(ws)
        return values([abs(w) for w in ws])

    best, best_w = -math.inf, math.nan
    finite: list[tuple[float, float]] = []
    todo = list(candidates)
    extended = more_if_infinite is None
    while todo:
        for w, v in zip(todo, gs(todo)):
            if math.isfinite(w):
                finite.append((w, v))
            if v == v and (best_w != best_w or improves(v, best)):
                best, best_w = v, w
        todo = []
        if not extended and math.isinf(best_w):
            extended = True
            seen = {w for w, _ in finite}
            todo = [w for w in more_if_infinite() if math.isfinite(w) and w not in seen]
    if best_w != best_w:  # nothing could be evaluated reliably
        return LevelSetResult(math.nan, math.nan, math.nan, False, 0, nev)
    if math.isinf(best):  # +inf: nothing to refine; -inf everywhere: g is -inf
        return LevelSetResult(best, best_w, best, True, 0, nev)

    def polish(a: float, b: float, x: float, fx: float) -> None:
        nonlocal best, best_w
        if not b > a:
            return
        xn, fn = brent_maximize(g, a, b, x, fx, xrtol=xrtol)
        if improves(fn, best):
            best, best_w = fn, abs(xn)

    if math.isfinite(best_w) and (polish_at_zero or best_w != 0.0):
        ws = sorted(w for w, _ in finite)
        i = ws.index(best_w)
        hi = ws[i + 1] if i + 1 < len(ws) else 4.0 * max(best_w, 1.0)
        lo = ws[i - 1] if i > 0 else -hi  # g is even: bracket 0 symmetrically
        polish(lo, hi, best_w, best)

    solves = 0
    level = best + delta(best)
    while solves < max_iter:
        level = best + delta(best)
        wc = crossings(level)
        solves += 1
        if wc.size == 0:
            return LevelSetResult(best, best_w, level, True, solves, nev)
        pts = np.unique(np.concatenate(([0.0], wc)))
        # Probe beyond the last crossing even when g(inf) < level says its sign:
        # a crossing near infinity is the one most easily lost (module docstring).
        pts = np.append(pts, 2.0 * pts[-1] + 1.0)
        improved = (-math.inf, 0.0, 0.0, 0.0)
        mids = 0.5 * (pts[:-1] + pts[1:])
        for a, b, x, v in zip(pts[:-1], pts[1:], mids.tolist(), gs(mids.tolist())):
            if v != v:  # the quarter points only if the midpoint is unreliable
                for t in (0.25, 0.75):
                    x = a + t * (b - a)
                    v = g(x)
                    if v == v:
                        break
            if v == v and v > improved[0]:
                improved = (v, x, a, b)
        if not improved[0] > level:
            return LevelSetResult(best, best_w, level, True, solves, nev)
        v, x, a, b = improved
        best, best_w = v, x
        polish(a, b, x, v)
    return LevelSetResult(best, best_w, level, False, solves, nev)
