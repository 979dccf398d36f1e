"""The certified lower bound on (14): model matching and the dual of the frequency-sampled relaxation.

:func:`certify` returns the larger of the unstructured model-matching bound
(:func:`model_matching_bound`) and the weak-duality bound of the sampled
relaxation (:func:`dual_bound`), whose constraints are first made valid in
floating point at the returned, exactly feasible gains (:func:`rounding_safe`).
See :mod:`admittance.feedforward` ("Certificate").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._conic import OK
from .._lti import SS, frequency_response
from ..exceptions import VerificationError
from ..problem import AdmittanceProblem
from ..tolerances import (
    BLOCK_SLACK,
    CERTIFICATE_TOL,
    DUAL_PURIFY_LEVELS,
    DUAL_SUPPORT_RTOL,
    GAP_TARGET,
    NOISY_BLOCK,
    NORM_CROSSCHECK_RTOL,
    PEAK_BAND,
    PINNED_RTOL,
    TIGHT_BOUND_RTOL,
    VALLEY_BAND,
)
from .blocks import (
    Block,
    SampledSolution,
    asymptotic_blocks,
    cone_slack,
    dc_blocks,
    frobenius_block,
    norm_block,
    passivity_block,
    prepare_passivity,
    solve_sampled,
)
from .channels import (
    Channel,
    SplitChannel,
    distinct,
    frequency_grid,
    gain_at,
    gain_curve,
    hermitian_min_curve,
    local_extrema,
    passivity_channel,
)
from .restoration import Evaluation

__all__ = ["CERTIFICATE_TOL", "GAP_TARGET", "REUSED_SOURCE", "NOISY_BLOCK", "BLOCK_SLACK", "dual_bound", "rounding_safe", "model_matching_curve",
           "model_matching_peaks", "model_matching_bound", "refined_model_matching_bound", "SampledRelaxation",
           "LowerBound", "certify"]

Matrix = NDArray[np.float64]
#: ``LowerBound.source`` of a bound from the multipliers of the cutting-plane method's own program.
REUSED_SOURCE = "sampled relaxation (dual) of the cutting-plane method's last untightened program"


def _project_cone(kind: str, Z: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean projection onto the (self-dual) cone of ``kind``."""
    if kind == "psd":
        Z = (Z + Z.T) / 2
        ev, V = np.linalg.eigh(Z)
        return (V * np.maximum(ev, 0.0)) @ V.T
    if kind == "soc":
        z0, z = Z[0], Z[1:]
        nz = float(np.linalg.norm(z))
        if nz <= z0:
            return Z.copy()
        if nz <= -z0:
            return np.zeros_like(Z)
        a = (z0 + nz) / 2
        return np.r_[a, a * z / nz]
    if kind == "nonneg":
        return np.maximum(Z, 0.0)
    return np.asarray(Z, dtype=float)


def _dual_residual(blocks: list[Block], Zs: list[NDArray[np.float64]], pphi: int) -> NDArray[np.float64]:
    """``[l_t; l_phi]``: the coefficients of ``t`` and ``phi`` in the Lagrangian (zero at dual feasibility)."""
    res = np.zeros(1 + pphi)
    res[0] = 1.0
    for b, Z in zip(blocks, Zs):
        res[0] -= float(np.sum(Z * b.St))
        res[1:] -= np.tensordot(b.Sphi, Z, Z.ndim)
    return res


def _purify(blocks: list[Block], Zs: list[NDArray[np.float64]], rel: float) -> list[NDArray[np.float64]]:
    """The multipliers with their parts below ``rel`` times the largest one set to zero (cone members still).

    An interior-point solver stopped at a barrier parameter ``mu`` leaves a multiplier of
    about ``mu / s`` on every direction of every constraint, ``s`` its slack there: on the
    many inactive directions this padding costs ``sum <Z, S> ~ N mu`` in the dual
    objective, which is what an early stop loses. Removing it keeps each multiplier in
    its cone (an eigenvalue, an entry or a whole second-order cone multiplier dropped);
    the dual equations it breaks are repaired by :func:`_refine_duals`.
    """
    lam = max((float(np.abs(Z).max(initial=0.0)) for b, Z in zip(blocks, Zs) if b.kind != "eq"), default=0.0)
    cut = rel * lam
    out = []
    for b, Z in zip(blocks, Zs):
        if b.kind == "psd":
            ev, V = np.linalg.eigh(Z)
            keep = ev > cut
            out.append((V[:, keep] * ev[keep]) @ V[:, keep].T)
        elif b.kind == "soc":
            out.append(Z.copy() if Z[0] > cut else np.zeros_like(Z))
        elif b.kind == "nonneg":
            out.append(np.where(Z > cut, Z, 0.0))
        else:
            out.append(Z.copy())
    return out


def _coefficients(b: Block) -> NDArray[np.float64]:
    """``(1 + p, ...)``: the block's coefficients of ``t`` and ``phi``."""
    return np.concatenate([b.St[None], b.Sphi])


def _refine_duals(blocks: list[Block], Zs: list[NDArray[np.float64]], pphi: int, weights: NDArray[np.float64],
                  rounds: int = 6) -> list[NDArray[np.float64]]:
    """Multipliers that solve the dual equations (``l_t = 0``, ``l_phi = 0``) to rounding, in their cones.

    The correction is sought in coordinates scaled by each multiplier, so that it
    stays inside the multiplier's face of its cone: ``Z = V D V^T`` becomes
    ``V D^(1/2) (I + E) D^(1/2) V^T`` (PSD; in the cone while ``I + E >= 0``),
    ``z -> z (1 + e)`` (nonnegative entries), ``z -> z + d e`` with ``d`` the
    distance to the boundary over ``sqrt(2)`` (second-order cones, ``|e| < 1``),
    ``z -> z + lam e`` (equalities, free). The least-norm ``E`` that zeroes the
    (weighted) residual is a small linear least-squares problem (``1 + p`` rows);
    its step is shortened where it would leave a cone, and repeated. Corrections
    are large where the multiplier is large, so the padding the solver leaves on
    inactive directions is not inflated (``l_0`` keeps the solver's optimality).
    Any multipliers in the cones give a valid bound in :func:`dual_bound`; this
    only tightens it. ``weights`` scale the residual entries by what they cost in
    the bound.
    """
    lam = max((float(np.abs(Z).max(initial=0.0)) for b, Z in zip(blocks, Zs) if b.kind != "eq"), default=0.0)
    tiny = DUAL_SUPPORT_RTOL * max(lam, 1e-300)
    Zs = [Z.copy() for Z in Zs]
    for _ in range(rounds):
        res = _dual_residual(blocks, Zs, pphi)
        if not np.any(res):
            break
        cols, params = [], []
        for j, (b, Z) in enumerate(zip(blocks, Zs)):
            G = _coefficients(b)
            if b.kind == "psd":
                ev, V = np.linalg.eigh(Z)
                keep = ev > tiny
                if not keep.any():
                    continue
                R = V[:, keep] * np.sqrt(ev[keep])  # Z = R R^T on its face
                RA = R.T @ G @ R  # (1 + p, r, r), one product per coefficient
                I, J = np.triu_indices(R.shape[1])
                cols.append(-np.where(I == J, 1.0, 2.0) * RA[:, I, J])
                params.append((j, "psd", R, I, J))
            elif b.kind == "soc":
                d = float(Z[0] - np.linalg.norm(Z[1:])) / np.sqrt(2.0)
                if d <= tiny:
                    continue
                cols.append(-d * G.reshape(1 + pphi, -1))
                params.append((j, "soc", d))
            elif b.kind == "nonneg":
                if not (Z > tiny).any():
                    continue
                cols.append(-G.reshape(1 + pphi, -1) * np.where(Z > tiny, Z, 0.0).ravel()[None])
                params.append((j, "nonneg", np.where(Z > tiny, Z, 0.0)))
            else:
                cols.append(-max(lam, 1.0) * G.reshape(1 + pphi, -1))
                params.append((j, "eq", max(lam, 1.0)))
        if not cols:
            break
        e = -np.linalg.lstsq(weights[:, None] * np.hstack(cols), weights * res, rcond=None)[0]
        steps, alpha, off = [], 1.0, 0
        for c, (j, kind, *data) in zip(cols, params):
            ej = e[off: off + c.shape[1]]
            off += c.shape[1]
            if kind == "psd":
                R, I, J = data
                E = np.zeros((R.shape[1], R.shape[1]))
                E[I, J] = ej
                E[J, I] = ej
                low = float(np.linalg.eigvalsh(E)[0])
                dZ = R @ E @ R.T
            elif kind == "soc":
                low = -float(np.linalg.norm(ej))
                dZ = data[0] * ej
            elif kind == "nonneg":
                low = float(ej.min(initial=0.0))
                dZ = data[0] * ej.reshape(data[0].shape)
            else:
                low, dZ = 0.0, data[0] * ej
            if low < -0.9:
                alpha = min(alpha, 0.9 / -low)
            steps.append((j, dZ))
        new = [Z.copy() for Z in Zs]
        for j, dZ in steps:
            new[j] = new[j] + alpha * dZ.reshape(new[j].shape)
        new = [_project_cone(b.kind, Z) for b, Z in zip(blocks, new)]
        if np.linalg.norm(weights * _dual_residual(blocks, new, pphi)) >= np.linalg.norm(weights * res):
            break
        Zs = new
    return Zs


def dual_bound(blocks: list[Block], duals: list[Any], phi_hat: NDArray[np.float64], gamma_hat: float,
                norm_freqs: list[float], ch1: Channel, enough: float = np.inf) -> float:
    """A valid lower bound on (14) from any multipliers of the sampled relaxation (weak duality).

    With ``Z_j`` the multipliers, in their (self-dual) cones or free for the
    equalities, ``L(t, phi) = t - sum_j <Z_j, S_j(t, phi)>`` is an affine minorant of
    ``t`` on the feasible set of (14) (each term is >= 0 there, or = 0):
    ``p* >= l0 + l_t t* + l_phi . phi*``. The optimum ``(t*, phi*)`` satisfies
    ``0 <= t* <= gamma_hat`` and ``||T1(j w_k; phi*) - T1(j w_k; phi_hat)||_F <= 2 sqrt(r) gamma_hat``
    at every sampled frequency, which bounds ``||phi* - phi_hat||`` through the
    smallest singular value of the sampled map; the residual ``l_phi`` is charged
    against that radius.

    Parameters
    ----------
    blocks : list of Block
        The constraints of the sampled relaxation.
    duals : list of array
        The solver's multipliers, one per block.
    phi_hat : array
        The returned gains, whitened.
    gamma_hat : float
        Their exact norm (an upper bound on the optimum).
    norm_freqs : list of float
        The frequencies of the norm constraints.
    ch1 : Channel
        The ``z1`` channel.
    enough : float
        Stop at the first purification level whose bound reaches this (default: try them all and
        return the best).
    """
    pphi = phi_hat.size
    if any(Z is None for Z in duals):
        return -np.inf
    radius = 0.0
    if pphi:
        rows = []
        for w in norm_freqs:
            _, Mt = ch1.response(w)
            flat = Mt.reshape(pphi, -1)
            rows.extend([flat.real.T] if w == 0.0 or np.isinf(w) else [flat.real.T, flat.imag.T])
        if not rows:
            return -np.inf
        s = np.linalg.svd(np.vstack(rows), compute_uv=False)
        if s.size < pphi or s[-1] <= PINNED_RTOL * max(s[0], 1e-300):
            return -np.inf  # the sampled map does not pin down phi: no finite radius
        r = min(ch1.C.shape[0], ch1.B0.shape[1])
        radius = 2.0 * gamma_hat * np.sqrt(r * len(norm_freqs)) / s[-1]
    weights = np.r_[gamma_hat, np.full(pphi, max(radius, 1.0))]
    base = [_project_cone(b.kind, np.asarray(Z, dtype=float)) for b, Z in zip(blocks, duals)]

    def bound(Zs: list[NDArray[np.float64]]) -> float:
        # Any multipliers in the cones: project once more (the refinement's last step already did) and charge
        # the residual of the dual equations. An equality may be off by its allowance at the optimum:
        # |<Z, S>| <= allowance * |Z|_1.
        Zs = [_project_cone(b.kind, Z) for b, Z in zip(blocks, Zs)]
        l0 = -sum(float(np.sum(Z * b.S0)) + b.allowance * float(np.abs(Z).sum()) for b, Z in zip(blocks, Zs))
        res = _dual_residual(blocks, Zs, pphi)
        lt, lphi = float(res[0]), res[1:]
        return float(l0 + min(0.0, lt * gamma_hat) + lphi @ phi_hat - np.linalg.norm(lphi) * radius)

    # Each purification level gives valid multipliers; the best bound is kept (the right level depends on how
    # far the solver's barrier parameter was from zero when it stopped).
    best = -np.inf
    for rel in DUAL_PURIFY_LEVELS:
        best = max(best, bound(_refine_duals(blocks, _purify(blocks, base, rel), pphi, weights)))
        if best >= enough:
            break
    return best


def model_matching_bound(problem: AdmittanceProblem, F: Matrix, freqs: list[float]) -> float:
    """``max_w ||(I - P_H1(jw)) G1(jw)||_2``: exact optimum of the relaxation with V(jw) unstructured.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The state-feedback gain.
    freqs : list of float
        Frequencies [rad/s] at which the relaxation is solved (non-finite ones are skipped).
    """
    ws = np.array([w for w in freqs if np.isfinite(w)], dtype=float)
    if ws.size == 0:
        return 0.0
    return float(model_matching_curve(problem, F, ws).max())


def model_matching_curve(problem: AdmittanceProblem, F: Matrix, ws: NDArray[np.float64]) -> NDArray[np.float64]:
    """``||(I - P_H1(jw)) G1(jw)||_2`` at each finite frequency of ``ws`` (:func:`model_matching_bound`).

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The state-feedback gain.
    ws : array
        Finite frequencies [rad/s].
    """
    P, Dm = problem.plant, problem.desired
    m, q2 = P.m, P.q2
    ws = np.asarray(ws, dtype=float)
    if ws.size == 0:
        return np.zeros(0)
    Af, Cf = P.A + P.B3 @ F, P.C1 + P.D13 @ F
    # [G_f, H1] = Cf (sI - Af)^{-1} [B2, B3] + [0, D13]; G1 = G_f - C1d (sI - Ad)^{-1} Bd.
    R = frequency_response(SS(Af, np.hstack([P.B2, P.B3]), Cf, np.hstack([np.zeros((P.q3, q2)), P.D13])), ws)
    G1 = R[:, :, :q2] - frequency_response(SS(Dm.Ad, Dm.Bd, problem.C1d, np.zeros((P.q3, q2))), ws)
    H1 = R[:, :, q2:]
    U = np.linalg.svd(H1, full_matrices=False)[0][:, :, :m]
    R = G1 - U @ (np.conj(np.swapaxes(U, 1, 2)) @ G1)
    return np.linalg.svd(R, compute_uv=False)[:, 0]


def refined_model_matching_bound(problem: AdmittanceProblem, F: Matrix, grid: NDArray[np.float64],
                                 extra: Sequence[float] = ()) -> float:
    """:func:`model_matching_bound` on ``grid`` and ``extra``, its local maxima refined (still a valid bound).

    The bound at any set of frequencies is a valid lower bound on (14); zooming
    in on the grid's local maxima (:func:`~admittance.feedforward.channels.local_extrema`)
    only brings it closer to the continuous maximum.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The state-feedback gain.
    grid : array
        Frequencies [rad/s] whose local maxima are refined.
    extra : sequence of float
        More frequencies at which the bound is evaluated.
    """
    pts = [float(w) for w in (*grid, *extra) if np.isfinite(w)]
    return model_matching_bound(problem, F, pts + model_matching_peaks(problem, F, grid))


def model_matching_peaks(problem: AdmittanceProblem, F: Matrix, grid: NDArray[np.float64]) -> list[float]:
    """The refined local maxima of :func:`model_matching_curve` on ``grid`` within ``PEAK_BAND`` of its top.

    Where the bound peaks, the optimum of (14) usually does too: these are the
    frequencies at which the norm constraint is likely active.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The state-feedback gain.
    grid : array
        Frequencies [rad/s] whose local maxima are refined.
    """
    def curve(ws: NDArray[np.float64]) -> NDArray[np.float64]:
        ws = np.asarray(ws, dtype=float)
        out = np.zeros(ws.shape)
        fin = np.isfinite(ws)
        out[fin] = model_matching_curve(problem, F, ws[fin])
        return out

    vals = curve(np.asarray(grid, dtype=float))
    top = float(vals.max(initial=0.0))
    return local_extrema(curve, np.asarray(grid, dtype=float), True, lambda v: v >= (1 - PEAK_BAND) * top)


def rounding_safe(blocks: list[Block], t_hat: float, phi_hat: NDArray[np.float64]) -> list[Block]:
    """The certificate's constraints, made valid in floating point.

    Each block is a constraint that the optimum of (14) satisfies *in exact
    arithmetic*; its computed coefficients carry rounding errors, which near a
    structural zero of ``T_z2w2 + T_z2w2^H`` (DC) can be as large as the block
    itself. The returned gains ``(t_hat, phi_hat)`` are exactly feasible (exact
    norm and passivity tests), so the computed slack there measures that error:
    blocks that fail by more than ``NOISY_BLOCK`` of their size are dropped, and
    every other block is loosened by twice its measured violation (at least
    ``BLOCK_SLACK`` of its size). Equalities become two-sided inequalities of
    that width (charged in :func:`dual_bound`). Dropping or loosening
    constraints only lowers the relaxation's value, so the bound stays valid.

    Parameters
    ----------
    blocks : list of Block
        The constraints.
    t_hat : float
        The returned gains' exact norm.
    phi_hat : array
        The returned gains, whitened.
    """
    return [b for _, b in _rounding_safe(blocks, t_hat, phi_hat)]


def _rounding_safe(blocks: list[Block], t_hat: float, phi_hat: NDArray[np.float64]) -> list[tuple[int, Block]]:
    """:func:`rounding_safe`, each kept block with its index in ``blocks`` (to carry its multiplier)."""
    out = []
    for i, b in enumerate(blocks):
        S = b.S0 + t_hat * b.St + np.tensordot(phi_hat, b.Sphi, 1)
        mag = float(np.abs(b.S0).max(initial=0.0) + abs(t_hat) * np.abs(b.St).max(initial=0.0)
                    + np.abs(phi_hat) @ np.abs(b.Sphi).reshape(phi_hat.size, -1).max(axis=1, initial=0.0))
        if mag == 0.0:
            continue
        if b.kind == "eq":
            err = float(np.abs(S).max(initial=0.0))
            if err > NOISY_BLOCK * mag:
                continue
            # Kept as an equality (a thin two-sided slab is hard for interior-point solvers); its error
            # allowance is charged in the dual bound instead.
            out.append((i, Block(b.S0, b.St, b.Sphi, "eq", b.tag, max(2.0 * err, BLOCK_SLACK * mag))))
            continue
        slack = cone_slack(b.kind, S)
        if slack < -NOISY_BLOCK * mag:
            continue
        d = max(-2.0 * slack, BLOCK_SLACK * mag)
        if b.kind == "psd":
            S0 = b.S0 + d * np.eye(b.S0.shape[0])
        elif b.kind == "soc":
            S0 = b.S0 + d * np.eye(b.S0.size)[0]
        else:
            S0 = b.S0 + d
        out.append((i, Block(S0, b.St, b.Sphi, b.kind, b.tag)))
    return out


@dataclass(frozen=True)
class SampledRelaxation:
    """The frequency-sampled relaxation behind a dual bound: its constraints (valid in floating point), the
    frequencies of its norm constraints, and the solver's solution (for independent re-solves in tests).

    For a program reused from the cutting-plane method (source :data:`REUSED_SOURCE`) the solution is that
    of the same constraints before :func:`rounding_safe` loosened or dropped some (its multipliers are
    those of the kept ones); the constraints here are the loosened ones the bound was computed on."""

    blocks: list[Block]
    norm_frequencies: tuple[float, ...]
    solution: SampledSolution


@dataclass(frozen=True)
class LowerBound:
    """A certified lower bound on the optimal value of (14) and the relaxation that gave it.

    ``point`` is the minimizer of the sampled relaxation (whitened gains), when it was
    solved: gains that meet every sampled constraint and often the exact ones nearly,
    a candidate for the design (:mod:`~admittance.feedforward.design`).
    """

    value: float
    source: str
    point: NDArray[np.float64] | None = field(default=None, compare=False, repr=False)
    relaxation: SampledRelaxation | None = field(default=None, compare=False, repr=False)


def certify(problem: AdmittanceProblem, F: Matrix, ch1: Channel, ch2: Channel,
            phi_hat: NDArray[np.float64], ev: Evaluation, extra_norm: Sequence[float],
            extra_pass: Sequence[float], accept: float = TIGHT_BOUND_RTOL,
            previous: SampledRelaxation | None = None) -> LowerBound:
    """Certified lower bound on (14) and its source.

    The model-matching bound (refined at its local maxima) is returned alone when
    it is within the relative ``accept`` of the achieved norm: the sampled
    relaxation, far more expensive, could only tighten a gap that is already
    below what was asked. Next, the dual bound of ``previous`` (a relaxation the
    design method already solved, made valid in floating point at the returned
    gains by :func:`rounding_safe`) is returned when it is within ``accept``, or within
    :data:`~admittance.tolerances.GAP_TARGET` and within ``accept`` of that relaxation's own value (the
    promised gap is met, and what remains lies between that value and the achieved norm).
    Otherwise the certificate solves its own relaxation, in which the norm is imposed as an LMI
    where the returned gains come within 1 % of their peak and through the
    implied Frobenius-norm cone elsewhere (:func:`~admittance.feedforward.blocks.frobenius_block`):
    both are constraints of (14), so the bound stays valid.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The state-feedback gain.
    ch1, ch2 : Channel
        The exact (whitened) channels ``z1`` and ``z2``.
    phi_hat : array
        The returned gains, whitened.
    ev : Evaluation
        Their exact evaluation.
    extra_norm, extra_pass : sequence of float
        Frequencies the method found active (cuts), added to the relaxation.
    accept : float
        The model-matching bound alone, or the bound from ``previous``, is returned when within this
        (relative) of the achieved norm; the bound from ``previous`` also when within
        :data:`~admittance.tolerances.GAP_TARGET` and within ``accept`` of that relaxation's own value.
    previous : SampledRelaxation, optional
        A sampled relaxation of (14) already solved (the exchange method's last untightened program),
        whose multipliers are tried first.
    """
    grid = frequency_grid(ch1, ch2, 160)
    gamma_hat = ev.hinf
    pch = passivity_channel(ch2)
    l2 = hermitian_min_curve(pch, phi_hat)
    g1 = gain_curve(ch1, phi_hat)
    peaks = local_extrema(g1, grid, True, lambda v: v >= (1 - PEAK_BAND) * gamma_hat)
    # Cross-check of the exact norm: no sampled gain may exceed it.
    wk = np.array([*grid, *peaks])
    gk = g1(wk)
    if gk.max() > gamma_hat * (1 + NORM_CROSSCHECK_RTOL):
        k = int(np.argmax(gk))
        raise VerificationError(
            f"hinf_norm returned {gamma_hat:.12g} for T_z1w2 but sigma_max(T_z1w2(jw)) = {gk[k]:.12g} at "
            f"w = {wk[k]:.6g} rad/s: the exact norm missed the peak, so the design cannot be certified")
    scale2 = float(np.abs(l2(grid[::8])).max()) or 1.0
    valleys = local_extrema(l2, grid, False, lambda v: v <= VALLEY_BAND * scale2)
    coarse = list(np.logspace(np.log10(grid[0]), np.log10(grid[-1]), 12))
    # Neighbours of each active frequency make the relaxation insensitive to where exactly the
    # returned gains touch their constraints (flat extrema move with the gains).
    halo = [w * f for w in (*peaks, *valleys) for f in (1 - 1e-2, 1 - 1e-3, 1 + 1e-3, 1 + 1e-2)]
    norm_freqs = distinct([0.0, np.inf, *peaks, *coarse, *extra_norm, ev.peak,
                            *[w * f for w in peaks for f in (1 - 1e-2, 1 - 1e-3, 1 + 1e-3, 1 + 1e-2)]])
    pass_freqs = [w for w in distinct([0.0, *valleys, *coarse[::2], *extra_pass, ev.passivity.frequency, *halo])
                  if np.isfinite(w)]

    lb_mm = refined_model_matching_bound(problem, F, grid, norm_freqs)
    if lb_mm >= gamma_hat * (1 - max(accept, TIGHT_BOUND_RTOL)):
        return LowerBound(lb_mm, "model matching")  # tight enough: the sampled relaxation is not needed
    lb_prev, reused = -np.inf, None
    if previous is not None and previous.solution.status in OK:
        kept = _rounding_safe(previous.blocks, gamma_hat, phi_hat)
        blocks = [b for _, b in kept]
        duals = [previous.solution.duals[i] for i, _ in kept]
        # Enough when above model matching and within ``accept``, or within the promised GAP_TARGET and as
        # tight as that relaxation allows (its own value); the purification levels stop there.
        t_prev = previous.solution.t
        enough = max(min(gamma_hat * (1 - accept), max(gamma_hat * (1 - GAP_TARGET), t_prev * (1 - accept))),
                     float(np.nextafter(lb_mm, np.inf)))
        lb_prev = dual_bound(blocks, duals, phi_hat, gamma_hat, list(previous.norm_frequencies), ch1, enough)
        sol = SampledSolution(previous.solution.status, previous.solution.t, previous.solution.phi, duals)
        reused = LowerBound(lb_prev, REUSED_SOURCE, sol.phi, SampledRelaxation(blocks, previous.norm_frequencies, sol))
        if lb_prev >= enough:
            return reused
    near = {w for w in norm_freqs if gain_at(ch1, phi_hat, w) >= (1 - PEAK_BAND) * gamma_hat}
    blocks = [norm_block(ch1, w, project=False) if w in near else frobenius_block(ch1, w) for w in norm_freqs]
    # On a split channel, omega = 0 duplicates the exact DC block (identical rows upset the solver).
    pblocks = ([passivity_block(pch, w, 0.0) for w in pass_freqs if w > 0 or not isinstance(pch, SplitChannel)]
               + asymptotic_blocks(ch2, 0.0) + dc_blocks(ch2))
    blocks = rounding_safe(blocks + prepare_passivity(pblocks).kept, gamma_hat, phi_hat)
    sol = solve_sampled(blocks, phi_hat.size)
    lb_dual = -np.inf
    if sol.status in OK:
        lb_dual = dual_bound(blocks, sol.duals, phi_hat, gamma_hat, norm_freqs, ch1)
    point = sol.phi if sol.status in OK else None
    relaxation = SampledRelaxation(blocks, tuple(norm_freqs), sol)
    if reused is not None and lb_prev > max(lb_dual, lb_mm):  # a valid bound either way: the best is kept
        return reused
    if lb_dual > lb_mm:
        return LowerBound(lb_dual, "sampled relaxation (dual)", point, relaxation)
    return LowerBound(lb_mm, "model matching", point, relaxation)
