"""Exact H-infinity and H2 norms of continuous-time LTI systems.

:func:`hinf_norm` is the level-set method of Boyd & Balakrishnan (1990) and
Bruinsma & Steinbuch (1990): ``g`` is a singular value of ``G(jw)`` exactly
when ``[G; I]^H diag(I, -g^2 I) [G; I]`` is singular at ``w``, i.e. when ``jw``
is an eigenvalue of a Hamiltonian pencil (see :mod:`._levelset`). The
iteration stops when the pencil at ``g = (1 + rtol) * best`` has no
imaginary-axis eigenvalue, or no midpoint between its crossings beats the
level: either is a certificate that ``||G||_inf < (1 + rtol) * best``.
The weight is scaled as ``diag(I/g, -g I)`` (same singular frequencies) so the
pencil's blocks stay balanced for any ``g``.

Cost (``benchmarks/bench_analysis.py`` against SLICOT AB13DD; ``scripts/hinf_cost_study.py``):
one pencil solve (``dgeev`` on the ``2n`` Hamiltonian, :class:`~._levelset.GainCrossingSolver`,
which forms the level-independent blocks once) whenever the best start is the peak, which is most
of the time; the starts are ``0``, ``inf``, the resonances of the lightly damped poles and five
points across the poles (:func:`_start_frequencies`, the log grid as well if the best of those is
at ``inf``), evaluated together (:func:`~._levelset.gains`: one batched LU for small systems, the
Hessenberg form of ``A`` otherwise, :class:`~admittance._response.HessenbergResponse`); a best start at
``w = 0``, a stationary point of the even gain, is not polished. None of this changes the
certificate, only the work before it. What remains is the unstructured ``2n`` eigenvalue problem:
AB13DD uses SLICOT's structure-exploiting Hamiltonian solver MB03XD, and ``dgeev`` on the ``2n``
Hamiltonian plus ``dgeev`` on ``A`` (the poles) alone take 1.3-1.7 times AB13DD's whole time at
``n = 50`` and ``100`` (one BLAS thread, loaded 2-core machine); for small ``n``, the Python overhead
of some twenty LAPACK calls. Van Loan's square-reduced method (eigenvalues of ``H^2``, half the
order) has no LAPACK routine for its reduction; written with numpy it took twice ``dgeev``'s time
at ``n = 50, 100`` and lost four digits on the eigenvalues of small modulus, where the crossings
of a peak at ``w = 0`` are.

:func:`h2_norm` is ``sqrt(trace(C P C'))`` with the controllability Gramian
``A P + P A' + B B' = 0`` (Zhou, Doyle & Glover 1996, Lemma 4.4).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg as sla

from .._lti import SS, STABILITY_RTOL, ss_data, unstable_pole
from .._threads import system_order, with_blas_policy
from ..exceptions import InvalidInputError, NumericalError, UnstableSystemError
from ..tolerances import H2_LYAPUNOV_TOL, MAX_PROBED_CROSSINGS
from ._levelset import (
    CrossingSolver,
    FrequencyResponse,
    GainCrossingSolver,
    HessenbergResponse,
    balance,
    candidate_frequencies,
    complex_schur,
    fro,
    gains,
    maximize_on_axis,
    sigma_max,
)

__all__ = ["hinf_norm", "hinf_upper_bound", "rounding_floor", "h2_norm", "STABILITY_RTOL"]

_EPS = float(np.finfo(float).eps)


def _unstable_message(pole: complex, what: str) -> str:
    where = "on the imaginary axis" if abs(pole.real) <= 1e-8 * max(abs(pole), 1.0) else "in the right half-plane"
    return (f"G has the pole {pole:.6g} {where} (the realization is not stable): its {what} norm is "
            f"infinite; stabilize G first or remove the hidden unstable mode")


def _start_frequencies(poles: np.ndarray) -> list[float]:
    """``inf``, ``0``, the resonance of every lightly damped pole and five points across the poles.

    A pole ``p`` (``Im p > 0``) with damping ratio ``zeta = -Re p / |p| < 1/sqrt(2)`` gives
    ``|p| sqrt(1 - 2 zeta^2)``, where a second-order mode with that pole peaks (SLICOT AB13DD
    evaluates this at every pole, with ``1/4`` for the better damped ones, which have no peak
    of their own); five log-spaced points from the smallest to the largest pole modulus cover
    the rest. Measured (CPU time and pencil solves, 10 random and 10 lightly damped modal 3x3
    systems at n = 20, 50, 100, one BLAS thread): 1.0-1.1
    solves on average for both families at every size, against 1.1-2.1 for the three least damped
    poles alone and 1.0-1.3 for the log grid of :func:`~._levelset.candidate_frequencies`, with the
    fewest evaluations of the three on random systems.
    """
    out = [math.inf, 0.0]
    up = poles[(poles.imag >= 0) & (poles != 0)]
    if up.size:
        mag = np.abs(up)
        zeta = -up.real / mag
        light = (up.imag > 0) & (zeta * zeta < 0.5)
        out += (mag[light] * np.sqrt(1.0 - 2.0 * zeta[light] ** 2)).tolist()
        lo, hi = float(mag.min()), float(mag.max())
        out += [lo * (hi / lo) ** (k / 4) for k in range(5)] if hi > lo else [lo]
    return out


def _hinf(sys: SS, rtol: float, unstable: str) -> tuple[float, float]:
    """:func:`hinf_norm` on validated data."""
    A, B, C, D = sys
    p, m = D.shape
    if p == 0 or m == 0:
        return 0.0, math.inf
    sigma_d = sigma_max(D)
    if A.shape[0] == 0:
        return sigma_d, math.inf
    fr = HessenbergResponse(sys)
    pole = unstable_pole(sys.A, fr.poles)
    if pole is not None:
        if unstable == "inf":
            return math.inf, abs(pole.imag)
        raise UnstableSystemError(_unstable_message(pole, "H-infinity")
                                  + "; pass unstable='inf' to get math.inf instead")
    nb, nc = fro(B), fro(C)
    if nb * nc == 0.0:
        return sigma_d, math.inf
    crossings = GainCrossingSolver(balance(sys))

    def value(w: float) -> float:
        return sigma_max(fr(w))

    # Floor for the (pathological) case G(jw) = 0 at every candidate: a level above 0.
    floor = 1e-14 * (nc * nb / max(fro(A), np.finfo(float).tiny) + sigma_d)
    # Starting frequencies: a pencil solve costs O(n^3), an evaluation O(n^2): 0, inf, the resonances of
    # the lightly damped poles and five points across the poles (the log grid too if the best is at inf).
    res = maximize_on_axis(value, crossings, _start_frequencies(fr.poles),
                           lambda best: rtol * max(best, floor), polish_at_zero=False,
                           more_if_infinite=lambda: candidate_frequencies(fr.poles),
                           values=lambda ws: gains(fr, ws))
    if not res.certified:
        raise NumericalError(
            f"the H-infinity level-set iteration did not converge in {res.solves} steps "
            f"(best value {res.value:.17g} at w = {res.frequency:.6g} rad/s); "
            "try a larger rtol or a better-conditioned (balanced, minimal) realization")
    return float(res.value), float(res.frequency)


@with_blas_policy(system_order)
def hinf_norm(G: Any, *, rtol: float = 1e-10, unstable: str = "raise") -> tuple[float, float]:
    """H-infinity norm of a stable continuous-time system and the frequency of its peak.

    Parameters
    ----------
    G
        A :class:`control.StateSpace`, a transfer function, an
        :class:`~admittance._lti.SS` or an ``(A, B, C, D)`` tuple; any number of
        inputs and outputs, ``D`` arbitrary, ``n = 0`` (a static gain) allowed.
    rtol
        Relative accuracy: the returned value ``g`` satisfies
        ``g <= ||G||_inf < (1 + rtol) g`` (certified by the final pencil).
    unstable
        What to do when ``A`` has an eigenvalue ``p`` with
        ``Re p >= -(STABILITY_RTOL |p| + 100 eps ||A||_1)`` (right half-plane or
        imaginary axis):
        ``"raise"`` (default) raises :class:`~admittance.exceptions.UnstableSystemError`;
        ``"inf"`` returns ``(math.inf, |Im p|)`` for that pole ``p``.

    Returns
    -------
    value : float
        ``max_w sigma_max(G(jw))``.
    frequency : float
        Where the peak is attained, in rad/s; ``math.inf`` when the peak is
        ``sigma_max(D)`` at infinity (also for static gains, and on ties).

    Raises
    ------
    UnstableSystemError
        If ``G`` is not stable and ``unstable="raise"``.
    InvalidInputError
        On bad input (shapes, non-finite entries, ``rtol`` outside ``(0, 0.1]``).
    NumericalError
        If the level-set iteration does not certify its result.

    Examples
    --------
    A first-order lag peaks at ``w = 0``; a lightly damped resonance at
    ``w = sqrt(1 - 2 zeta^2)`` with value ``1 / (2 zeta sqrt(1 - zeta^2))``:

    >>> import numpy as np
    >>> from admittance.analysis import hinf_norm
    >>> hinf_norm(([[-1.0]], [[1.0]], [[1.0]], [[0.0]]))
    (1.0, 0.0)
    >>> zeta = 0.05
    >>> g, w = hinf_norm(([[0.0, 1.0], [-1.0, -2 * zeta]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]]))
    >>> bool(np.isclose(g, 1 / (2 * zeta * np.sqrt(1 - zeta**2)), rtol=1e-12))
    True
    >>> bool(np.isclose(w, np.sqrt(1 - 2 * zeta**2), rtol=1e-6))
    True
    >>> hinf_norm(([[1.0]], [[1.0]], [[1.0]], [[0.0]]), unstable="inf")
    (inf, 0.0)
    """
    sys = ss_data(G)
    if not (isinstance(rtol, (int, float)) and 0.0 < rtol <= 0.1):
        raise InvalidInputError(f"rtol must be a number in (0, 0.1]; found {rtol!r}")
    if unstable not in ("raise", "inf"):
        raise InvalidInputError(f"unstable must be 'raise' or 'inf'; found {unstable!r}")
    return _hinf(sys, max(float(rtol), 4 * _EPS), unstable)


@with_blas_policy(system_order)
def hinf_upper_bound(G: Any, target: float) -> tuple[float | None, float]:
    """A certified upper bound on ``||G||_inf`` not above ``target``, from at most two pencil solves.

    For checks of the form ``||G||_inf < target`` on large realizations (the
    Theorem 2 differences, whose norm is a rounding error), where the norm itself
    would need several ``O(n^3)`` solves. The largest sampled gain ``g_s`` (at the
    starting frequencies of :func:`hinf_norm`, cheap) is a lower bound; a level
    ``L`` with ``sigma_max(D) < L`` and no crossing of the level on the imaginary
    axis (one pencil solve) proves ``||G||_inf < L``; reported crossings count only
    if the gain reaches ``L`` at them or between them, the test the level-set
    iteration of :func:`hinf_norm` certifies its result with. ``L = 10 g_s`` (at
    least ``1e-8 target``) is tried first, an informative bound, then ``L = target``
    (also when the first level reports more than :data:`MAX_PROBED_CROSSINGS`
    crossings, too many to probe).

    Parameters
    ----------
    G : StateSpace, SS or (A, B, C, D)
        A stable realization.
    target : float
        The bound of interest; the returned bound is certified not to exceed it when the norm is below it.

    Returns
    -------
    bound : float or None
        The certified ``L``, or ``None`` if ``||G||_inf >= target`` (a crossing or
        a sample at or above ``target``).
    sampled : float
        ``g_s``, the largest sampled gain (a lower bound on the norm).

    Raises
    ------
    UnstableSystemError
        If ``G`` is not stable.

    Examples
    --------
    >>> b, g = hinf_upper_bound(([[-1.0]], [[1.0]], [[1e-12]], [[0.0]]), 1e-6)
    >>> g, b
    (1e-12, 1e-11)
    >>> hinf_upper_bound(([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), 0.5)[0] is None
    True
    """
    sys = ss_data(G)
    if not (isinstance(target, (int, float)) and target > 0 and math.isfinite(target)):
        raise InvalidInputError(f"target must be a positive finite number; found {target!r}")
    A, B, C, D = sys
    p, m = D.shape
    if p == 0 or m == 0:
        return 0.0, 0.0
    sigma_d = float(np.linalg.norm(D, 2))
    if A.shape[0] == 0 or float(np.linalg.norm(B)) * float(np.linalg.norm(C)) == 0.0:
        return (sigma_d if sigma_d < target else None), sigma_d
    fr = FrequencyResponse(sys)
    pole = unstable_pole(sys.A, fr.poles)
    if pole is not None:
        raise UnstableSystemError(_unstable_message(pole, "H-infinity"))
    sampled = max(sigma_d, max(sigma_max(fr(w)) for w in candidate_frequencies(fr.poles) if math.isfinite(w)))
    if sampled >= target:
        return None, sampled
    solver = CrossingSolver(balance(sys))
    Ip, Im = np.eye(p), np.eye(m)
    levels = sorted({min(max(10.0 * sampled, 1e-8 * target), target), target})
    for level in levels:
        if not (level > sigma_d and level > 0):
            continue
        ws = np.sort(solver(Ip / level, np.zeros((p, m)), -level * Im))
        if level < target and ws.size > MAX_PROBED_CROSSINGS:
            # At a level far below the branches of the realization the pencil flags every eigenvalue
            # (its rounding test scales with |B| |C| / level); probing them all costs more than the
            # solve at the target, which settles the check.
            continue
        # As in the level-set iteration of hinf_norm: a reported crossing certifies nothing unless the gain
        # reaches the level there or between crossings (the pencil of a realization with large internal
        # gains and a tiny norm has rounding-level eigenvalues near the axis).
        # Also below the first and beyond the last crossing, in case the pencil lost one of a pair there.
        probes = np.r_[ws, np.sqrt(ws[:-1] * ws[1:]), 0.5 * ws[0], 2.0 * ws[-1]] if ws.size else ws
        if all(sigma_max(fr(float(w))) < level for w in probes):
            return level, sampled
    return None, sampled


@with_blas_policy(system_order)
def rounding_floor(G: Any, frequencies: Any = None, norm: float | None = None) -> float:
    """First-order rounding level of the transfer matrix of a realization, relative to its H-infinity norm.

    Perturbing ``(A, B, C, D)`` by relative errors ``eps`` (what forming a
    realization from products of matrices, or any backward-stable algorithm on
    it, commits) changes ``G(jw)`` by about
    ``eps (|A| |C R| |R B| + |B| |C R| + |C| |R B| + |D|)``, ``R = (jwI - A)^{-1}``
    (spectral norms). This returns the largest value over ``frequencies``
    (default: the starting frequencies of :func:`hinf_norm`, from the poles)
    divided by ``||G||_inf`` (``norm``, computed when not given): two realizations of one transfer matrix cannot be
    expected to agree better than a modest multiple of it. Large feedback gains
    with lightly damped or fast poles make it large.

    Parameters
    ----------
    G : StateSpace, SS or (A, B, C, D)
        The realization.
    frequencies : array_like, optional
        Where to evaluate the first-order bound (default: the candidate frequencies of its poles).
    norm : float, optional
        ``||G||_inf`` if already known (computed otherwise).

    Examples
    --------
    >>> f = rounding_floor(([[-1.0]], [[1.0]], [[1.0]], [[0.0]]))
    >>> bool(1e-16 < f < 1e-15)
    True
    """
    from scipy.linalg import solve_triangular

    sys = ss_data(G)
    A, B, C, D = sys
    if A.shape[0] == 0 or D.size == 0:
        return _EPS
    if norm is None:
        norm, _ = _hinf(sys, 1e-6, "raise")
    if norm == 0.0:
        return 0.0
    T, Z = complex_schur(A)
    Bz, Cz = Z.conj().T @ B, C @ Z
    na, nb, nc, nd = (float(np.linalg.norm(M, 2)) for M in (A, B, C, D))
    ws = [w for w in (candidate_frequencies(np.diag(T)) if frequencies is None else frequencies)
          if math.isfinite(w)]
    worst = nd
    N = A.shape[0]
    if ws:
        RBs, CRs = [], []
        for w in ws:
            M = 1j * w * np.eye(N) - T
            RBs.append(solve_triangular(M, Bz))
            CRs.append(solve_triangular(M, Cz.T, trans="T").T)
        # Spectral norms of all frequencies in two batched calls.
        a_all = np.linalg.svd(np.array(CRs), compute_uv=False)[:, 0]
        b_all = np.linalg.svd(np.array(RBs), compute_uv=False)[:, 0]
        worst = max(worst, float(np.max(na * a_all * b_all + nb * a_all + nc * b_all + nd)))
    return _EPS * worst / norm


@with_blas_policy(system_order)
def h2_norm(G: Any) -> float:
    """H2 norm of a stable, strictly proper continuous-time system.

    ``||G||_2 = sqrt(trace(C P C'))`` with the controllability Gramian ``P``
    from ``A P + P A' + B B' = 0`` (:func:`scipy.linalg.solve_continuous_lyapunov`);
    the Lyapunov residual is checked.

    Parameters
    ----------
    G
        A :class:`control.StateSpace`, a transfer function, an
        :class:`~admittance._lti.SS` or an ``(A, B, C, D)`` tuple.

    Returns
    -------
    float
        The H2 norm (``0.0`` for a system without states and ``D = 0``).

    Raises
    ------
    UnstableSystemError
        If ``A`` has an eigenvalue ``p`` with ``Re p >= -(STABILITY_RTOL |p| + 100 eps ||A||_1)``.
    InvalidInputError
        If ``D != 0`` (then the H2 norm is infinite): ``D`` counts as zero when
        ``||D||_F <= 100 eps ||C||_F ||B||_F / ||A||_F``.
    NumericalError
        If the Lyapunov solution fails its residual check.

    Examples
    --------
    ``1/(s + a)`` has ``||G||_2^2 = 1/(2a)``:

    >>> from admittance.analysis import h2_norm
    >>> round(h2_norm(([[-2.0]], [[1.0]], [[1.0]], [[0.0]])) ** 2, 12)
    0.25
    """
    sys = ss_data(G)
    A, B, C, D = sys
    n = A.shape[0]
    na, nb, nc, nd = (float(np.linalg.norm(M)) for M in (A, B, C, D))
    scale = nc * nb / na if na > 0 else (math.inf if nc * nb > 0 else 0.0)
    if nd > 100 * _EPS * scale:
        raise InvalidInputError(
            f"the H2 norm of G is infinite because its feed-through D is nonzero (||D||_F = {nd:.3g}); "
            "it is defined only for strictly proper systems: use hinf_norm, or drop D")
    if n == 0:
        return 0.0
    poles = sla.eigvals(A, check_finite=False)
    pole = unstable_pole(sys.A, poles)
    if pole is not None:
        raise UnstableSystemError(_unstable_message(pole, "H2"))
    BB = B @ B.T
    P = sla.solve_continuous_lyapunov(A, -BB)
    P = 0.5 * (P + P.T)
    res = float(np.linalg.norm(A @ P + P @ A.T + BB))
    if not res <= H2_LYAPUNOV_TOL * (2 * na * float(np.linalg.norm(P)) + float(np.linalg.norm(BB))):
        raise NumericalError(
            f"the controllability Gramian has relative residual {res:.2e}; "
            "A is probably too close to the imaginary axis: try balancing the realization")
    return math.sqrt(max(float(np.trace(C @ P @ C.T)), 0.0))
