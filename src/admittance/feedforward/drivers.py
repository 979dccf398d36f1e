"""The two solution methods of (14): the KYP program and the frequency cutting-plane method.

:func:`design_kyp` solves the KYP program, restores passivity if the solver's
gains fail the exact test, and proves infeasibility; :func:`design_cutting_plane`
is the exchange method for large lifted orders. Both return a
:class:`DriverResult`; :func:`admittance.feedforward.feedforward_design` certifies it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._conic import INFEASIBLE, OK, SOLVER_TOL
from ..exceptions import InfeasibleError, NumericalError, VerificationError
from ..problem import AdmittanceProblem
from ..tolerances import (
    CONSTANT_FAIL_TOL,
    CUT_MERGE_RTOL,
    FREQUENCY_MERGE_RTOL,
    INFEASIBLE_MARGIN_TOL,
    PASSIVITY_SCREEN_TOL,
    RESTORATION_COST_TOL,
    STALL_MARGIN,
)
from .blocks import (
    Block,
    SampledSolution,
    asymptotic_blocks,
    block_size,
    dc_blocks,
    frobenius_block,
    norm_block,
    passivity_block,
    passivity_violations,
    prepare_passivity,
    solve_sampled,
)
from .certificate import SampledRelaxation, model_matching_peaks, refined_model_matching_bound
from .channels import (
    Channel,
    SplitChannel,
    distinct,
    frequency_grid,
    gain_at,
    gain_curve,
    local_extrema,
    passivity_channel,
)
from .kyp import best_margin_kyp, project_equality, solve_kyp
from .restoration import (
    OSP_LADDER,
    VANISHING,
    Evaluation,
    admittance_scale,
    evaluate,
    model_matching_anchor,
    restore,
    restored_note,
    vanishing,
)

__all__ = ["DriverResult", "infeasible_error", "design_kyp", "design_cutting_plane"]

Matrix = NDArray[np.float64]
_LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class DriverResult:
    """What a solution method of (14) returns: the chosen gains, judged by the exact tests, and how.

    Attributes
    ----------
    ev : Evaluation
        The gains and their exact norm and passivity verdict.
    phi : array
        The gains in the whitened variables (``theta = M phi``).
    objective : float
        The solver's optimal value (for comparison only).
    tightened : bool
        Whether passivity had to be restored after the first solve.
    note : str
        What was done to restore passivity, or ``""``.
    iterations : int
        Number of convex programs solved.
    norm_frequencies, passivity_frequencies : tuple of float
        The cutting-plane method's final cuts (empty for the KYP program), reused by the certificate.
    relaxation : SampledRelaxation or None
        The cutting-plane method's last untightened program (plain passivity cuts: a relaxation of
        (14)), whose multipliers the certificate tries first.
    """

    ev: Evaluation
    phi: NDArray[np.float64]
    objective: float
    tightened: bool
    note: str
    iterations: int
    norm_frequencies: tuple[float, ...] = ()
    passivity_frequencies: tuple[float, ...] = ()
    relaxation: SampledRelaxation | None = None


@dataclass(frozen=True)
class _SampledMargin:
    """:func:`_sampled_margin`: the bound, the size of the sampled Hermitian parts and the maximizing variables."""

    bound: float
    ref: float
    phi: NDArray[np.float64] | None


@dataclass(frozen=True)
class _Candidate:
    """The best exactly passive iterate of the cutting-plane method so far."""

    ev: Evaluation
    phi: NDArray[np.float64]
    t: float
    how: str


_ANCHOR_NOTE = "the exactly passive model-matching gains were the best candidate"


def infeasible_error(margin: float, Fd: Matrix | None, Fw2: Matrix | None, detail: str) -> InfeasibleError:
    """The error for an infeasible passivity constraint, with ``margin``, ``Fd`` and ``Fw2`` attached.

    ``margin`` is ``min_w lambda_min(T_z2w2 + T_z2w2^H)`` of the best gains found
    (``Fd``, ``Fw2``; ``None`` when no gains were computed).

    Parameters
    ----------
    margin : float
        The best achievable ``min_w lambda_min(T_z2w2 + T_z2w2^H)``.
    Fd, Fw2 : array or None
        The gains that reach it, if computed.
    detail : str
        How infeasibility was shown.
    """
    return InfeasibleError(
        f"no feed-forward gains (Fd, Fw2) make T_z2w2 passive: {detail}. The feed-forward acts only through "
        "B3; change the passivity output Cd, the actuation B3 or the feedback gain F", margin=margin, Fd=Fd, Fw2=Fw2)


def design_kyp(problem: AdmittanceProblem, F: Matrix, ch1: Channel, ch2: Channel, exact2: Channel,
               M: Matrix) -> DriverResult:
    """The KYP program on the KYP channels, passivity restoration, infeasibility; ``exact2`` is the exact z2.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The state-feedback gain.
    ch1, ch2 : Channel
        The KYP channels (balanced, truncated) ``z1``, ``z2``.
    exact2 : Channel
        The exact ``z2`` channel.
    M : array
        The whitening, ``theta = M phi``.
    """
    sol = solve_kyp(ch1, ch2)
    iters = 1
    if sol.status not in OK:
        mu, phi_mu = best_margin_kyp(ch2)
        iters += 1
        if phi_mu is not None:
            ev = evaluate(problem, F, M @ phi_mu)
            scale = admittance_scale(exact2, phi_mu)
            if mu < -INFEASIBLE_MARGIN_TOL * scale:
                raise infeasible_error(mu, ev.Fd, ev.Fw2,
                                       f"the best achievable min_w lambda_min(T_z2w2 + T_z2w2^H) is {mu:.6g} < 0 "
                                  f"(exact, by the KYP lemma; the exact test of the best gains gives "
                                  f"{ev.passivity.margin:.6g})")
        raise NumericalError(
            f"the KYP program for (14) failed (solver status {sol.status!r}) although passivity is "
            "feasible; the problem is badly conditioned, try method='cutting-plane'")
    if sol.phi is None:  # conic_solve returns no point only with a failed status, handled above
        raise NumericalError(f"the KYP program for (14) returned no solution (status {sol.status!r})")
    ev = evaluate(problem, F, M @ sol.phi)
    if ev.passivity.passive:
        return DriverResult(ev, sol.phi, sol.gamma, False, "", iters)
    notes = [f"the solver's gains failed the exact passivity test (margin {ev.passivity.margin:.3g} at "
             f"w = {ev.passivity.frequency:.4g} rad/s)"]
    # Restoration 0: move towards the exactly passive model-matching gains (convexity bounds the cost).
    anchor = model_matching_anchor(problem, F, M)
    restored = restore(problem, F, M, sol.phi, anchor) if anchor is not None else None
    if restored is not None and restored.ev.hinf <= ev.hinf * (1 + RESTORATION_COST_TOL):
        notes.append(restored_note(restored.fraction, restored.ev.hinf - ev.hinf))
        return DriverResult(restored.ev, restored.phi, sol.gamma, True, "; ".join(notes), iters)
    # Restoration 1: make the KYP equality Q2 C^T = B(theta) exact.
    if sol.Q2 is not None:
        phi = project_equality(ch2, sol.phi, sol.Q2)
        ev2 = evaluate(problem, F, M @ phi)
        if ev2.passivity.passive:
            notes.append("restored by projecting (Q2, theta) onto the KYP equality Q2 C^T = B(theta)")
            return DriverResult(ev2, phi, sol.gamma, True, "; ".join(notes), iters)
    # Restoration 2: tighten to output-strict passivity and re-solve.
    scale = admittance_scale(exact2, sol.phi)
    for kappa in OSP_LADDER:
        eps = kappa / scale
        s2 = solve_kyp(ch1, ch2, osp=eps)
        iters += 1
        if s2.status not in OK or s2.phi is None:
            continue
        phi = s2.phi if s2.Q2 is None else project_equality(ch2, s2.phi, s2.Q2)
        ev2 = evaluate(problem, F, M @ phi)
        if ev2.passivity.passive:
            notes.append(f"restored by tightening to output-strict passivity T + T^H >= eps T T^H with "
                         f"eps = {eps:.3g} (cost {ev2.hinf - ev.hinf:+.3g} in the norm)")
            return DriverResult(ev2, phi, s2.gamma, True, "; ".join(notes), iters)
    if vanishing(exact2, sol.phi):
        raise VerificationError(VANISHING)
    notes.append("tightening did not restore it")
    return DriverResult(ev, sol.phi, sol.gamma, True, "; ".join(notes), iters)


def _sampled_margin(ch2: Channel, freqs: list[float]) -> _SampledMargin:
    """Upper bound on ``max_theta min_w lambda_min(T + T^H)`` from the sampled frequencies (a relaxation).

    Returns the bound, the size of the sampled Hermitian parts (for a relative
    test) and the maximizing variables.
    """
    blocks = []
    for w in freqs:
        b = passivity_block(ch2, w, 0.0)
        St = np.eye(b.S0.shape[0]) if b.kind == "psd" else np.ones_like(b.S0)
        blocks.append(Block(b.S0, St, b.Sphi, b.kind, b.tag))
    ref = max((block_size(b) for b in blocks), default=0.0)
    sol = solve_sampled(blocks, ch2.Bt.shape[0], bound_t=True)
    return _SampledMargin(-sol.t if sol.status in OK else -np.inf, ref, sol.phi)


def _with(freqs: list[float], new: list[float]) -> tuple[list[float], bool]:
    """``freqs`` with ``new`` merged in (:func:`distinct`) and whether any was new."""
    out = distinct([*freqs, *new])
    return out, len(out) > len(freqs)


def _promote(coarse: set[float], new: list[float]) -> bool:
    """Remove from ``coarse`` (Frobenius cones) the frequencies a new cut coincides with: they get the LMI."""
    hit = {w for w in coarse for v in new if w == v or (np.isfinite(w) and abs(w - v) <= FREQUENCY_MERGE_RTOL * max(abs(v), 1e-300))}
    coarse -= hit
    return bool(hit)


def design_cutting_plane(problem: AdmittanceProblem, F: Matrix, ch1: Channel, ch2: Channel, M: Matrix,
                         tol: float, max_iter: int, seed: DriverResult | None = None) -> DriverResult:
    """Exchange method: sampled programs, exact-test cuts, output-strict tightening once converged.

    Each iterate solves ``min t`` subject to ``||T_z1w2(j w)|| <= t`` on the norm
    cuts, ``T_z2w2 + T_z2w2^H >= 0`` on the passivity cuts and the exact
    conditions at ``w -> 0`` and ``w -> inf``; the exact norm and passivity test of
    its gains supply the next cuts (peak frequency, worst passivity frequency);
    an iterate whose violations already show on a fine frequency grid gets those
    as cuts without the (expensive) exact tests, unless they are only norm peaks
    within ``tol`` of ``t`` (the exact test may then already meet the stopping
    rule). Iterates approach the optimum from outside the passive set, so once the
    objective has converged the passivity cuts are tightened to output-strict
    passivity ``T + T^H >= eps T T^H`` (small ``eps``), which makes later iterates
    exactly passive after finitely many cuts; it is applied after three stalled
    programs, or after the first once the objective has settled (changed by less
    than ``tol``, relative). The best exactly passive iterate is returned, with the
    last untightened program (a relaxation of (14), whose multipliers the
    certificate tries before solving its own). Each program starts the
    interior-point method from the previous program's solution.

    Three things keep it short. The norm is imposed as an LMI only at the
    frequencies the iterates made active (the cuts), at the peaks of the
    model-matching bound and at DC (where passivity often makes it peak); on the
    rest of the initial coarse grid it enters through the implied Frobenius-norm cone
    (:func:`~admittance.feedforward.blocks.frobenius_block`), which is what the
    interior-point solver handles cheaply. The exactly passive model-matching
    gains (:func:`~admittance.feedforward.restoration.model_matching_anchor`) and
    ``seed`` (for example the KYP program's answer, whose cuts it also brings)
    are candidates from the start. The iteration stops as soon as the best
    candidate is within ``tol`` of the larger of the relaxation value and the
    model-matching lower bound (refined on the fine grid), which for many
    robots is tight.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The state-feedback gain.
    ch1, ch2 : Channel
        The exact channels ``z1``, ``z2`` in the whitened variables.
    M : array
        The whitening, ``theta = M phi``.
    tol : float
        Relative optimality tolerance.
    max_iter : int
        Largest number of programs.
    seed : DriverResult, optional
        A previous answer (the KYP program's) whose gains and cuts start the iteration.
    """
    pphi = ch1.Bt.shape[0]
    grid = frequency_grid(ch1, ch2, 16)
    fine = frequency_grid(ch1, ch2, 240)
    norm_freqs = distinct([0.0, np.inf, *grid[1::2]])
    coarse = set(norm_freqs) - {0.0}  # DC exactly from the start (where passivity often makes the norm peak)
    pass_freqs = distinct([0.0, *grid])
    if seed is not None:
        norm_freqs = distinct([*norm_freqs, *seed.norm_frequencies, seed.ev.peak])
        pass_freqs = distinct([*pass_freqs, *seed.passivity_frequencies,
                               *([seed.ev.passivity.frequency] if np.isfinite(seed.ev.passivity.frequency) else [])],
                              rtol=CUT_MERGE_RTOL)
    lower = refined_model_matching_bound(problem, F, fine)
    # The norm LMI from the first program at the peaks of the model-matching bound, where the optimum's norm
    # usually peaks too: fewer programs than learning them from a Frobenius-only first iterate (the Panda of
    # issue 14: one program instead of four).
    norm_freqs = distinct([*norm_freqs, *model_matching_peaks(problem, F, fine)])
    scale = None
    osp, ladder = 0.0, list(OSP_LADDER)
    best: _Candidate | None = None
    iters, last_t, stall = 0, np.nan, 0
    notes: list[str] = []
    anchor = model_matching_anchor(problem, F, M)
    pch = passivity_channel(ch2)
    if anchor is not None:
        ladder = []  # restoration towards the anchor replaces output-strict tightening
        best = _Candidate(anchor.ev, anchor.phi, np.nan, _ANCHOR_NOTE)
    if seed is not None and seed.ev.passivity.passive and (best is None or seed.ev.hinf < best.ev.hinf):
        best = _Candidate(seed.ev, seed.phi, seed.objective, "")
    if best is not None and best.ev.hinf <= lower * (1 + tol):
        notes = [best.how] if best.how else []
        return DriverResult(best.ev, best.phi, best.ev.hinf, False, "; ".join(notes), 0, tuple(norm_freqs),
                            tuple(pass_freqs))
    dc = dc_blocks(ch2)  # the same in every program
    relaxation: SampledRelaxation | None = None
    previous: SampledSolution | None = None
    while iters < max_iter:
        pblocks = ([passivity_block(pch, w, osp) for w in pass_freqs
                    if w > 0 or not isinstance(pch, SplitChannel) or osp > 0]
                   + asymptotic_blocks(ch2, osp))
        # The equality "G1 symmetric" stays in every program: the split channel is exact only under it
        # (without it the low-frequency cuts cannot see the skew term j w (G1 - G1^T)).
        pblocks += [b for b in dc if osp == 0.0 or b.kind == "eq"]
        prep = prepare_passivity(pblocks)
        kept, worst, where, ref = prep.kept, prep.worst, prep.where, prep.ref
        if worst < -CONSTANT_FAIL_TOL * ref:
            # At a finite frequency the slack is lambda_min(T + T^H) itself; the limits at 0 and inf only
            # say that the margin is negative.
            finite = where.startswith("passivity@") and where not in ("passivity@inf", "passivity@0+")
            raise infeasible_error(worst if finite else -0.0, None, None,
                              f"the constraint {where} does not depend on the gains and fails (slack "
                              f"{worst:.6g})")
        blocks = [(frobenius_block if w in coarse else norm_block)(ch1, w) for w in norm_freqs] + kept
        # Iterates need the relaxation only to a fraction of the optimality tolerance (the exact tests judge
        # them, and the certificate solves its own program tightly).
        # Each program starts from the previous one's solution (the interior-point method shifts it inside
        # the new cuts' cones).
        sol = solve_sampled(blocks, pphi, tol=max(SOLVER_TOL, 0.1 * tol), start=previous)
        previous = sol if sol.status in OK else None
        iters += 1
        if osp == 0.0 and sol.status in OK:
            relaxation = SampledRelaxation(blocks, tuple(norm_freqs), sol)
        if sol.status not in OK or sol.phi is None:
            if osp > 0.0 and sol.status in INFEASIBLE:
                osp = 0.0  # the tightening is too strong: fall back to the plain cuts
                ladder = []
                continue
            sm = _sampled_margin(ch2, pass_freqs)
            mu, ref, phi_mu = sm.bound, sm.ref, sm.phi
            if mu < -INFEASIBLE_MARGIN_TOL * ref:
                if phi_mu is None:
                    raise infeasible_error(mu, None, None, f"min_w lambda_min(T_z2w2 + T_z2w2^H) <= {mu:.6g} < 0 "
                                      "for all gains (sampled passivity constraints, a relaxation)")
                ev = evaluate(problem, F, M @ phi_mu)
                raise infeasible_error(ev.passivity.margin, ev.Fd, ev.Fw2,
                                  f"min_w lambda_min(T_z2w2 + T_z2w2^H) <= {mu:.6g} < 0 for all gains (sampled "
                                  f"passivity constraints, a relaxation); the best gains found reach "
                                  f"{ev.passivity.margin:.6g} (exact test)")
            raise NumericalError(f"the sampled program for (14) failed (solver status {sol.status!r}) although "
                                 "the sampled passivity constraints are feasible; try method='kyp'")
        prev_t, last_t = last_t, sol.t
        if scale is None:
            scale = admittance_scale(pch, sol.phi)
        # A cheap screen on a fine grid first: its violations become cuts directly, and the exact tests
        # (far more expensive) run on the iterates the grid cannot fault.
        gain = gain_curve(ch1, sol.phi)
        peaks = local_extrema(gain, fine, True, lambda v: v > sol.t * (1 + 0.1 * tol))
        dips = passivity_violations(pch, sol.phi, fine, PASSIVITY_SCREEN_TOL * scale)
        n0 = len(pass_freqs)
        # w = inf is not an interior extremum of the grid and has only the Frobenius cone: its exact gain is
        # checked directly (DC has the exact LMI from the first program).
        if np.inf in coarse and gain_at(ch1, sol.phi, np.inf) > sol.t * (1 + 0.1 * tol):
            peaks.append(np.inf)
        promoted = _promote(coarse, peaks)
        norm_freqs, grew = _with(norm_freqs, peaks)
        pass_freqs = distinct([*pass_freqs, *dips], rtol=CUT_MERGE_RTOL)
        _LOG.debug("program %d: t %.10g osp %.3g, screen: %d peaks %s, %d dips %s", iters, sol.t, osp, len(peaks),
                   peaks, len(dips), dips)
        screened = grew or promoted or len(pass_freqs) > n0
        # Only norm peaks within tol of t (no passivity dip): the exact test may already meet the stopping
        # rule, so it runs (the peaks are cuts for the next program either way).
        minor = (not dips and bool(peaks) and np.inf not in peaks
                 and float(gain(np.array(peaks)).max()) <= sol.t * (1 + tol))
        if screened and not minor:
            continue
        ev = evaluate(problem, F, M @ sol.phi)
        if ev.passivity.passive and (best is None or ev.hinf < best.ev.hinf):
            best = _Candidate(ev, sol.phi, sol.t, "")
        elif not ev.passivity.passive and anchor is not None and osp == 0.0:
            restored = restore(problem, F, M, sol.phi, anchor)
            if restored is not None and (best is None or restored.ev.hinf < best.ev.hinf):
                best = _Candidate(restored.ev, restored.phi, sol.t,
                                  restored_note(restored.fraction, restored.ev.hinf - ev.hinf))
        _LOG.debug("  exact: hinf %.10g at %.4g, margin %.3g at %.4g; best %s, lower %.10g", ev.hinf, ev.peak,
                   ev.passivity.margin, ev.passivity.frequency, None if best is None else f"{best.ev.hinf:.10g}",
                   lower)
        if best is not None and best.ev.hinf <= max(sol.t, lower) * (1 + tol):
            break
        added = screened
        if ev.hinf > sol.t * (1 + 0.1 * tol):
            promoted = _promote(coarse, [ev.peak])
            norm_freqs, grew = _with(norm_freqs, [ev.peak])
            added |= grew or promoted
        if not ev.passivity.passive:
            n0 = len(pass_freqs)
            # Every violation the fine grid shows, however small: the exact test has already failed, and
            # one cut per program converges slowly where the passivity margin is flat near zero.
            new = passivity_violations(pch, sol.phi, fine, 0.0)
            if np.isfinite(ev.passivity.frequency):
                new.append(ev.passivity.frequency)
            pass_freqs = distinct([*pass_freqs, *new], rtol=CUT_MERGE_RTOL)
            added |= len(pass_freqs) > n0
        if not ev.passivity.passive:
            stall = stall + 1 if ev.passivity.margin >= -STALL_MARGIN * scale else 0
            # Tiny violations once the objective has settled: the cuts alone would converge slowly.
            settled = abs(sol.t - prev_t) <= tol * abs(sol.t)
            if stall >= 3 or not added or (settled and stall >= 1):
                if not ladder:
                    if not added:
                        break
                else:
                    # Tiny violations between cuts: tighten so that later iterates are strictly inside.
                    osp, stall = ladder.pop(0) / scale, 0
                    notes.append(f"passivity cuts tightened to output-strict passivity (eps = {osp:.3g})")
        elif not added:
            break
    if best is None:
        if sol.phi is not None and vanishing(ch2, sol.phi):
            raise VerificationError(VANISHING)
        raise NumericalError(
            f"the cutting-plane iteration found no exactly passive gains in {iters} programs (last "
            f"relaxation value {last_t:.6g}); try method='kyp'")
    tightened = bool(notes) or (bool(best.how) and best.how != _ANCHOR_NOTE)
    if best.how:
        notes.append(best.how)
    return DriverResult(best.ev, best.phi, best.t, tightened, "; ".join(notes), iters, tuple(norm_freqs),
                        tuple(pass_freqs), relaxation)
