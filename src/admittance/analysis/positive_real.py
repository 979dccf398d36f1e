"""Exact passivity test and passivity indices of a square continuous-time LTI system.

A stable ``G`` is passive (positive real) iff ``G(jw) + G(jw)^H >= 0`` for all
``w`` (the paper's Lemma 1, Brogliato et al. 2007, Theorem 2.25). With
imaginary-axis poles (the paper's Remark 1) ``G`` is positive real iff those
poles are simple with Hermitian positive semidefinite residues and the
inequality holds away from them (Anderson & Vongpanitlerd 1973, Section 5.1;
Brogliato et al. Theorem 2.48). :func:`passivity` decides this exactly:

1. the poles come from a Schur form of ``A``; one in the open right half-plane
   means not passive;
2. imaginary-axis modes are split off with an ordered real Schur form and a
   Sylvester equation, ``G = G_axis + G_s``; per axis frequency the modes are
   isolated again (ordered complex Schur + Sylvester) to read the Laurent
   coefficients ``C N^k B`` (simple pole iff they vanish for ``k >= 1``) and
   the residue ``C B``. A Hermitian residue makes ``G_axis`` lossless on the
   axis, so ``G + G^H = G_s + G_s^H`` there;
3. the margin ``min_w lambda_min(G_s(jw) + G_s(jw)^H)`` is a level-set
   iteration (:mod:`._levelset`) on ``Pi = [[0, I], [I, -mu I]]``, whose pencil
   needs no inverse of ``D + D'`` (strictly proper ``G`` is the common case
   here: the velocity admittance ``s/(m s^2 + b s + k)``);
4. the output index ``rho`` uses ``Pi = [[-2 rho I, I], [I, 0]]`` and the
   pointwise value ``rho(w) = lambda_min(G(jw)^{-1} + G(jw)^{-H}) / 2`` (the
   same congruence as ``G + G^H - 2 rho G^H G``); at ``w = 0`` and ``w = inf``,
   where ``G`` may vanish, its limit is taken from the Laurent coefficients;
5. the relative index is the H-infinity norm of the Cayley transform
   ``(I - G)(I + G)^{-1} = 2 (I + G)^{-1} - I``; ``G`` is passive iff it is
   at most 1 (Zhou, Doyle & Glover 1996, Section 13.4, for the Cayley map of
   positive real to bounded real).

MATLAB's ``getPassiveIndex`` returns ``-Inf`` for the output index of
``s/(s^2 + 0.2 s + 1)``; the value is 0.2 (``Re(1/G(jw)) = 0.2`` for every
``w``), which the Laurent limits at ``w = 0`` and ``w = inf`` reproduce.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from .._lti import SS, pole_margin, ss_data
from .._threads import system_order, with_blas_policy
from ..exceptions import InvalidInputError, NumericalError
from ..tolerances import LEVELSET_RTOL as _RTOL
from ..tolerances import PASSIVITY_AXIS_TOL as AXIS_TOL
from ..tolerances import PASSIVITY_RTOL, RESIDUE_TOL
from ..tolerances import TRUSTED_ERROR as _TRUST
from ._axis_poles import AxisCluster, axis_clusters, hermitian_part, lossless_part, ordered_split, schur_select
from ._levelset import (
    CrossingSolver,
    FrequencyResponse,
    balance,
    candidate_frequencies,
    maximize_on_axis,
    min_eig_hermitian_part,
    sigma_max,
)
from .norms import _hinf

__all__ = ["PassivityResult", "passivity", "passivity_verdict", "AXIS_TOL", "RESIDUE_TOL"]

_EPS = float(np.finfo(float).eps)
_TINY = float(np.finfo(float).tiny)


@dataclass(frozen=True)
class PassivityResult:
    """Verdict and indices of :func:`passivity`.

    Frequencies are in rad/s, ``math.inf`` meaning the limit ``w -> inf``; on
    ties the value at infinity is reported.

    Attributes
    ----------
    passive
        ``G`` is passive (positive real), to within ``tol``.
    margin
        ``min over w in [0, inf] of lambda_min(G(jw) + G(jw)^H)`` (axis poles
        with Hermitian residues excluded, since they add nothing on the axis);
        ``-inf`` if no feed-through shift can make ``G`` passive (a pole in the
        open right half-plane, or an axis pole that is not simple or has a
        non-Hermitian or indefinite residue).
    frequency
        Where the margin is attained (for ``-inf``: ``|Im|`` of the offending pole).
    input_index
        ``nu = margin / 2``: the largest ``nu`` with ``G - nu I`` passive.
    input_frequency
        Same as ``frequency``.
    output_index
        ``rho``: the largest ``rho`` with ``G + G^H >= 2 rho G^H G`` on the axis.
        ``0`` for a passive ``G`` with axis poles (``rho(w) -> 0`` at the pole);
        ``nan`` if ``G`` has a right half-plane pole or fails the axis-pole
        conditions (the axis test does not characterize it then), or if
        ``G(jw)`` is singular at every frequency; ``-inf`` if it is unbounded
        below (for example ``CB`` not symmetric for strictly proper ``G``);
        ``nan`` if not computed (``passivity(G, indices=False)``).
    output_frequency
        Where ``rho`` is attained (``nan`` with ``output_index``).
    relative_index
        ``R = ||(I - G)(I + G)^{-1}||_inf``; passive iff ``R <= 1``; ``inf`` if
        ``(I + G)^{-1}`` is unstable, has an imaginary-axis pole or is improper
        (``I + D`` singular); ``nan`` if not computed (``indices=False``).
    relative_frequency
        Where ``R`` is attained (for ``inf``: ``|Im|`` of the offending pole;
        ``nan`` with ``relative_index``).
    reason
        One sentence explaining the verdict.
    tolerance
        Absolute tolerance ``T`` behind :attr:`verdict` when the margin is
        negative: the rounding level of ``lambda_min(G + G^H)`` at the margin
        frequency, ``8 (n + 1) eps ||C|| ||(jwI - A)^{-1}|| ||B||`` (``2 eps ||D||``
        at infinity) plus the level set's accuracy, computed in the realization
        tested, or ``tol * scale`` when the margin is below ``-T`` yet within the
        relative tolerance ``tol`` (then that is the tolerance the verdict rests on);
        ``0`` when the margin is not negative, ``nan`` when not measured.
    """

    passive: bool
    margin: float
    frequency: float
    input_index: float
    input_frequency: float
    output_index: float
    output_frequency: float
    relative_index: float
    relative_frequency: float
    reason: str
    tolerance: float = math.nan

    @property
    def verdict(self) -> str:
        """The verdict in words, one rule for every report.

        ``"passive"`` only for a margin that is not negative; ``"passive within
        tolerance T"`` (``T`` = :attr:`tolerance`) for a negative margin the test
        accepts; ``"not passive"`` otherwise.
        """
        return passivity_verdict(self.passive, self.margin, self.tolerance)


def passivity_verdict(passive: bool, margin: float, tolerance: float) -> str:
    """``"passive"``, ``"passive within tolerance T"`` or ``"not passive"``: the verdict rule of every report.

    Parameters
    ----------
    passive
        The verdict of the test (margin at least minus its tolerance).
    margin
        ``min_w lambda_min(G + G^H)`` (continuous time) or its unit-circle analogue.
    tolerance
        The absolute tolerance the verdict rests on when ``margin < 0``.

    Returns
    -------
    str
        A bare ``"passive"`` only for a margin that is not negative.

    Examples
    --------
    >>> passivity_verdict(True, 0.0, 0.0), passivity_verdict(True, -4.7e-11, 2e-10)
    ('passive', 'passive within tolerance 2e-10')
    >>> passivity_verdict(False, -1.0, 1e-12)
    'not passive'
    """
    if not passive:
        return "not passive"
    if margin >= 0:
        return "passive"
    return f"passive within tolerance {tolerance:.2g}"


def _rounding_level(sys: SS, w: float, accuracy: float) -> float:
    """Rounding level of ``lambda_min(G(jw) + G(jw)^H)`` as computed from the realization ``sys``.

    A backward-stable solve of ``(jwI - A) X = B`` makes ``C X`` accurate to about
    ``(n + 1) eps ||C|| ||(jwI - A)^{-1}|| ||B||`` (the size of the terms that cancel
    where ``G`` vanishes, e.g. at DC for a velocity admittance); the Hermitian part
    doubles it, and a factor 4 covers the norms' own slack. ``accuracy`` is the
    level set's certified accuracy of the minimum.
    """
    A, B, C, D = sys
    n = A.shape[0]
    if n == 0 or math.isinf(w):
        return 2 * _EPS * float(np.linalg.norm(D, 2)) + accuracy
    smin = float(np.linalg.svd(1j * w * np.eye(n) - A, compute_uv=False)[-1])
    if not smin > 0:
        return math.inf
    terms = float(np.linalg.norm(C, 2)) * float(np.linalg.norm(B, 2)) / smin + float(np.linalg.norm(D, 2))
    return 8.0 * (n + 1) * _EPS * terms + accuracy


def _fmt_pole(w: float) -> str:
    return "s = 0" if w == 0 else f"s = +/-{w:.6g}j"


def _fmt_w(w: float) -> str:
    return "as w -> inf" if math.isinf(w) else f"at w = {w:.6g} rad/s"


# ---------------------------------------------------------------------------
# Margin
# ---------------------------------------------------------------------------

def _margin(sys: SS, tol: float, fr: FrequencyResponse | None = None) -> tuple[float, float, float]:
    """``(margin, frequency, scale)`` of a stable ``sys``; ``scale`` estimates ``||G||_inf``."""
    A, B, C, D = sys
    m = D.shape[0]
    if A.shape[0] == 0 or float(np.linalg.norm(B)) * float(np.linalg.norm(C)) == 0.0:
        return float(np.linalg.eigvalsh(D + D.T)[0]), math.inf, float(np.linalg.norm(D, 2))
    fr = fr if fr is not None else FrequencyResponse(sys)
    solver = CrossingSolver(balance(sys))
    cache: dict[float, float] = {}
    scale = 0.0

    def value(w: float) -> float:
        nonlocal scale
        if w not in cache:
            G = fr(w)
            scale = max(scale, sigma_max(G))
            cache[w] = -min_eig_hermitian_part(G)
        return cache[w]

    cands = candidate_frequencies(fr.poles)
    for w in cands:
        value(w)
    rtol = max(min(_RTOL, 0.1 * tol), 4 * _EPS)
    Im, Zm = np.eye(m), np.zeros((m, m))

    def crossings(level: float) -> np.ndarray:
        # g = -lambda_min = level  <=>  G + G^H - mu I singular with mu = -level
        return solver(Zm, Im, level * Im)

    res = maximize_on_axis(value, crossings, cands, lambda best: rtol * max(scale, _TINY))
    if not res.certified:
        raise NumericalError(
            f"the passivity-margin level set did not converge in {res.solves} steps "
            f"(best {-res.value:.6g} at w = {res.frequency:.6g}); try a balanced, minimal realization")
    return -float(res.value), float(res.frequency), scale


# ---------------------------------------------------------------------------
# Output index
# ---------------------------------------------------------------------------

def _static_output_index(D: np.ndarray) -> float:
    """``sup{rho : D + D' - 2 rho D'D >= 0}`` for a constant ``D``, ``D`` possibly singular."""
    U, s, Vt = np.linalg.svd(D)
    if s[0] == 0.0:
        return math.inf
    r = int(np.sum(s > 1e3 * _EPS * s[0] * D.shape[0]))
    V1, V2, U1 = Vt[:r].T, Vt[r:].T, U[:, :r]
    # In the basis V, D'D = diag(s1^2, 0) and the (1,2) block of D + D' is s1 U1' V2:
    # it must vanish, else no rho works.
    if V2.size and float(np.linalg.norm(U1.T @ V2)) > 1e3 * _EPS * D.shape[0]:
        return -math.inf
    W = (V1.T @ (D + D.T) @ V1) / np.outer(s[:r], s[:r])
    return float(np.linalg.eigvalsh(0.5 * (W + W.T))[0]) / 2.0


def _laurent_limit(M: list[np.ndarray], zero_tol: list[float]) -> float:
    """Limit of ``rho(w)`` where ``G = M1/(jw) + M2/(jw)^2 + ...`` (``w -> inf``).

    ``nan`` when the leading coefficients do not decide it (a singular but
    nonzero leading coefficient: mixed relative degrees). With ``X = M1``,
    ``Y = M2``: ``G + G^H = -j(X - X')/w - (Y + Y')/w^2 + ...`` and
    ``G^H G = X'X/w^2 + ...``, so a skew part of ``X`` drives ``rho`` to ``-inf``
    and otherwise ``rho -> lambda_min(-X^{-1} (Y + Y') X^{-1}) / 2``. If the
    first nonzero coefficient is ``M_k``, ``k >= 2``, then ``rho(w)`` grows like
    ``w^k`` with the sign of ``He(M_k (-j)^k)``: ``-inf`` if that has a negative
    eigenvalue, ``+inf`` (no constraint) if it is positive definite.
    """
    k = next((i for i, (Mi, t) in enumerate(zip(M, zero_tol)) if float(np.linalg.norm(Mi, 2)) > t), None)
    if k is None:
        return math.nan
    Mk = M[k]
    sx = np.linalg.svd(Mk, compute_uv=False)
    if not sx[-1] > 1e-8 * sx[0]:
        return math.nan
    if k == 0:
        X, Y = Mk, M[1]
        if float(np.linalg.norm(X - X.T, 2)) > 1e-8 * sx[0]:
            return -math.inf
        Xi = np.linalg.inv(0.5 * (X + X.T))
        W = -Xi @ (Y + Y.T) @ Xi
        return float(np.linalg.eigvalsh(0.5 * (W + W.T))[0]) / 2.0
    H = (-1j) ** (k + 1) * Mk
    h = np.linalg.eigvalsh(hermitian_part(H))
    if h[0] < -1e-8 * sx[0]:
        return -math.inf
    if h[0] > 1e-8 * sx[0]:
        return math.inf
    return math.nan


def _output_index(sys: SS, scale: float, fr: FrequencyResponse | None = None) -> tuple[float, float]:
    """``(rho, frequency)`` of a stable square ``sys`` with ``n >= 1``."""
    A, B, C, D = sys
    m = D.shape[0]
    fr = fr if fr is not None else FrequencyResponse(sys)
    gscale = max(scale, _TINY)
    # Limit at infinity.
    sd = np.linalg.svd(D, compute_uv=False)
    if sd[0] > 100 * _EPS * gscale and sd[-1] > 1e-8 * sd[0]:
        rho_inf = min_eig_hermitian_part(np.linalg.inv(D).astype(complex)) / 2.0
    elif sd[0] <= 100 * _EPS * gscale:  # D is zero to rounding: strictly proper
        # Markov parameters C A^k B: G(s) = sum_k C A^k B / s^(k+1).
        nb, nc, na = float(np.linalg.norm(B, 2)), float(np.linalg.norm(C, 2)), float(np.linalg.norm(A, 2))
        M, P = [], B
        for _ in range(3):
            M.append(C @ P)
            P = A @ P
        rho_inf = _laurent_limit(M, [100 * _EPS * nc * nb * na**i for i in range(3)])
    else:
        rho_inf = math.nan
    # Limit at zero: G(s) = G0 + G1 s + G2 s^2 + ..., G_k = -C A^{-(k+1)} B.
    G0, err0 = fr.evaluate(0.0)
    rho_0: float | None = None
    if float(np.linalg.norm(G0, 2)) <= 10 * err0 + 100 * _EPS * gscale:
        # s -> 1/s maps w = 0 to w = inf with Markov parameters G_1, G_2, ...
        M, tols, Zk = [], [], np.linalg.solve(A, B)
        for _ in range(3):
            Zk = np.linalg.solve(A, Zk)
            M.append(-C @ Zk)
            tols.append(100 * _EPS * float(np.linalg.norm(C, 2)) * float(np.linalg.norm(Zk, 2)))
        rho_0 = _laurent_limit(M, tols)

    if rho_inf != rho_inf or (rho_0 is not None and rho_0 != rho_0):
        return math.nan, math.nan  # an endpoint limit the leading coefficients do not decide
    Im = np.eye(m)

    def rho(w: float) -> float:
        if math.isinf(w):
            return rho_inf
        if w == 0.0 and rho_0 is not None:
            return rho_0
        G, err = fr.evaluate(w)
        s = np.linalg.svd(G, compute_uv=False)
        if not s[-1] > 0:
            return math.nan
        try:
            Gi = np.linalg.solve(G, Im)
        except np.linalg.LinAlgError:
            return math.nan
        r = min_eig_hermitian_part(Gi) / 2.0
        # ||delta G^{-1}|| ~ ||G^{-1}||^2 ||delta G||: near a zero of G the value is noise.
        if err > _TRUST * max(abs(r), 1.0 / gscale) * s[-1] ** 2:
            return math.nan
        return r

    def value(w: float) -> float:
        return -rho(w)

    solver = CrossingSolver(balance(sys))
    Z = np.zeros((m, m))

    def crossings(level: float) -> np.ndarray:
        return solver(2.0 * level * Im, Im, Z)  # rho = -level

    res = maximize_on_axis(value, crossings, candidate_frequencies(fr.poles),
                           lambda best: 10 * _RTOL * max(abs(best), 1.0 / gscale))
    if res.value != res.value:
        return math.nan, math.nan
    if not res.certified:
        raise NumericalError(
            f"the output-index level set did not converge in {res.solves} steps "
            f"(best {-res.value:.6g} at w = {res.frequency:.6g}); G may have a zero on the "
            "imaginary axis, where the output index is ill-conditioned")
    return -float(res.value), float(res.frequency)


# ---------------------------------------------------------------------------
# Relative index
# ---------------------------------------------------------------------------

def _relative_index(sys: SS) -> tuple[float, float]:
    """``||(I - G)(I + G)^{-1}||_inf`` from a realization of the Cayley transform."""
    A, B, C, D = sys
    m = D.shape[0]
    F = np.eye(m) + D
    sf = np.linalg.svd(F, compute_uv=False)
    if not sf[-1] > 1e-12 * max(1.0, sf[0]):
        return math.inf, math.inf  # (I + G)^{-1} is improper: unbounded at infinity
    E = np.linalg.inv(F)
    T = SS(A - B @ E @ C, B @ E, -2.0 * E @ C, 2.0 * E - np.eye(m))
    return _hinf(T, _RTOL, "inf")


# ---------------------------------------------------------------------------
# Public entry point
# ---------------------------------------------------------------------------

@with_blas_policy(system_order)
def passivity(G: Any, *, tol: float = PASSIVITY_RTOL, axis_tol: float = AXIS_TOL,
               indices: bool = True) -> PassivityResult:
    """Exact passivity verdict, margin and input, output and relative passivity indices.

    Parameters
    ----------
    G
        A square system: :class:`control.StateSpace`, transfer function,
        :class:`~admittance._lti.SS` or ``(A, B, C, D)`` tuple.
    tol
        Relative tolerance of the verdict: ``G`` is passive iff
        ``margin >= -tol * scale`` with ``scale`` the largest
        ``sigma_max(G_s(jw))`` the algorithm evaluated (an estimate of
        ``||G_s||_inf``, ``G_s`` the part of ``G`` without axis poles). The margin
        itself is certified to ``min(1e-10, tol/10) * scale``. So a strictly
        proper ``G`` (margin 0 at infinity) is passive iff
        ``lambda_min(G + G^H) >= -tol * scale`` at every finite frequency.
    axis_tol
        Poles with ``|Re p| <= axis_tol |p| + 100 eps ||A||_1`` are treated as on
        the imaginary axis; they must then be simple with Hermitian positive
        semidefinite residues (tested to :data:`RESIDUE_TOL`).
    indices
        Compute the output and relative indices (default). With ``False`` they
        and their frequencies are returned as ``nan``, which saves their two
        level-set iterations (about two thirds of the time): the verdict, the
        margin, its frequency and the input index (``margin / 2``) are the
        same either way.

    Returns
    -------
    PassivityResult
        Verdict, margin, indices, where each is attained and a one-sentence reason.

    Raises
    ------
    InvalidInputError
        If ``G`` is not square, or on bad input.
    NumericalError
        If an ordered Schur form cannot be computed or a level set does not converge.

    Examples
    --------
    The velocity admittance of a mass-damper-spring, ``s/(s^2 + 0.2 s + 1)``,
    is passive with margin 0 (at ``w = 0`` and at infinity), output index
    ``Re(1/G(jw)) = 0.2`` and relative index 1:

    >>> from admittance.analysis import passivity
    >>> r = passivity(([[0.0, 1.0], [-1.0, -0.2]], [[0.0], [1.0]], [[0.0, 1.0]], [[0.0]]))
    >>> r.passive, r.input_index, r.frequency
    (True, 0.0, inf)
    >>> round(r.output_index, 9), round(r.relative_index, 9)
    (0.2, 1.0)

    An integrator is positive real, a double integrator is not:

    >>> passivity(([[0.0]], [[1.0]], [[1.0]], [[0.0]])).passive
    True
    >>> r = passivity(([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]]))
    >>> r.passive, r.margin
    (False, -inf)

    Only the verdict and the margin:

    >>> r = passivity(([[-1.0]], [[1.0]], [[1.0]], [[0.5]]), indices=False)
    >>> r.passive, r.margin, r.output_index, r.relative_index
    (True, 1.0, nan, nan)
    """
    sys = ss_data(G)
    A, B, C, D = sys
    p, m = D.shape
    if p != m:
        raise InvalidInputError(
            f"passivity needs a square system (as many outputs as inputs): expected shape (m, m) "
            f"but found G with {p} outputs and {m} inputs")
    for name, val in (("tol", tol), ("axis_tol", axis_tol)):
        if not (isinstance(val, (int, float)) and 0.0 <= val < 1.0):
            raise InvalidInputError(f"{name} must be a number in [0, 1); found {val!r}")
    if not isinstance(indices, (bool, np.bool_)):
        raise InvalidInputError(f"indices must be True or False; found {indices!r}")
    nan = math.nan

    def relative(rel: SS) -> tuple[float, float]:
        return _relative_index(rel) if indices else (nan, nan)

    n = A.shape[0]
    if m == 0:
        rho, wrho, R, wr = (math.inf, math.inf, 0.0, math.inf) if indices else (nan, nan, nan, nan)
        return PassivityResult(True, math.inf, math.inf, math.inf, math.inf, rho, wrho, R, wr,
                               "G has no inputs: it is trivially passive.", 0.0)

    if n == 0:
        margin = float(np.linalg.eigvalsh(D + D.T)[0])
        scale = float(np.linalg.norm(D, 2))
        passive = margin >= -tol * scale
        R, wr = relative(sys)
        rho, wrho = (_static_output_index(D), math.inf) if indices else (nan, nan)
        reason = (f"G is a static gain with lambda_min(D + D') = {margin:.6g}, "
                  + ("so it is passive." if passive else "< 0, so it is not passive."))
        tolerance = 0.0 if margin >= 0 else max(2 * _EPS * scale, tol * scale if passive else 0.0)
        return PassivityResult(passive, margin, math.inf, margin / 2, math.inf, rho, wrho, R, wr, reason, tolerance)

    fr = FrequencyResponse(sys)
    poles = fr.poles
    normA = float(np.linalg.norm(A, 1))
    pm = pole_margin(poles, A, axis_tol)
    thr = float(pm.max())  # for the Schur selection: every axis pole passes

    def failed(pole_w: float, reason: str, *, rel: SS = sys) -> PassivityResult:
        R, wr = relative(rel)
        return PassivityResult(False, -math.inf, pole_w, -math.inf, pole_w, math.nan, math.nan,
                               R, wr, reason, math.inf)

    rhp = poles.real > pm
    if np.any(rhp):
        k = int(np.argmax(np.where(rhp, poles.real, -np.inf)))
        pk = complex(poles[k])
        return failed(abs(pk.imag), f"G is not passive: it has the pole {pk:.6g} in the open right half-plane.")

    on = np.abs(poles.real) <= pm
    stable_part, cayley_sys = sys, sys
    lossless: list[AxisCluster] = []
    if np.any(on):
        def on_axis(re: float, im: float) -> bool:
            return bool(abs(re) <= pole_margin(np.array([complex(re, im)]), A, axis_tol)[0])
        T, Z, k = schur_select(A, on_axis, "real")
        (T11, B1, C1), (T22, B2, C2) = ordered_split(T, Z, k, B, C)
        stable_part = SS(T22, B2, C2, D)
        ctol = max(thr, 1e-6 * max(normA, _TINY))  # axis frequencies closer than this merge
        clusters = axis_clusters(T11, B1, C1, normA, ctol)
        for cl in clusters:
            if cl.status == "nonsimple":
                return failed(cl.omega, f"G is not passive: its imaginary-axis pole at {_fmt_pole(cl.omega)} "
                                        "is not simple (a multiple pole, such as that of 1/s^2).")
            if cl.status == "nonhermitian":
                return failed(cl.omega, f"G is not passive: the residue of its imaginary-axis pole at "
                                        f"{_fmt_pole(cl.omega)} is not Hermitian (relative skew part "
                                        f"{cl.detail:.3g}).")
            if cl.status == "indefinite":
                return failed(cl.omega, f"G is not passive: the residue of its imaginary-axis pole at "
                                        f"{_fmt_pole(cl.omega)} is Hermitian but not positive semidefinite "
                                        f"(lambda_min = {cl.detail:.3g}).")
        lossless = [cl for cl in clusters if not cl.zero]
        if not lossless:
            cayley_sys = stable_part
        else:
            # The relative index is a norm of the Cayley transform of G: realized from G's own axis block,
            # any mode of it that G does not need (uncontrollable or unobservable: a zero residue, or an
            # axis state beyond the rank of its residue, e.g. an uncontrollable integrator beside a
            # controllable one) stays a pole on the axis there and the norm is inf. The axis part is then
            # rebuilt from its residues, minimal, in parallel with the stable part (G = G_axis + G_s).
            axis = lossless_part(lossless, m)
            if axis.A.shape[0] < T11.shape[0]:
                cayley_sys = SS(sla.block_diag(axis.A, stable_part.A), np.vstack([axis.B, stable_part.B]),
                                np.hstack([axis.C, stable_part.C]), D)

    fr_s = fr if stable_part is sys else None
    margin, freq, scale = _margin(stable_part, tol, fr_s)
    passive = margin >= -tol * scale
    tolerance = 0.0
    if margin < 0:
        tolerance = _rounding_level(stable_part, freq, max(min(_RTOL, 0.1 * tol), 4 * _EPS) * max(scale, _TINY))
        if passive and -margin > tolerance:
            tolerance = tol * scale
    within = f" within tolerance {tolerance:.2g}" if margin < 0 else ""
    R, wr = relative(cayley_sys)
    if lossless:
        w_axis = min(cl.omega for cl in lossless)
        poles_txt = ", ".join(_fmt_pole(cl.omega) for cl in lossless)
        if passive:
            rho, wrho = (0.0, w_axis) if indices else (nan, nan)
            reason = (f"G is passive{within}: its imaginary-axis poles ({poles_txt}) are simple with "
                      f"Hermitian positive semidefinite residues and lambda_min(G + G^H) >= {margin:.3g} "
                      f"elsewhere (minimum {_fmt_w(freq)}).")
        else:
            rho, wrho = math.nan, math.nan
            reason = (f"G is not passive: lambda_min(G(jw) + G(jw)^H) = {margin:.3g} < 0 {_fmt_w(freq)} "
                      f"(its imaginary-axis poles, {poles_txt}, are admissible).")
    else:
        if not indices:
            rho, wrho = nan, nan
        elif stable_part.A.shape[0] == 0:
            rho, wrho = _static_output_index(D), math.inf
        else:
            rho, wrho = _output_index(stable_part, scale, fr_s)
        if passive:
            reason = (f"G is passive{within}: lambda_min(G(jw) + G(jw)^H) >= {margin:.3g} for all w, "
                      f"the minimum {_fmt_w(freq)}.")
        else:
            reason = f"G is not passive: lambda_min(G(jw) + G(jw)^H) = {margin:.3g} < 0 {_fmt_w(freq)}."
    return PassivityResult(passive, margin, freq, margin / 2, freq, rho, wrho, R, wr, reason, tolerance)
