"""Feed-forward designed for the deployment rate: the sampled closed loop passive at that rate.

The continuous design of (14) puts ``T_z2w2`` on the passivity boundary (the margin
of a strictly proper velocity admittance is exactly 0, at infinity), and sampling
moves it across: on ``examples/two_link.toml`` the sampled admittance of
:func:`admittance.sampled.sampled_passivity` (zero-order hold, sample-averaged
velocity) has margin ``-2.1e-5`` at 1 kHz, and no rate makes it passive. This module
re-chooses ``(F_d, F_w2)`` for one rate, keeping ``(F, L, Q)`` (so Theorem 1 and
Theorem 2 are untouched), as the convex program

.. math::

    \\min_{F_d, F_{w_2}} \\sum_k \\|T_{z_1 w_2}(j\\omega_k) - T^\\star_{z_1 w_2}(j\\omega_k)\\|_F^2
    \\quad\\text{s.t.}\\quad
    G_T(e^{j\\omega T}) + G_T(e^{j\\omega T})^H \\succeq 0 \\;\\; \\forall \\omega \\in [0, \\pi/T],

where ``G_T`` is the sampled closed-loop admittance with the deployed controller
(:func:`admittance.controller.sampled_controller`). Both maps are affine in
``theta = (F_d, F_w2)``: the desired model ``x_d`` is driven by ``w2`` alone, so
the feed-forward ``F_d x_d + F_w2 w2`` is a series block in front of a loop that does
not depend on it; the affinity is checked numerically on every problem. The program
is solved on a frequency grid (an SDP handed to Clarabel); the gains are then
checked with the *exact* discrete positive-real test
(:func:`admittance.sampled.sampled_passivity`), its violating frequency is added to
the grid, and the program re-solved (a cutting-plane method), tightening the
sampled constraints by a small fraction of their size if the cuts alone do not
reach an exactly passive answer. Only the exact test's verdict is returned, with
the exact ``||T_z1w2||_inf`` of the new gains.

The grid program is a relaxation: if it is infeasible, no ``(F_d, F_w2)`` makes
the loop passive at that rate with this ``(F, L, Q)``. Nor does any when the
sampled loop is unstable, since its poles do not depend on the feed-forward (the
feedback ``F``, the observer and ``Q`` are too fast for the rate). In both cases
:class:`RateInfeasibleError` names the lowest rate at which a design exists
(found by bisection on the rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._lti import SS
from ..exceptions import InfeasibleError, InvalidInputError, NumericalError
from ..tolerances import AFFINITY_RTOL, SAMPLED_FACE_RATIO
from ..tolerances import RATE_TIGHTENING as TIGHTENING

if TYPE_CHECKING:  # pragma: no cover
    from ..sampled import SampledPassivity
    from ..synthesis import Design

__all__ = ["RateDesign", "RateInfeasibleError", "rate_aware_design", "lowest_workable_rate", "change_text"]

Matrix = NDArray[np.float64]

#: Frequencies of the sampled-passivity grid (log-spaced up to the Nyquist frequency).
GRID_POINTS = 240
#: Frequencies of the norm grid (the objective; the exact norm of the result is reported).
NORM_POINTS = 48
#: Cutting-plane rounds at each tightening level.
MAX_CUTS = 3


def change_text(before: float, after: float, digits: int = 6) -> str:
    """``"before -> after"`` with enough significant digits to show that they differ (at least ``digits``, at most 17).

    Parameters
    ----------
    before, after
        The two values.
    digits
        Fewest significant digits.

    Returns
    -------
    str

    Examples
    --------
    >>> change_text(1.577471, 1.577474)
    '1.577471 -> 1.577474'
    >>> change_text(2.0, 2.0)
    '2 -> 2 (unchanged)'
    """
    if before == after:
        return f"{before:.{digits}g} -> {after:.{digits}g} (unchanged)"
    for n in range(digits, 18):
        a, b = f"{before:.{n}g}", f"{after:.{n}g}"
        if a != b:
            return f"{a} -> {b}"
    return f"{before!r} -> {after!r}"


class RateInfeasibleError(InfeasibleError):
    """No feed-forward makes the sampled loop passive at the requested rate.

    Parameters
    ----------
    message
        What failed.
    rate
        The requested rate [Hz].
    lowest
        The lowest rate [Hz] at which a passive design exists, or ``None`` if none
        was found up to the search limit.
    """

    def __init__(self, message: str, rate: float, lowest: float | None) -> None:
        super().__init__(message)
        self.rate = rate
        self.lowest = lowest


@dataclass(frozen=True)
class RateDesign:
    """A design whose sampled closed loop is passive at ``rate``.

    Attributes
    ----------
    design
        The design (the input one when it already was passive at ``rate``;
        otherwise the same ``(F, L, Q)`` with new ``(F_d, F_w2)``, its Theorem 2
        checks and continuous passivity recomputed).
    rate
        Sampling rate [Hz].
    sampled
        Exact sampled-data passivity of the deployed loop at ``rate``.
    redesigned
        Whether the feed-forward was re-chosen for the rate.
    hinf_z1w2_continuous_design
        ``||T_z1w2||_inf`` of the continuous optimum of (14), for comparison.
    note
        What was done, in one sentence.
    """

    design: "Design"
    rate: float
    sampled: "SampledPassivity"
    redesigned: bool
    hinf_z1w2_continuous_design: float
    note: str


def _check_rate(rate: float) -> float:
    if not (isinstance(rate, (int, float)) and not isinstance(rate, bool) and math.isfinite(rate) and rate > 0):
        raise InvalidInputError(f"rate must be a positive number of Hz; found {rate!r}")
    return float(rate)


def _gains(design: "Design", theta: NDArray[np.float64]) -> tuple[Matrix, Matrix]:
    """``(F_d, F_w2)`` of the free parameters (:func:`admittance.freedrive.gain_map`: ``F_d`` on ``n_d`` states,
    its drift part fixed for a free-drive desired model)."""
    from ..freedrive import gain_map

    return gain_map(design.problem, design.nominal.F).gains(theta)


def _response(sys: SS, points: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Frequency response of ``sys`` at each complex point (``(K, outputs, inputs)``)."""
    A, B, C, D = sys
    n = A.shape[0]
    if n == 0:
        return np.repeat(D[None].astype(complex), len(points), axis=0)
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:  # diagonalizable and well conditioned: one decomposition for all points
        CV, VB = C @ V, np.linalg.solve(V, B)
        return np.einsum("ik,pk,kj->pij", CV, 1.0 / (points[:, None] - lam[None, :]), VB) + D
    I = np.eye(n)
    return np.array([C @ np.linalg.solve(z * I - A, B) + D for z in points])


class _Affine:
    """Frequency responses affine in the gains: ``G(theta) = G0 + sum_i theta_i G_i`` on a grid."""

    def __init__(self, design: "Design", rate: float) -> None:
        from .._lti import Sampled
        from ..closedloop import nominal_maps
        from ..controller import sampled_controller
        from ..sampled import sampled_admittance

        self.design, self.rate = design, rate
        pb = design.problem
        P = pb.plant
        from ..freedrive import finite_sampled_loop, gain_map

        self.gm = gain_map(pb, design.nominal.F)
        free = self.gm.Ls.shape[0] < pb.nd
        self.npar = self.gm.npar
        N, R = design.nominal, design.robust
        T = 1.0 / rate

        def sampled(theta: NDArray[np.float64]) -> SS:
            Fd, Fw2 = self.gm.gains(theta)
            K = Sampled(sampled_controller(pb, N.F, N.L, Fd, Fw2, R.Q, T), T)
            Gd = sampled_admittance(pb, K, rate)
            # Free drive: the desired model's drift (eigenvalue 1, unobservable) removed before the responses.
            return (finite_sampled_loop(pb, Gd) or Gd) if free else Gd

        def continuous(theta: NDArray[np.float64]) -> SS:
            Fd, Fw2 = self.gm.gains(theta)
            return nominal_maps(pb, N.F, Fd, Fw2)[0]

        self._sampled, self._continuous = sampled, continuous
        FF = design.feedforward
        self.theta0 = self.gm.theta(FF.Fd, FF.Fw2)
        # Grid: from well below the slowest mode to the Nyquist frequency.
        poles = np.abs(np.linalg.eigvals(pb.desired.Ad))
        poles = poles[poles > 1e-9 * poles.max()] if poles.max() > 0 else poles  # a free drive's drift: no pole of the maps
        lo = max(1e-3, 0.05 * float(poles.min()))
        nyq = math.pi * rate
        self.wd = np.unique(np.concatenate([np.geomspace(lo, nyq * (1 - 1e-6), GRID_POINTS), [nyq]]))
        fast = float(np.abs(np.linalg.eigvals(P.A + P.B3 @ N.F)).max())
        self.wc = np.unique(np.concatenate([[0.0], np.geomspace(lo, 100 * max(fast, poles.max()), NORM_POINTS)]))
        self._build()

    def _basis(self, fn, points: NDArray[np.complex128]) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        zero = np.zeros(self.npar)
        G0 = _response(fn(zero), points)
        Gi = np.stack([_response(fn(e), points) - G0 for e in np.eye(self.npar)])
        return G0, Gi

    def _build(self) -> None:
        T = 1.0 / self.rate
        self.zd = np.exp(1j * self.wd * T)
        self.Gd0, self.Gdi = self._basis(self._sampled, self.zd)
        self.Gc0, self.Gci = self._basis(self._continuous, 1j * self.wc)
        # Affinity in theta, checked at a random point of the gains' own scale.
        rng = np.random.default_rng(0)
        theta = self.theta0 * (1 + rng.standard_normal(self.npar))
        direct = _response(self._sampled(theta), self.zd)
        model = self.Gd0 + np.einsum("i,ikab->kab", theta, self.Gdi)
        err = float(np.abs(direct - model).max() / max(np.abs(direct).max(), 1e-300))
        if not err <= AFFINITY_RTOL:
            raise NumericalError(
                f"the sampled admittance is not affine in (Fd, Fw2) to {AFFINITY_RTOL:g} (error {err:.2g}); "
                "the rate-aware design cannot be posed")

    def add(self, w: float) -> None:
        """Add the sampled-passivity constraint at ``w`` rad/s and its neighbours."""
        nyq = math.pi * self.rate
        new = np.array([v for v in (w, w * (1 - 1e-3), w * (1 + 1e-3)) if 0 < v <= nyq])
        new = new[np.min(np.abs(new[:, None] - self.wd[None, :]), axis=1) > 1e-9 * nyq] if new.size else new
        if not new.size:
            return
        z = np.exp(1j * new / self.rate)
        G0, Gi = self._basis(self._sampled, z)
        self.wd = np.concatenate([self.wd, new])
        self.zd = np.concatenate([self.zd, z])
        self.Gd0 = np.concatenate([self.Gd0, G0])
        self.Gdi = np.concatenate([self.Gdi, Gi], axis=1)


def _embed(X: NDArray[np.complex128]) -> Matrix:
    """Real symmetric embedding of a Hermitian matrix (PSD iff ``X`` is)."""
    return np.block([[X.real, -X.imag], [X.imag, X.real]])


def _svec_index(k: int) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Clarabel's PSD triangle order: upper triangle by columns, off-diagonals scaled by sqrt(2)."""
    rows, cols = [], []
    for j in range(k):
        for i in range(j + 1):
            rows.append(i)
            cols.append(j)
    r, c = np.array(rows), np.array(cols)
    return r, c, np.where(r == c, 1.0, math.sqrt(2.0))


#: Congruence scaling of unbalanced sampled-passivity blocks (:data:`admittance.tolerances.SAMPLED_FACE_RATIO`).
FACE_RATIO = SAMPLED_FACE_RATIO


def _face_scaling(H0: NDArray[np.complex128], Hi: list[NDArray[np.complex128]]) -> NDArray[np.complex128] | None:
    """A Hermitian positive definite ``S`` making every direction of ``S H S`` of one size, or ``None`` if balanced.

    ``S = V diag((lam / lam_max)^(-1/4)) V^H`` from ``sum H H^H = V diag(lam) V^H`` (the terms' common
    size per direction); a congruence, so ``S H S >= 0`` iff ``H >= 0``: the feasible set is unchanged.
    """
    M = H0 @ H0.conj().T + sum(h @ h.conj().T for h in Hi)
    lam, V = np.linalg.eigh((M + M.conj().T) / 2)
    top = float(lam.max())
    if top <= 0 or lam.min() >= FACE_RATIO * top:
        return None
    sc = (np.maximum(lam, 1e-24 * top) / top) ** -0.25
    return (V * sc) @ V.conj().T


def _solve(aff: _Affine, scale: NDArray[np.float64], eps: float) -> NDArray[np.float64] | None:
    """The grid program in ``phi`` (``theta = theta0 + scale * phi``); ``None`` if infeasible.

    Objective: the frequency-gridded least-squares change of ``T_z1w2`` from the
    continuous optimum, ``sum_k ||T_z1w2(j w_k; theta) - T_z1w2(j w_k; theta0)||_F^2``
    (a quadratic form in ``phi``); constraints: ``G + G^H >= eps * size * I`` at every
    sampled-passivity frequency, each block scaled by its size.
    """
    import clarabel

    npar = aff.npar
    A_rows, b_all, cones = [], [], []
    th0 = aff.theta0
    # Quadratic objective: P_ij = 2 Re sum_k <scale_i N_i(w_k), scale_j N_j(w_k)>.
    Nv = (aff.Gci * scale[:, None, None, None]).reshape(npar, -1)
    P = 2 * np.real(Nv.conj() @ Nv.T) / Nv.shape[1]
    P = (P + P.T) / 2
    q2 = aff.Gd0.shape[1]
    k2 = 2 * q2
    r, c, w = _svec_index(k2)
    Gth0 = aff.Gd0 + np.einsum("i,ikab->kab", th0, aff.Gdi)
    for k in range(len(aff.wd)):
        H0 = Gth0[k] + Gth0[k].conj().T
        Hi = [scale[i] * (aff.Gdi[i, k] + aff.Gdi[i, k].conj().T) for i in range(npar)]
        size = max(np.abs(Gth0[k]).max(), max(np.abs(h).max() for h in Hi) / 2, 1e-300)
        Sc = _face_scaling(H0 / size, [h / size for h in Hi])
        if Sc is not None:  # directions where every term is tiny (a partial zero at DC) scaled up
            H0, Hi = Sc @ H0 @ Sc, [Sc @ h @ Sc for h in Hi]
        S0 = _embed(H0) / size - eps * np.eye(k2)
        Sx = np.stack([_embed(h) / size for h in Hi])
        b_all.append(w * S0[r, c])
        A_rows.append(-(w[None, :] * Sx[:, r, c]).T)
        cones.append(clarabel.PSDTriangleConeT(k2))
    A = sp.csc_matrix(np.vstack(A_rows))
    b = np.concatenate(b_all)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = 1e-10
    settings.tol_feas = 1e-10
    sol = clarabel.DefaultSolver(sp.csc_matrix(np.triu(P)), np.zeros(npar), A, b, cones, settings).solve()
    status = str(sol.status)
    if status in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
        return None
    if status not in ("Solved", "AlmostSolved"):
        raise NumericalError(f"the rate-aware feed-forward program failed (Clarabel status {status})")
    return np.asarray(sol.x[:npar])


def _with_gains(design: "Design", theta: NDArray[np.float64], note: str) -> "Design":
    """``design`` with new feed-forward gains: continuous maps, passivity and Theorem 2 recomputed."""
    from ..analysis import hinf_norm, passivity
    from ..closedloop import nominal_maps
    from ..controller import assemble_controller
    from ..feedforward import FeedforwardDesign
    from ..verification import check_theorem2

    pb, N, R, FF = design.problem, design.nominal, design.robust, design.feedforward
    Fd, Fw2 = _gains(design, theta)
    Tz1, Tz2 = nominal_maps(pb, N.F, Fd, Fw2)
    hinf, peak = hinf_norm(Tz1)
    pas = passivity(Tz2)
    ff = FeedforwardDesign(
        Fd=Fd, Fw2=Fw2, hinf_z1w2=float(hinf), peak_frequency=float(peak), lower_bound=FF.lower_bound,
        lower_bound_source=FF.lower_bound_source, passive=bool(pas.passive), passivity_margin=float(pas.margin),
        passivity_frequency=float(pas.frequency), solver=f"{FF.solver}; re-solved for the rate (clarabel, sampled KYP grid)",
        method=FF.method, solver_objective=FF.solver_objective, tightened=True,
        note="; ".join(x for x in (FF.note, note) if x), iterations=FF.iterations)
    return replace(
        design, feedforward=ff,
        controller=assemble_controller(pb, N.F, N.L, Fd, Fw2, R.Q),
        nominal_controller=assemble_controller(pb, N.F, N.L, Fd, Fw2),
        theorem2=check_theorem2(pb, N, Fd, Fw2, R), admittance=Tz2, admittance_passivity=pas)


def _attempt(design: "Design", rate: float) -> tuple[NDArray[np.float64], "SampledPassivity", str] | None:
    """Gains exactly passive at ``rate`` by the cutting-plane grid program; ``None`` if the relaxation is infeasible."""
    from .._lti import Sampled
    from ..controller import sampled_controller
    from ..sampled import sampled_passivity

    aff = _Affine(design, rate)
    pb, N, R = design.problem, design.nominal, design.robust
    T = 1.0 / rate
    scale = 1.0 / np.maximum(np.abs(aff.Gci).max(axis=(1, 2, 3)), 1e-300)
    sp_ = None
    for eps in TIGHTENING:
        for _ in range(MAX_CUTS):
            phi = _solve(aff, scale, eps)
            if phi is None:
                if eps == 0.0:
                    return None  # the relaxation is infeasible: no gains pass even on the grid
                break  # this tightening is too much; the next level will not do better
            theta = aff.theta0 + scale * phi
            Fd, Fw2 = aff.gm.gains(theta)
            sp_ = sampled_passivity(pb, Sampled(sampled_controller(pb, N.F, N.L, Fd, Fw2, R.Q, T), T), rate)
            if sp_.passive:
                how = "" if eps == 0.0 else f", sampled constraints tightened by {eps:g} of their size"
                return theta, sp_, (f"feed-forward re-chosen for {rate:g} Hz: T_z1w2 nearest the continuous optimum subject to "
                                    "sampled-data passivity at that rate for forces held over each sample "
                                    f"({len(aff.wd)} frequencies{how})")
            if not sp_.stable:
                break
            aff.add(sp_.frequency)
        if phi is None:
            break
    last = "" if sp_ is None else f" (last margin {sp_.margin:.3g} at {sp_.frequency:.4g} rad/s)"
    raise NumericalError(
        f"the rate-aware feed-forward at {rate:g} Hz did not reach an exactly passive sampled loop{last}; "
        "try a higher rate")


def lowest_workable_rate(design: "Design", start: float, *, rtol: float = 0.005,
                         limit: float | None = None) -> float | None:
    """Lowest rate [Hz] at which some feed-forward makes the sampled loop passive (bisection in log rate).

    Parameters
    ----------
    design
        The continuous design (its ``F, L, Q`` are kept).
    start
        A rate at which no design exists [Hz]; the search goes upwards from it.
    rtol
        Relative accuracy of the threshold.
    limit
        Highest rate tried [Hz]; :data:`admittance.sampled.MAX_RATE` by default.

    Returns
    -------
    float or None
        The rate, or ``None`` if no rate up to ``limit`` works.
    """
    from ..sampled import MAX_RATE, sampled_passivity

    limit = MAX_RATE if limit is None else limit

    def ok(r: float) -> bool:
        sp0 = sampled_passivity(design.problem, design.sampled_controller(r), r)
        if not sp0.stable:
            return False  # the loop's poles do not depend on (Fd, Fw2)
        if sp0.passive:
            return True
        try:
            return _attempt(design, r) is not None
        except NumericalError:
            return False

    lo, hi = start, start * 2
    while not ok(hi):
        lo, hi = hi, hi * 2
        if hi > limit:
            return None
    while hi / lo > 1 + rtol:
        mid = math.sqrt(lo * hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi


def rate_aware_design(design: "Design", rate: float) -> RateDesign:
    """A design whose deployed (sampled) closed loop is passive at ``rate`` Hz.

    If the design's sampled loop already passes the exact discrete positive-real
    test at ``rate`` it is returned unchanged; otherwise ``(F_d, F_w2)`` are re-chosen
    by the sampled-constrained program of this module's docstring.

    Parameters
    ----------
    design
        A continuous design (:func:`admittance.design`).
    rate
        Deployment sampling rate [Hz].

    Returns
    -------
    RateDesign

    Raises
    ------
    InvalidInputError
        ``rate`` not a positive number.
    RateInfeasibleError
        No ``(F_d, F_w2)`` makes the sampled loop passive at ``rate`` (the
        frequency-gridded relaxation is infeasible); ``exc.lowest`` is the lowest
        workable rate, or ``None``.
    NumericalError
        The program failed, or its gains could not be made exactly passive.
    """
    from ..sampled import sampled_passivity

    rate = _check_rate(rate)
    base = design.feedforward.hinf_z1w2
    sp0 = sampled_passivity(design.problem, design.sampled_controller(rate), rate)
    if sp0.passive:
        return RateDesign(design, rate, sp0, False, base,
                          f"the continuous design is passive sampled at {rate:g} Hz for forces held over each sample")
    found = _attempt(design, rate) if sp0.stable else None
    if found is None:
        lowest = lowest_workable_rate(design, rate)
        where = (f"the lowest rate at which a passive design exists is {lowest:.4g} Hz" if lowest is not None
                 else "no rate up to the largest tried admits one")
        why = (f"the sampled loop is unstable (spectral radius {sp0.spectral_radius:.4g}; (F, L, Q) are too fast "
               "for this rate, whatever the feed-forward)" if not sp0.stable else
               f"the sampled-passivity program is infeasible; margin of the continuous design {sp0.margin:.3g} "
               f"at {sp0.frequency:.4g} rad/s")
        raise RateInfeasibleError(
            f"no feed-forward (Fd, Fw2) makes the sampled closed loop passive at {rate:g} Hz: {why}; {where}",
            rate, lowest)
    theta, sp1, note = found
    new = _with_gains(design, theta, note)
    return RateDesign(new, rate, sp1, True, base, note + f"; ||T_z1w2||_inf {change_text(base, new.feedforward.hinf_z1w2)}")
