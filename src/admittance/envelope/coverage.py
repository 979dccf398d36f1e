r"""Coupled stability over a whole environment box, certified cell by cell (issue #23, item 2).

The box of environments ``p = (m_1..m_q, d_1..d_q, k_1..k_q)`` is covered by cells (boxes with
centre ``p0`` and half-widths ``h``). On a cell, the transition matrix of the sampled coupled loop
(:class:`~admittance.envelope.loop.SampledCoupledLoop`; in a diagonally balanced basis ``S``, fixed
per cell) is written exactly as

.. math::

    A(p) = A_0 + \sum_j \delta_j M_j + R(p), \qquad |\delta_j| = |p_j - p_{0,j}| \le h_j,
    \qquad \|R(p)\|_2 \le \varepsilon,

with ``A_0 = A(p0)`` Schur stable, ``M_j = dA/dp_j`` at ``p0`` (computed exactly: the Fréchet
derivative of the matrix exponential from the doubled exponential, and the derivative of the force
map) and ``epsilon`` a computed bound of the remainder over the whole cell. With ``M_j = U_j V_j``
(an SVD), the cell is **certified** when the small-gain condition

.. math::

    \max_{|z|=1} \| \mathcal V (zI - A_0)^{-1} \mathcal U \|_2 < 1, \quad
    \mathcal U = [\sqrt{h_1} U_1, \dots, \sqrt{\varepsilon} I], \;
    \mathcal V = [\sqrt{h_1} V_1; \dots; \sqrt{\varepsilon} I]

holds (decided exactly: the bilinear image and :func:`admittance.analysis.hinf_norm`, whose value
``g`` satisfies ``g <= ||.|| < (1 + rtol) g``). Why this covers the cell: ``A(p) - A_0 = U Δ V`` with
``Δ = diag(δ_1 I, ..., R/ε)`` of norm at most 1 after the weights; for ``|z| >= 1``,
``(zI - A_0)^{-1}`` is analytic (``A_0`` is Schur) and vanishes at infinity, so by the maximum
modulus principle the gain is at most its maximum on the circle there, and
``det(zI - A(p)) = det(zI - A_0) det(I - Δ V (zI - A_0)^{-1} U) != 0``: no eigenvalue of ``A(p)`` on or
outside the unit circle. (This is the structured form of the complex stability radius
``r(A_0) = 1 / max ||(zI - A_0)^{-1}||``: the plain radius certifies nothing useful here, since the
deployed paper loop's slowest poles, the desired model's copy at 0.998, leave ``r ≈ 5e-4``.)

**The remainder bound** ``epsilon`` uses only exact identities and norms, no sampling: with
``w2 = W(p) [chi; u]``, ``W = -N (M Va + D Vv + K Vp)``, ``N = (I + M G)^{-1}``, ``G = Cd B2``,

* ``||N(M)|| <= n0 / (1 - n0 ||G|| dm)`` (Neumann series; ``n0 = ||N(M0)||``; a cell with
  ``n0 ||G|| dm >= 1`` is not certified), ``N - N0 = -N ΔM G N0`` and
  ``W - W0 = -N ΔM (I + G M0)^{-1} (Va - G (D0 Vv + K0 Vp)) - N (ΔD Vv + ΔK Vp)``, so both
  ``W - W0`` and its second-order part are bounded;
* the exponential of the generator ``Z = Z0 + T Bw W`` (balanced by ``Sc``):
  ``||e^{X+Δ} - e^X - L(X, Δ)|| <= e^{μ(X)} (e^{||Δ||} - 1 - ||Δ||)`` and ``||L(X, Δ)|| <= e^{μ(X)} ||Δ||``
  (``L`` the Fréchet derivative, ``μ`` the logarithmic 2-norm; from the Dyson series and
  ``||e^{tX}|| <= e^{t μ(X)}``);
* the transition matrix is ``J E R(W) + Lw W Rw`` with ``R`` affine in ``W`` (the held input when
  the force sample sees it), whose product terms are bounded by the above.

**Coordinates in which the force map is linear.** When ``G = Cd B2`` is diagonal with a positive
diagonal (every one-port plant; decoupled ports), ``N M = a``, ``N D = e``, ``N K = f`` per port with
``a = m / (1 + g m)``, ``e = nu d``, ``f = nu k``, ``nu = 1 / (1 + g m)``, and ``W = -(a Va + e Vv + f Vp)``
is linear in ``(a, e, f)``. A cell ``[m] x [d] x [k]`` maps into the box ``[a(m_lo), a(m_hi)] x
[nu_min d_lo, nu_max d_hi] x [nu_min k_lo, nu_max k_hi]`` (``a`` increasing, ``nu`` decreasing in ``m``,
``d, k >= 0``); the test above is applied to that box with the derivatives in ``(a, e, f)``, so the
remainder has no Neumann or Möbius part (the exponential's second order only: measured about 100 times
smaller on the paper's box, 5 times fewer cells). A centre is reported unstable only when its environment
``(a / nu, e / nu, f / nu)`` lies in the declared box (the box's own centre is tried first, so an
unstable box is named by its centre where that is unstable). Before the exact H-infinity test a cell is
rejected when the gain at the eigenvalues' angles already reaches 1 (a lower bound of the same maximum).

**Free drive** (Remark 1). For a free-drive design and a box with no spring on a free axis, the loop at rest in
a drifted posture is an exact eigenvector ``V`` at 1 for every environment of the box
(:meth:`~admittance.envelope.loop.SampledCoupledLoop.drift`, found at the box's centre and checked at every
cell's). The cells are then certified on the quotient by it: with ``S = [V E]`` and ``[Z; Y] = S^{-1}``,
``S^{-1} A(p) S = [[I, *], [0, Y A(p) E]]`` for every ``p`` (``A(p) V = V``, so also ``M_j V = 0``), and
``Y A(p) E = Y A_0 E + sum_j delta_j Y M_j E + Y R E`` with ``||Y R E|| <= ||Y|| epsilon`` (``E`` orthonormal).
"Stable" then means: every eigenvalue but the drift's inside the unit circle, the drift's semisimple (the
robot may rest anywhere along the free axis; its velocity decays). A box whose springs on a free axis start
at 0 has no such drift (the centre's spring holds it) and its slow pole tends to 1 as the spring does: no cover
of cells certifies that face, and the verdict is "undecided" at once, with that reason (no cell evaluated).

**What it assumes**: the environment is ``w2 = -(M v' + D v + K p)`` with ``M, D, K`` diagonal
(per port) and each entry in its range; the plant, the controller, the rate, the delay and the
filter are exactly the model's; the loop is linear (no saturation, no quantization); floating-point
rounding of the ~10 x 10 matrices is below :data:`~admittance.tolerances.ENVELOPE_ROUNDING`. A cell
that is not certified is bisected along the parameter with the largest ``h_j ||M_j||``, down to
``max_depth`` levels and at most ``max_cells`` evaluated cells in all.

**The verdict** is three-way: ``"stable"`` (every cell certified: every environment of the box,
not only the evaluated centres), ``"unstable"`` (a centre with spectral radius above
``1 + ENVELOPE_ROUNDING``: a named environment that destabilizes the loop), or ``"undecided"``
(cells neither certified nor shown unstable, named). Measured cost on the paper joint at 1 kHz:
about 3 ms per cell; the issue's full box (limb ``[0, 1]``, damping ``[0, 5]``, contact ``[0, 1e3]``) on the
envelope design of ``examples/paper_envelope.toml`` needs 8,500 to 42,000 certified cells per plant (cells
shrink where the loop is close to the unit circle: a heavy limb on a lightly damped port). Results are
cached on disk (:mod:`admittance.envelope.cache`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .._lti import SS, Sampled
from .._threads import problem_order, with_blas_policy
from ..defaults import DEFAULT_MAX_CELLS
from ..exceptions import InvalidInputError
from ..freedrive import LEAK_TOL, free_directions, quotient
from ..problem import AdmittanceProblem
from ..tolerances import ENVELOPE_ROUNDING
from .box import Deployment, EnvironmentBox
from .loop import SampledCoupledLoop

__all__ = ["discrete_hinf_below", "Cell", "BoxStability", "perturbation_bound", "box_stability", "DEFAULT_MAX_CELLS",
           "limit_cells"]

Matrix = NDArray[np.float64]
_EPS = float(np.finfo(float).eps)



def limit_cells(max_cells: int) -> int:
    """The budget of each step of a bisection for a largest certified range: a twentieth, at least 2000.

    Parameters
    ----------
    max_cells
        The budget of the whole box.
    """
    return max(2000, int(max_cells) // 20)


def _bilinear(A: Matrix, B: Matrix, C: Matrix) -> SS:
    """``C (zI - A)^{-1} B`` mapped by ``z = (1 + s)/(1 - s)`` (unit circle -> imaginary axis, same peak)."""
    n = A.shape[0]
    W = np.eye(n) + A  # invertible: A is Schur stable
    WiB = np.linalg.solve(W, B)
    CWi = np.linalg.solve(W.T, C.T).T
    return SS(np.linalg.solve(W, A - np.eye(n)), math.sqrt(2) * WiB, math.sqrt(2) * CWi, -C @ WiB)


def discrete_hinf_below(A: Matrix, B: Matrix, C: Matrix, level: float = 1.0) -> tuple[bool, float]:
    """Whether ``max_{|z|=1} ||C (zI - A)^{-1} B||_2 < level`` for a Schur-stable ``A`` (exact, certified).

    The bilinear map ``z = (1 + s)/(1 - s)`` takes the unit circle onto the imaginary axis, and
    :func:`admittance.analysis.hinf_norm` bounds the continuous image's norm ``g <= ||.|| < (1 + rtol) g``.

    Parameters
    ----------
    A, B, C
        The discrete system (no direct term).
    level
        The level to stay below.

    Returns
    -------
    (bool, float)
        The decision (``(1 + rtol) g`` below ``level``) and ``g``.

    Examples
    --------
    >>> import numpy as np
    >>> ok, g = discrete_hinf_below(np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), 2.5)  # peak 1/(1-0.5)
    >>> bool(ok), round(g, 6)
    (True, 2.0)
    """
    from ..analysis import hinf_norm

    if A.shape[0] == 0 or not B.size or not C.size:
        return True, 0.0
    g, _ = hinf_norm(_bilinear(A, B, C), rtol=_HINF_RTOL)
    return bool((1 + _HINF_RTOL) * g * (1 + ENVELOPE_ROUNDING) < level), float(g)


#: Relative accuracy of the H-infinity norms of the small-gain test (the decision adds it to the value).
_HINF_RTOL = 1e-6


def _balance(A: Matrix) -> NDArray[np.float64]:
    """Diagonal scaling ``s`` with ``diag(s)^{-1} A diag(s)`` balanced (powers of 2: exact)."""
    if A.size == 0:
        return np.ones(0)
    _, (s, _) = sla.matrix_balance(A, permute=False, separate=True)
    return np.asarray(s, dtype=float)


def _frechet(Z: Matrix, D: Matrix) -> Matrix:
    """Fréchet derivative of ``expm`` at ``Z`` in the direction ``D`` (upper-right block of the doubled exponential)."""
    n = Z.shape[0]
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n], big[:n, n:], big[n:, n:] = Z, D, Z
    return sla.expm(big)[:n, n:]


@dataclass(frozen=True)
class _Centre:
    """What a cell's test needs at its centre (module docstring)."""

    As: Matrix                       # balanced transition matrix S^-1 A0 S
    rho: float
    directions: tuple[Matrix, ...]   # balanced first-order directions S^-1 dA/dp_j S, j over (m, d, k) per port
    mu: float                        # logarithmic norm of the balanced generator (times T)
    n0: float                        # ||N(M0)||
    g0: float                        # ||(I + G M0)^{-1}||
    norms: dict = field(default_factory=dict)
    linear: bool = False             # the cell is in the coordinates (a, e, f) where W is linear (module docstring)
    eps_scale: float = 1.0           # ||Y||: the remainder's bound on the quotient by a free-drive drift (Y R E)


def _centre(loop: SampledCoupledLoop, m0: NDArray[np.float64], d0: NDArray[np.float64],
            k0: NDArray[np.float64], linear: bool = False, drift: Matrix | None = None) -> _Centre:
    """The centre's data; with ``linear``, ``(m0, d0, k0)`` are the coordinates ``(a, e, f)`` (module docstring).

    With ``drift`` (a free-drive design's exact drift over the whole box, :meth:`SampledCoupledLoop.drift`) the
    data are those of the quotient by it (module docstring, "Free drive").
    """
    T = loop.deployment.period
    pc = loop.pieces
    q2, nc, m, nz = loop.ports, loop.nc, loop.m, loop.nz
    M0, D0, K0 = np.diag(m0), np.diag(d0), np.diag(k0)
    if linear:  # W = -(A Va + E Vv + F Vp); the environment's force map at the physical (M, D, K) is this one
        W = -(M0 @ pc.Va + D0 @ pc.Vv + K0 @ pc.Vp)
        M0 = D0 = K0 = np.zeros((q2, q2))  # the Neumann and Möbius terms of the bound vanish
    else:
        W = loop.force_map(M0, D0, K0)
    Z = loop.generator(W) * T
    E = sla.expm(Z)
    A = loop.closed(E, W)
    rho = float(np.abs(np.linalg.eigvals(A)).max()) if A.size else 0.0
    s = _balance(A)
    N0 = np.linalg.inv(np.eye(q2) + M0 @ pc.G)
    g0 = float(np.linalg.norm(np.linalg.inv(np.eye(q2) + pc.G @ M0), 2))
    _, Bk, Ck, Dk = loop.controller
    p = Bk.shape[1] - q2
    Bkw, Dkw = Bk[:, p:], Dk[:, p:]
    two = lambda X: float(np.linalg.norm(X, 2)) if X.size else 0.0  # noqa: E731
    delay0 = loop.deployment.delay_samples == 0
    Cmeas = pc.Cfix + (np.vstack([np.zeros((p, nz)), W @ pc.Rw]) if loop.direct else 0.0)
    Uz = Ck @ loop._Ss + Dk @ Cmeas
    R0 = np.vstack([loop._Schi, Uz if delay0 else loop._Sa])
    Lw = np.zeros((nz, q2))
    Lb = np.zeros((nc + m, q2))
    if loop.direct:
        Lw[nc:nc + loop.ns] = Bkw  # the controller state sees the force sample
        if loop.memory or not delay0:
            # The memory row that stores u[k] (u[k-1] with no delay, a with one sample of delay) sees it through D.
            Lw[nc + loop.ns:nc + loop.ns + m] = Dkw
        if delay0:
            Lw[:nc] += E[:nc, nc:] @ Dkw
            Lb[nc:] = Dkw
    # First-order directions: dW/dp_j, then dA/dp_j = J L(Z, T Bw dW) R0 + Lw dW Rw.
    Vm = pc.Va + pc.G @ W
    dirs = []
    for kind in range(3):
        for i in range(q2):
            Eii = np.zeros((q2, q2))
            Eii[i, i] = 1.0
            dW = -Eii @ (pc.Va, pc.Vv, pc.Vp)[kind] if linear else -N0 @ Eii @ (Vm, pc.Vv, pc.Vp)[kind]
            dA = np.zeros((nz, nz))
            dA[:nc] = _frechet(Z, T * pc.Bw @ dW)[:nc] @ R0
            dA += Lw @ dW @ pc.Rw
            dirs.append(dA / s[:, None] * s[None, :])
    Vshift = pc.Va - pc.G @ (D0 @ pc.Vv + K0 @ pc.Vp)
    # The continuous basis Sc: the discrete one on chi (so that S^-1 J Sc = J), and the power of 2 on u that
    # makes the remainder's product of norms smallest (a choice of basis: any choice gives a valid bound).
    # Candidates scored together with Frobenius norms (cheap; only the choice), the bound then uses 2-norms.
    cz = _balance(Z)
    C = np.vstack([cz] + [np.concatenate([s[:nc], np.full(m, 2.0 ** e)]) for e in range(-30, 31, 2)])
    Zs = Z[None] / C[:, :, None] * C[:, None, :]
    mus = np.linalg.eigvalsh((Zs + np.swapaxes(Zs, 1, 2)) / 2)[:, -1]
    fro = lambda X: np.sqrt((X * X).sum(axis=(1, 2)))  # noqa: E731 - one Frobenius norm per candidate
    Jn = np.abs(C[:, :nc] / s[None, :nc]).max(axis=1)  # the norm of a selection scaled by a diagonal
    score = (Jn * np.exp(np.minimum(mus, 20.0)) * fro(R0[None] / C[:, :, None] * s[None, None, :])
             * fro(pc.Bw[None] / C[:, :, None])
             * np.maximum.reduce([fro(V[None] * C[:, None, :]) for V in (Vshift, pc.Vv, pc.Vp)]))
    score[mus > 20] = np.inf
    i = int(np.argmin(score))
    c, mu = C[i], float(mus[i])
    Jc = np.eye(nz)[:, :nc] / s[:, None] * c[None, :nc]      # S^-1 J Sc_top
    R0s = R0 / c[:, None] * s[None, :]                        # Sc^-1 R0 S
    Rws = pc.Rw * s[None, :]                                  # Rw S
    norms = {"G": two(pc.G), "J": two(Jc), "R0": two(R0s), "Lb": two(Lb / c[:, None]), "Lw": two(Lw / s[:, None]),
             "Bw": two(pc.Bw / c[:, None]),
             "Va_c": two(Vshift * c[None, :]), "Vv_c": two(pc.Vv * c[None, :]), "Vp_c": two(pc.Vp * c[None, :]),
             "Va_w": two(Vshift @ Rws), "Vv_w": two(pc.Vv @ Rws), "Vp_w": two(pc.Vp @ Rws), "T": T}
    As = A / s[:, None] * s[None, :]
    scale = 1.0
    if drift is not None:
        res = float(np.linalg.norm(A @ drift - drift, 2))
        if res > LEAK_TOL * (float(np.linalg.norm(A, 2)) + 1.0) * max(float(np.linalg.norm(drift, 2)), 1.0):
            # Not this loop's exact drift here (cannot happen for a box whose drift was found at its centre):
            # nothing certified, the raw radius reported.
            return _Centre(As, rho, tuple(dirs), math.inf, math.inf, math.inf, norms, linear, math.inf)
        As, Y, Eq = quotient(As, drift / s[:, None])
        dirs = [Y @ d @ Eq for d in dirs]
        scale = float(np.linalg.norm(Y, 2))
        rho = float(np.abs(np.linalg.eigvals(As)).max()) if As.size else 0.0
    return _Centre(As, rho, tuple(dirs), mu, float(np.linalg.norm(N0, 2)), g0, norms, linear, scale)


def perturbation_bound(centre: _Centre, dm: float, dd: float, dk: float) -> float:
    """Bound on the balanced remainder ``||S^{-1}(A(p) - A0 - sum_j (p_j - p0_j) dA/dp_j) S||`` over the cell.

    Parameters
    ----------
    centre
        The cell centre's data (computed by :func:`box_stability`).
    dm, dd, dk
        Largest half-widths of the cell in mass, damping and stiffness over the ports.

    Returns
    -------
    float
        The bound (module docstring); ``inf`` where the Neumann series of ``(I + M G)^{-1}`` is not
        guaranteed or the exponential bound overflows.
    """
    nm = centre.norms
    T = nm["T"]
    if centre.linear:  # W is linear in (a, e, f): W - W0 = -(da Va + de Vv + df Vp) exactly, no second-order part
        Nsup, dH, dN = 1.0, dm, 0.0
    else:
        t = centre.n0 * nm["G"] * dm
        if t >= 1.0:
            return math.inf
        Nsup = centre.n0 / (1.0 - t)
        dH = Nsup * dm * centre.g0
        dN = Nsup * dm * nm["G"] * centre.n0  # ||N(M) - N(M0)||

    def dW(sfx: str) -> float:  # ||(W(p) - W0) R||
        return dH * nm["Va" + sfx] + Nsup * (dd * nm["Vv" + sfx] + dk * nm["Vp" + sfx])

    def dW2(sfx: str) -> float:  # ||(W(p) - W0 - first order) R||
        return dN * (dm * centre.g0 * nm["Va" + sfx] + dd * nm["Vv" + sfx] + dk * nm["Vp" + sfx])

    x = T * nm["Bw"] * dW("_c")          # ||Sc^-1 dZ Sc||
    if centre.mu + x > 700:
        return math.inf
    emu = math.exp(centre.mu)
    R1 = nm["Lb"] * dW("_w")             # ||Sc^-1 (R' - R0) S||
    r1 = emu * (math.expm1(x) - x) * (nm["R0"] + R1)          # second-order exponential remainder
    r2 = emu * x * R1                                          # first-order exponential times the input change
    r3 = emu * T * nm["Bw"] * dW2("_c") * nm["R0"]             # force map's own curvature, through the exponential
    return nm["J"] * (r1 + r2 + r3) + nm["Lw"] * dW2("_w")


def _gain_estimates(A: Matrix, directions: tuple[Matrix, ...]) -> list[float]:
    """``max ||(zI - A)^{-1} M_j||_F`` per direction over a coarse grid of the unit circle and the eigenvalues' angles.

    An estimate that only chooses which parameter to split (the small-gain test decides).
    """
    lam = np.linalg.eigvals(A)
    theta = np.unique(np.concatenate([np.linspace(0.0, math.pi, 33), np.abs(np.angle(lam))]))
    n = A.shape[0]
    Z = np.exp(1j * theta)[:, None, None] * np.eye(n)[None] - A[None]
    R = np.linalg.inv(Z)
    out = []
    for M in directions:
        X = R @ M
        out.append(float(np.sqrt((X.real ** 2 + X.imag ** 2).sum(axis=(1, 2))).max()))
    return out


def _certified(centre: _Centre, half: NDArray[np.float64], eps: float) -> bool:
    """Small gain: ``||diag(sqrt(h)) V (zI - A0)^{-1} U diag(sqrt(h))||_inf < 1`` (module docstring)."""
    if not math.isfinite(eps):
        return False
    Us, Vs = [], []
    for h, Mj in zip(half, centre.directions):
        if h == 0 or not Mj.any():
            continue
        u, sv, vt = np.linalg.svd(Mj)
        r = int((sv > 1e-14 * sv[0]).sum())
        w = np.sqrt(h * sv[:r])
        Us.append(u[:, :r] * w[None, :])
        Vs.append(w[:, None] * vt[:r])
    n = centre.As.shape[0]
    if eps > 0:
        Us.append(math.sqrt(eps) * np.eye(n))
        Vs.append(math.sqrt(eps) * np.eye(n))
    if not Us:
        return True
    U, V = np.hstack(Us), np.vstack(Vs)
    # A lower bound first: the gain at the angles of the eigenvalues (and at z = +-1). If it reaches 1 the exact
    # test fails too (its value is at least any sampled one), so the cell is split without it.
    lam = np.linalg.eigvals(centre.As)
    z = np.exp(1j * np.unique(np.concatenate([[0.0, math.pi], np.abs(np.angle(lam))])))
    R = np.linalg.solve(z[:, None, None] * np.eye(n)[None] - centre.As[None], np.broadcast_to(U, (z.size, *U.shape)))
    if float(np.linalg.norm(V[None] @ R, 2, axis=(1, 2)).max()) >= 1.0:
        return False
    return discrete_hinf_below(centre.As, U, V)[0]


@dataclass(frozen=True)
class Cell:
    """A cell of the environment box: centre and half-widths per parameter ``(m_1..m_q, d_1..d_q, k_1..k_q)``.

    Attributes
    ----------
    centre, half
        Centre and half-widths.
    spectral_radius
        Of the loop at the centre.
    """

    centre: tuple[float, ...]
    half: tuple[float, ...]
    spectral_radius: float

    @property
    def low(self) -> tuple[float, ...]:
        """Lower corner."""
        return tuple(c - h for c, h in zip(self.centre, self.half))

    @property
    def high(self) -> tuple[float, ...]:
        """Upper corner."""
        return tuple(c + h for c, h in zip(self.centre, self.half))


@dataclass(frozen=True)
class BoxStability:
    """Coupled stability over an environment box (three-way verdict, module docstring).

    Attributes
    ----------
    verdict
        ``"stable"``, ``"unstable"`` or ``"undecided"``.
    box, deployment
        What was analysed.
    certified
        Number of certified cells (they cover the box when the verdict is ``"stable"``).
    evaluated
        Number of cells evaluated.
    unstable_point
        ``(mass, damping, stiffness)`` per port where the loop is unstable, or ``None``.
    unstable_radius
        Spectral radius there (``nan`` if none).
    undecided
        Cells neither certified nor shown unstable.
    worst_radius
        Largest spectral radius over the evaluated centres.
    drift_modes
        Free drive: the drift directions removed (at rest along a free axis no spring holds; module docstring).
    note
        Why the verdict is what it is when no cell was needed to say so (a free axis whose springs start at 0).
    """

    verdict: str
    box: EnvironmentBox
    deployment: Deployment
    certified: int
    evaluated: int
    unstable_point: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]] | None
    unstable_radius: float
    undecided: tuple[Cell, ...]
    worst_radius: float
    drift_modes: int = 0
    note: str = ""

    @property
    def stable(self) -> bool:
        """Certified stable over the whole box."""
        return self.verdict == "stable"

    def describe(self) -> str:
        """One sentence: the verdict and what it covers."""
        drift = (f"; free drive: {self.drift_modes} drift direction(s) at rest, their eigenvalue 1 removed"
                 if self.drift_modes else "")
        if self.verdict == "stable":
            return (f"stable with every environment of the box at {self.deployment.describe()} "
                    f"({self.certified} cells certified by the small-gain test{drift})")
        if self.verdict == "unstable":
            m, d, k = self.unstable_point  # type: ignore[misc]
            return (f"unstable with mass {list(m)}, damping {list(d)}, stiffness {list(k)} "
                    f"(spectral radius {self.unstable_radius:.6g}) at {self.deployment.describe()}")
        if self.note:
            return f"undecided: {self.note}"
        return (f"undecided: {len(self.undecided)} cells neither certified nor shown unstable "
                f"(largest spectral radius seen {self.worst_radius:.6g})")


def _sprung_free_ports(loop: SampledCoupledLoop, lo: NDArray[np.float64], hi: NDArray[np.float64]) -> list[int]:
    """The ports moved by a free-drive design's drift whose spring range starts at 0 and is not a point.

    With every spring of the box at 0 the drift is exact (:meth:`SampledCoupledLoop.drift`); the ports it
    moves are the nonzero rows of its port displacement. There the slow pole of a spring ``k`` is about
    ``1 - T k / b`` and tends to 1 as ``k -> 0``: no cover of cells certifies the face ``k = 0`` (module docstring).
    """
    q2 = loop.ports
    if not loop.free_drive or not np.any(hi[2 * q2:] > 0):
        return []
    A = loop.transition(lo[:q2], lo[q2:2 * q2], np.zeros(q2))
    V = loop.drift(A, np.zeros(q2))
    if V is None:
        return []
    P = loop.port_displacement(V)
    moved = np.abs(P).max(axis=1) > LEAK_TOL * max(float(np.abs(P).max()), np.finfo(float).tiny)
    return [i for i in range(q2) if moved[i] and lo[2 * q2 + i] == 0.0 and hi[2 * q2 + i] > 0.0]


def _linear_gains(loop: SampledCoupledLoop) -> NDArray[np.float64] | None:
    """``g_i = (Cd B2)_ii`` when ``Cd B2`` is diagonal with a positive diagonal (the coordinates ``(a, e, f)`` exist)."""
    G = loop.pieces.G
    d = np.diag(G).copy()
    off = G - np.diag(d)
    if d.size == 0 or np.any(d <= 0) or np.abs(off).max(initial=0.0) > 1e-14 * float(np.abs(d).max()):
        return None
    return d


def _image(c: NDArray[np.float64], h: NDArray[np.float64], g: NDArray[np.float64]
           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Centre and half-widths of a box containing the image of the cell ``c +- h`` under ``(m, d, k) -> (a, e, f)``.

    ``a = m / (1 + g m)`` is increasing in ``m``, ``nu = 1 / (1 + g m)`` decreasing; ``e = nu d`` and
    ``f = nu k`` with ``d, k >= 0`` lie between the products of the ends.
    """
    q = g.size
    m_lo, m_hi = c[:q] - h[:q], c[:q] + h[:q]
    nu_hi, nu_lo = 1.0 / (1.0 + g * m_lo), 1.0 / (1.0 + g * m_hi)
    lo = np.concatenate([m_lo * nu_hi, nu_lo * (c[q:2 * q] - h[q:2 * q]), nu_lo * (c[2 * q:] - h[2 * q:])])
    hi = np.concatenate([m_hi * nu_lo, nu_hi * (c[q:2 * q] + h[q:2 * q]), nu_hi * (c[2 * q:] + h[2 * q:])])
    return (lo + hi) / 2, np.maximum(hi - lo, 0.0) / 2


def _physical(x: NDArray[np.float64], g: NDArray[np.float64]) -> NDArray[np.float64]:
    """The environment ``(m, d, k)`` whose coordinates are ``x = (a, e, f)`` (``nu = 1 - g a``)."""
    q = g.size
    nu = 1.0 - g * x[:q]
    return np.concatenate([x[:q] / nu, x[q:2 * q] / nu, x[2 * q:] / nu])


def _encode(r: BoxStability) -> dict[str, Any]:
    return {"verdict": r.verdict, "certified": r.certified, "evaluated": r.evaluated,
            "unstable_point": None if r.unstable_point is None else [list(x) for x in r.unstable_point],
            "unstable_radius": r.unstable_radius, "worst_radius": r.worst_radius,
            "undecided": [[list(c.centre), list(c.half), c.spectral_radius] for c in r.undecided],
            "drift_modes": r.drift_modes, "note": r.note}


def _decoder(box: EnvironmentBox, deployment: Deployment) -> Callable[[dict[str, Any]], BoxStability]:
    def decode(d: dict[str, Any]) -> BoxStability:
        pt = d["unstable_point"]
        point = None if pt is None else tuple(tuple(float(v) for v in x) for x in pt)
        cells = tuple(Cell(tuple(map(float, c)), tuple(map(float, h)), float(r)) for c, h, r in d["undecided"])
        if d["verdict"] not in ("stable", "unstable", "undecided"):
            raise ValueError("not a verdict")
        return BoxStability(str(d["verdict"]), box, deployment, int(d["certified"]), int(d["evaluated"]),
                            point, float(d["unstable_radius"]), cells, float(d["worst_radius"]),  # type: ignore[arg-type]
                            int(d.get("drift_modes", 0)), str(d.get("note", "")))
    return decode


def box_stability(problem: AdmittanceProblem, controller: SS | Sampled, deployment: Deployment,
                  box: EnvironmentBox, *, max_depth: int = 24, max_cells: int = DEFAULT_MAX_CELLS) -> BoxStability:
    """Certify the sampled coupled loop stable over the whole environment box (module docstring).

    The result is stored in the cache of :mod:`admittance.envelope.cache`, keyed by every input and
    the code, and read back when the same box is certified again (``ADMITTANCE_CACHE=off``: never).

    Parameters
    ----------
    problem
        The problem (its plant is the robot).
    controller
        The deployed discrete controller at the deployment rate.
    deployment
        Rate, delay, filter, hold.
    box
        The environment box (one range per port).
    max_depth
        Largest number of bisections of one cell.
    max_cells
        Largest number of cells evaluated.

    Returns
    -------
    BoxStability

    Raises
    ------
    InvalidInputError
        If the box's port count is not the problem's.
    """
    from .cache import cached

    if box.ports != problem.plant.q2:
        raise InvalidInputError(f"the environment box has {box.ports} ports; the problem has {problem.plant.q2}")
    K = controller.system if isinstance(controller, Sampled) else controller
    period = controller.period if isinstance(controller, Sampled) else None
    parts = {"plant": [np.asarray(v, dtype=float) for v in problem.plant.matrices().values()],
             "controller": [np.asarray(M, dtype=float) for M in K], "period": period,
             "deployment": [deployment.rate, deployment.delay_samples, deployment.filter_cutoff,
                            deployment.filter_order, deployment.hold],
             "box": [list(b) for b in box.bounds()], "max_depth": int(max_depth), "max_cells": int(max_cells)}
    return cached("box", parts, lambda: _box_stability(problem, controller, deployment, box, max_depth=max_depth,
                                                       max_cells=max_cells),
                  _encode, _decoder(box, deployment))


@with_blas_policy(problem_order)
def _box_stability(problem: AdmittanceProblem, controller: SS | Sampled, deployment: Deployment,
                   box: EnvironmentBox, *, max_depth: int = 24, max_cells: int = DEFAULT_MAX_CELLS) -> BoxStability:
    """:func:`box_stability` without the cache (its parameters)."""
    q2 = problem.plant.q2
    if box.ports != q2:
        raise InvalidInputError(f"the environment box has {box.ports} ports; the problem has {q2}")
    spring = any(hi > 0 for _, hi in box.stiffness)
    heavy = any(hi > 0 for _, hi in box.mass)
    loop = SampledCoupledLoop(problem, controller, deployment, stiffness=spring, mass=heavy)
    lo, hi = (np.array(b, dtype=float) for b in box.bounds())
    unit = 1.0 + ENVELOPE_ROUNDING

    def split(p: NDArray[np.float64]) -> tuple[Matrix, Matrix, Matrix]:
        return p[:q2], p[q2:2 * q2], p[2 * q2:]

    # Free drive: the drift exact at the box's centre is exact on the whole box (no spring there acts on it; a port
    # with a spring range [0, k] has k / 2 at the centre), so every cell is certified on the quotient by it.
    # (decided by the structure, SampledCoupledLoop.drift: the drift's ports have no spring in the whole box).
    drift = loop.drift(loop.transition(*split((lo + hi) / 2)), split(hi)[2])
    nd = 0 if drift is None else drift.shape[1]
    sprung = _sprung_free_ports(loop, lo, hi)
    if sprung:
        return BoxStability("undecided", box, deployment, 0, 0, None, math.nan, (), math.nan, 0,
                            f"free drive: a spring from 0 acts on the free axis of port(s) {sprung}; its slow pole "
                            "(about 1 - T k / b) tends to 1 as the spring vanishes, so no cover of cells certifies that "
                            "face (with no spring there, the drift is removed and the box can be certified; or start the "
                            "spring range above 0)")
    g = _linear_gains(loop)
    if g is not None:  # the box's own centre first: where it is unstable it is the natural environment to name
        c0 = (lo + hi) / 2
        A0 = loop.transition(*split(c0))
        r0 = loop.radius(A0, split(hi)[2])
        if r0 > unit:
            m, d, k = (tuple(float(v) for v in x) for x in split(c0))
            return BoxStability("unstable", box, deployment, 0, 1, (m, d, k), r0, (), r0, nd)
    stack = [((lo + hi) / 2, (hi - lo) / 2, 0)]
    certified = evaluated = 0
    undecided: list[Cell] = []
    worst = 0.0
    while stack:
        c, h, depth = stack.pop()
        evaluated += 1
        if g is None:
            cl, hl, point = c, h, c
        else:  # the cell's image in (a, e, f), where W is linear, and the environment at its centre
            cl, hl = _image(c, h, g)
            point = _physical(cl, g)
        cen = _centre(loop, *split(cl), linear=g is not None, drift=drift)
        worst = max(worst, cen.rho)
        inside = bool(np.all(point >= lo - 1e-12 * np.maximum(1.0, abs(lo)))
                      and np.all(point <= hi + 1e-12 * np.maximum(1.0, abs(hi))))
        if cen.rho > unit and inside:
            m, d, k = (tuple(float(v) for v in x) for x in split(point))
            return BoxStability("unstable", box, deployment, certified, evaluated, (m, d, k), cen.rho,
                                tuple(undecided), worst, nd)
        hm, hd, hk = (float(x.max(initial=0.0)) for x in split(hl))
        ok = False
        if cen.rho < 1.0 - ENVELOPE_ROUNDING:
            ok = _certified(cen, hl, perturbation_bound(cen, hm, hd, hk) * cen.eps_scale) if hl.any() else True
        if ok:
            certified += 1
            continue
        if depth >= max_depth or evaluated + len(stack) + 2 > max_cells or not h.any():
            undecided.append(Cell(tuple(map(float, c)), tuple(map(float, h)), cen.rho))
            continue
        # Bisect the parameter with the largest half-width times its first-order gain (estimated on a coarse
        # grid of the circle: this only chooses the split, the test above decides).
        est = _gain_estimates(cen.As, cen.directions)
        j = int(np.argmax([hj * e if hj > 0 else 0.0 for hj, e in zip(h, est)]))
        h2 = h.copy()
        h2[j] /= 2
        for sign in (-1.0, 1.0):
            c2 = c.copy()
            c2[j] += sign * h2[j]
            stack.append((c2, h2, depth + 1))
    verdict = "stable" if not undecided else "undecided"
    note = ""
    if undecided and not loop.free_drive and free_directions(problem.desired.Ad):
        note = (f"{len(undecided)} cells neither certified nor shown unstable; free drive, but the controller's drift "
                "was not recognised (states [x_hat; x_d; x_q] of admittance.controller.sampled_controller expected), "
                "so its eigenvalue 1 stays in the loop")
    return BoxStability(verdict, box, deployment, certified, evaluated, None, math.nan, tuple(undecided), worst, nd,
                        note)
