"""The entry point :func:`feedforward_design` and its result :class:`FeedforwardDesign`.

Validates the input, splits a decoupled problem into blocks
(:mod:`admittance.decomposition`), lifts and whitens the channels, picks the
method (``"auto"``: by the reduced lifted order), runs the driver
(:mod:`~admittance.feedforward.drivers`) and certifies the answer
(:mod:`~admittance.feedforward.certificate`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._conic import solver_counts, solvers_since
from .._lti import SS, unstable_pole
from .._threads import problem_order, with_blas_policy
from ..closedloop import nominal_maps
from ..exceptions import AssumptionError, InfeasibleError, InvalidInputError, NumericalError, VerificationError
from ..freedrive import free_directions
from ..problem import AdmittanceProblem
from ..tolerances import ASSEMBLY_TOL, AUTO_KYP_MAX_STATES
from ..validation import as_matrix
from .certificate import CERTIFICATE_TOL, GAP_TARGET, LowerBound, certify
from .channels import Channel, kyp_channel, lift, whitening
from .drivers import DriverResult, design_cutting_plane, design_kyp
from .free_drive import free_drive_feedforward
from .restoration import Anchor, certification_limit, evaluate, model_matching_anchor, restore

if TYPE_CHECKING:
    from ..analysis import PassivityResult
    from ..decomposition import Split

__all__ = ["METHODS", "FeedforwardMethod", "AUTO_KYP_MAX_STATES", "FeedforwardDesign", "feedforward_design"]

Matrix = NDArray[np.float64]


#: Accepted values of ``method``.
METHODS = ("kyp", "cutting-plane", "auto")
#: Their type.
FeedforwardMethod = Literal["kyp", "cutting-plane", "auto"]


@dataclass(frozen=True)
class FeedforwardDesign:
    """The feed-forward design (14) and its certificate.

    Attributes
    ----------
    Fd : (m, n) array
        Feed-forward gain on the desired state ``x_d``.
    Fw2 : (m, q2) array
        Feed-forward gain on the interaction force ``w2``.
    hinf_z1w2 : float
        Exact ``||T_z1w2||_inf`` of the closed loop (15) with these gains.
    peak_frequency : float
        Frequency (rad/s) where the norm is attained (``inf`` for the feed-through).
    lower_bound : float
        Certified lower bound on the optimal value of (14).
    lower_bound_source : str
        Which relaxation gave ``lower_bound``: ``"model matching"``, ``"sampled relaxation (dual)"``
        (the certificate's own program) or
        :data:`~admittance.feedforward.certificate.REUSED_SOURCE` (the cutting-plane method's last
        untightened program).
    passive : bool
        Verdict of the exact positive-real test of ``T_z2w2`` (always true).
    passivity_margin : float
        ``min_omega lambda_min(T_z2w2 + T_z2w2^H)`` from the exact test (zero
        for a strictly proper admittance, which vanishes at infinity).
    passivity_frequency : float
        Frequency of that minimum.
    solver : str
        The solver and formulation, e.g. ``"clarabel (KYP LMI)"``.
    method : str
        ``"kyp"`` or ``"cutting-plane"`` (the resolved method for ``"auto"``).
    solver_objective : float
        The solver's optimal value (for comparison only; ``hinf_z1w2`` is exact).
    tightened : bool
        Whether passivity had to be restored after the first solve.
    note : str
        What was done to restore passivity, or ``""``.
    iterations : int
        Number of convex programs solved.
    passivity_tolerance : float
        The tolerance a negative ``passivity_margin`` was accepted to
        (:attr:`admittance.analysis.PassivityResult.tolerance`; ``0`` for a margin >= 0).
    admittance_passivity : PassivityResult or None
        The exact passivity test of ``T_z2w2`` behind ``passive``, ``passivity_margin`` and
        ``passivity_frequency`` (with the passivity indices), so that a caller need not repeat it.
    """

    Fd: Matrix
    Fw2: Matrix
    hinf_z1w2: float
    peak_frequency: float
    lower_bound: float
    lower_bound_source: str
    passive: bool
    passivity_margin: float
    passivity_frequency: float
    solver: str
    method: str
    solver_objective: float
    tightened: bool
    note: str
    iterations: int
    passivity_tolerance: float = float("nan")
    admittance_passivity: PassivityResult | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("Fd", "Fw2"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def passivity_verdict(self) -> str:
        """``"passive"`` only for a margin >= 0, else ``"passive within tolerance T"`` (:func:`~admittance.analysis.passivity_verdict`)."""
        from ..analysis import passivity_verdict

        return passivity_verdict(self.passive, self.passivity_margin, self.passivity_tolerance)

    @property
    def gap(self) -> float:
        """Relative certificate gap ``(hinf_z1w2 - lower_bound) / hinf_z1w2``."""
        return float((self.hinf_z1w2 - self.lower_bound) / max(self.hinf_z1w2, np.finfo(float).tiny))

    def maps(self, problem: AdmittanceProblem, F: ArrayLike) -> tuple[SS, SS]:
        """``(T_z1w2, T_z2w2)`` of (15) with these gains (see :func:`~admittance.closedloop.nominal_maps`)."""
        return nominal_maps(problem, F, self.Fd, self.Fw2)


def _validate(problem: AdmittanceProblem, F: ArrayLike, method: str) -> Matrix:
    if not isinstance(problem, AdmittanceProblem):
        raise InvalidInputError(f"problem must be an AdmittanceProblem; found {type(problem).__name__}")
    if method not in METHODS:
        raise InvalidInputError(f"method must be one of {', '.join(map(repr, METHODS))}; found {method!r}")
    P, Dm = problem.plant, problem.desired
    F = as_matrix("F", F, (P.m, P.n))
    pole = unstable_pole(P.A + P.B3 @ F)
    if pole is not None:
        raise InvalidInputError(
            f"F must stabilize A + B3 F; its eigenvalue {pole:.6g} is not in the open "
            "left half-plane. Pass the state-feedback gain of h2_design(problem).F")
    pole = unstable_pole(Dm.Ad)
    if pole is not None:
        raise AssumptionError(
            f"Assumption 2 fails: Ad is not Hurwitz (eigenvalue {pole:.6g}); (14) "
            "needs a stable desired admittance", "Assumption 2")
    return F


@with_blas_policy(problem_order)
def feedforward_design(
    problem: AdmittanceProblem,
    F: ArrayLike,
    *,
    method: FeedforwardMethod = "auto",
    tol: float = 1e-7,
    max_iter: int = 60,
    split: bool = True,
) -> FeedforwardDesign:
    """Globally optimal feed-forward gains ``(F_d, F_w2)`` of problem (14), certified.

    Parameters
    ----------
    problem
        The design problem.
    F : (m, n) array
        Stabilizing state-feedback gain, normally ``h2_design(problem).F`` (13).
    method
        ``"kyp"``: one semidefinite program from the dual KYP lemma (exact, for
        small lifted orders); ``"cutting-plane"``: frequency-sampled programs with
        exact-test cuts (for large orders); ``"auto"`` (default) picks ``"kyp"``
        when the reduced lifted order is at most ``AUTO_KYP_MAX_STATES``.
    tol
        Relative optimality tolerance of the cutting-plane iteration.
    max_iter
        Largest number of cutting-plane iterations.
    split
        Solve independent blocks separately when the problem decouples in some
        orthogonal coordinates (:mod:`admittance.decomposition`; a chain of
        joints, for example). The assembled gains are verified on the complete
        loop, and the largest block lower bound certifies them.

    Returns
    -------
    FeedforwardDesign
        Gains, exact ``||T_z1w2||_inf``, certified lower bound, exact passivity verdict.

    Raises
    ------
    InvalidInputError
        ``F`` of the wrong shape or not stabilizing, unknown ``method``.
    AssumptionError
        ``Ad`` not Hurwitz (Assumption 2).
    InfeasibleError
        No gains make ``T_z2w2`` passive; ``exc.margin`` is the best achievable
        ``min_w lambda_min(T_z2w2 + T_z2w2^H)``.
    NumericalError
        The solver failed and the problem is not provably infeasible.
    VerificationError
        The returned gains fail the exact passivity test after restoration, or the
        certified lower bound exceeds the achieved norm beyond tolerance.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> from admittance.nominal import h2_design
    >>> p = paper()
    >>> d = feedforward_design(p, h2_design(p).F)
    >>> round(d.hinf_z1w2, 6), d.passive, d.gap < 1e-5
    (3.9998, True, True)
    """
    if isinstance(problem, AdmittanceProblem) and free_directions(problem.desired.Ad):
        # Remark 1, free drive: (14) on the problem with the desired model's drift removed.
        F = as_matrix("F", F, (problem.plant.m, problem.plant.n))
        return free_drive_feedforward(problem, F, feedforward_design, method=method, tol=tol, max_iter=max_iter,
                                      split=split)
    F = _validate(problem, F, method)
    if split:
        from ..decomposition import split_feedforward

        parts = split_feedforward(problem, F)
        if parts is not None:
            return _design_split(problem, F, parts, method, tol, max_iter)
    before = solver_counts()
    ch1, ch2 = lift(problem, F)
    M = whitening(ch1, ch2)
    ch1, ch2 = ch1.reparametrize(M), ch2.reparametrize(M)
    k1, k2 = kyp_channel(ch1), kyp_channel(ch2)
    auto = method == "auto"
    notes: list[str] = []
    if auto:
        method = "kyp" if k1.order + k2.order <= AUTO_KYP_MAX_STATES else "cutting-plane"
    result: DriverResult | None = None
    solver = "clarabel (KYP LMI)"
    if method == "kyp":
        try:
            result = design_kyp(problem, F, k1, k2, ch2, M)
        except NumericalError as exc:
            if not auto:
                raise
            # A solver failure on a feasible problem is a reason to take the other method, not to refuse.
            why = exc.args[0].split(";")[0]
            # Said once: a message that already names the KYP program is not wrapped in the same words again.
            notes.append(f"{why if why.startswith('the KYP program') else f'the KYP program failed ({why})'}; "
                         "fell back to the cutting-plane method")
            method = "cutting-plane"
        else:
            if auto and not result.ev.passivity.passive:
                # The KYP optimum sits on the passivity boundary; where the solver's tolerance leaves it
                # marginally outside (seen near a zero of T_z2w2 at s = 0 in badly scaled coordinates) and
                # the restoration fails, the cutting-plane method, whose cuts are the exact test's own
                # violating frequencies, still reaches a certified, exactly passive answer.
                notes.append(f"the KYP answer was not exactly passive ({result.note}); fell back to the "
                             "cutting-plane method")
                method = "cutting-plane"
    accept = min(tol, GAP_TARGET)
    bound: LowerBound | None = None
    if method == "kyp" and result is not None:
        bound = _certified(problem, F, ch1, ch2, result, accept)
        gap = (result.ev.hinf - bound.value) / max(result.ev.hinf, np.finfo(float).tiny)
        if auto and gap > GAP_TARGET:
            # Polish: the exchange method, seeded with the KYP answer (a candidate from the start) and its
            # frequencies, certified on its own; the better gains and the better bound are kept (each bound
            # is valid for (14) whatever gains it was computed at).
            kyp_result, kyp_bound = result, bound
            try:
                cp = design_cutting_plane(problem, F, ch1, ch2, M, tol, max_iter, seed=result)
                cp_bound = _certified(problem, F, ch1, ch2, cp, accept)
            except NumericalError as exc:
                # The polish is an improvement, not a condition: its failure leaves the KYP answer, which
                # is exactly passive and certified on its own (the note below states its gap).
                notes.append(f"the KYP answer was certified to a gap of {gap:.1e} only; the cutting-plane polish "
                             f"failed ({exc.args[0].split(';')[0]}), the KYP gains are kept")
            else:
                better = cp.ev.hinf < kyp_result.ev.hinf
                result = cp if better else kyp_result
                bound = max(kyp_bound, cp_bound, key=lambda b: b.value)
                notes.append(f"the KYP answer was certified to a gap of {gap:.1e} only; polished by the "
                             "cutting-plane method seeded with it"
                             + ("" if better else " (the KYP gains stayed the best)"))
                method = "cutting-plane" if better else "kyp"
    if method == "cutting-plane":
        if bound is None:  # not yet solved by it (the KYP answer, if any, failed: only a seed)
            try:
                result = design_cutting_plane(problem, F, ch1, ch2, M, tol, max_iter, seed=result)
            except NumericalError as exc:
                # Last in the fallback order: say whether any gains could pass the exact test here at all.
                limit = certification_limit(problem, F, M)
                if limit is None:
                    raise
                raise NumericalError(f"{limit} ({exc.args[0].split(';')[0]})") from exc
            bound = _certified(problem, F, ch1, ch2, result, accept)
        solver = f"{solvers_since(before)} (frequency cutting-plane)"
    assert result is not None and bound is not None
    if auto:
        result, bound = _polish_with_relaxation(problem, F, ch1, ch2, M, result, bound, accept, notes)
    ev = result.ev
    note = "; ".join([*notes, *([result.note] if result.note else [])])
    lb, source = bound.value, bound.source
    if lb > ev.hinf * (1 + CERTIFICATE_TOL) + 1e-300:
        raise VerificationError(
            f"certificate inconsistent: lower bound {lb:.12g} ({source}) exceeds the achieved exact "
            f"norm {ev.hinf:.12g}; the problem is too badly conditioned for a reliable certificate")
    gap = (ev.hinf - lb) / max(ev.hinf, np.finfo(float).tiny)
    if auto and gap > GAP_TARGET:
        note = "; ".join([*([note] if note else []), f"certified gap {gap:.1e} is above the target {GAP_TARGET:g}: "
                          "the gains are exactly passive but may be that far from optimal"])
    return FeedforwardDesign(
        Fd=ev.Fd, Fw2=ev.Fw2, hinf_z1w2=ev.hinf, peak_frequency=ev.peak, lower_bound=float(lb),
        lower_bound_source=source, passive=bool(ev.passivity.passive),
        passivity_margin=float(ev.passivity.margin), passivity_frequency=float(ev.passivity.frequency),
        solver=solver, method=method, solver_objective=float(result.objective), tightened=result.tightened,
        note=note, iterations=result.iterations, passivity_tolerance=float(ev.passivity.tolerance),
        admittance_passivity=ev.passivity)


def _certified(problem: AdmittanceProblem, F: Matrix, ch1: Channel, ch2: Channel, result: DriverResult,
               accept: float) -> LowerBound:
    """The exact passivity verdict of a driver's gains enforced, then their certified lower bound."""
    ev = result.ev
    if not ev.passivity.passive:
        raise VerificationError(
            "the feed-forward gains fail the exact passivity test after restoration (margin "
            f"{ev.passivity.margin:.3g} at w = {ev.passivity.frequency:.6g} rad/s); {result.note}")
    return certify(problem, F, ch1, ch2, result.phi, ev, result.norm_frequencies, result.passivity_frequencies,
                   accept=accept, previous=result.relaxation)


def _polish_with_relaxation(problem: AdmittanceProblem, F: Matrix, ch1: Channel, ch2: Channel, M: Matrix,
                            result: DriverResult, bound: LowerBound, accept: float, notes: list[str],
                            rounds: int = 2) -> tuple[DriverResult, LowerBound]:
    """Gains from the certificate's own relaxation, when they beat the driver's and the gap is above target.

    The minimizer of the sampled relaxation solved by :func:`certify` meets every
    sampled constraint; where the returned gains are not optimal (a KYP answer a
    little inside the passive set, say) it is closer to the optimum, and usually
    passive to within the exact test's tolerance, or a tiny step towards the
    model-matching anchor away from it (:func:`~admittance.feedforward.restoration.restore`).
    Such gains, when exactly passive and better, replace the driver's and are certified
    in turn; every bound computed stays valid, the best is kept.
    """
    anchor: Anchor | None | bool = False
    for _ in range(rounds):
        gap = (result.ev.hinf - bound.value) / max(result.ev.hinf, np.finfo(float).tiny)
        if gap <= GAP_TARGET or bound.point is None:
            break
        phi = np.asarray(bound.point, dtype=float)
        ev = evaluate(problem, F, M @ phi)
        how = "the certificate's relaxation minimizer"
        if not ev.passivity.passive:
            if anchor is False:
                anchor = model_matching_anchor(problem, F, M)
            restored = restore(problem, F, M, phi, anchor) if isinstance(anchor, Anchor) else None
            if restored is None:
                break
            ev, phi = restored.ev, restored.phi
            how += f" moved a fraction {restored.fraction:.3g} towards the model-matching gains"
        if not ev.passivity.passive or ev.hinf >= result.ev.hinf:
            break
        candidate = DriverResult(ev, phi, result.objective, result.tightened, result.note, result.iterations + 1,
                                 result.norm_frequencies, result.passivity_frequencies)
        try:
            new = _certified(problem, F, ch1, ch2, candidate, accept)
        except VerificationError:
            break
        notes.append(f"polished with {how} (||T_z1w2|| {result.ev.hinf:.10g} -> {ev.hinf:.10g})")
        result, bound = candidate, max(bound, new, key=lambda b: b.value)
    return result, bound


def _design_split(problem: AdmittanceProblem, F: Matrix, parts: Split, method: FeedforwardMethod, tol: float,
                  max_iter: int) -> FeedforwardDesign:
    """(14) block by block (:mod:`admittance.decomposition`), assembled and verified on the whole loop."""
    designs = []
    for i, b in enumerate(parts.blocks):
        try:
            designs.append(feedforward_design(b.problem, b.F, method=method, tol=tol, max_iter=max_iter,
                                              split=False))
        except InfeasibleError as exc:
            # Compression: if no gains make block i passive, none make the whole admittance passive.
            raise InfeasibleError(f"block {i + 1} of {len(parts.blocks)} of the decoupled problem: {exc}",
                                  margin=exc.margin, Fd=exc.Fd, Fw2=exc.Fw2) from None
    Fd, Fw2 = parts.assemble([(d.Fd, d.Fw2) for d in designs])
    theta = np.r_[Fd.ravel(order="F"), Fw2.ravel(order="F")]
    ev = evaluate(problem, F, theta)
    if not ev.passivity.passive:
        raise VerificationError(
            f"the assembled feed-forward gains of {len(designs)} decoupled blocks fail the exact passivity test "
            f"(margin {ev.passivity.margin:.3g} at w = {ev.passivity.frequency:.6g} rad/s) although every block "
            "passes it; retry with split=False")
    best = max(range(len(designs)), key=lambda i: designs[i].lower_bound)
    lb = designs[best].lower_bound
    worst = max(d.hinf_z1w2 for d in designs)
    if lb > ev.hinf * (1 + CERTIFICATE_TOL) or abs(ev.hinf - worst) > ASSEMBLY_TOL * max(worst, 1e-300):
        raise VerificationError(
            f"the decoupled blocks do not add up: the assembled ||T_z1w2||_inf is {ev.hinf:.12g}, the largest "
            f"block norm {worst:.12g} and the largest block lower bound {lb:.12g}; retry with split=False")
    methods = sorted({d.method for d in designs})
    notes = [f"{len(designs)} independent blocks in orthogonal coordinates (largest coupling dropped: "
             f"{parts.coupling:.1e} relative)"]
    notes += [f"block {i + 1}: {d.note}" for i, d in enumerate(designs) if d.note]
    return FeedforwardDesign(
        Fd=ev.Fd, Fw2=ev.Fw2, hinf_z1w2=ev.hinf, peak_frequency=ev.peak, lower_bound=float(lb),
        lower_bound_source=f"{designs[best].lower_bound_source}, block {best + 1} of {len(designs)}",
        passive=True, passivity_margin=float(ev.passivity.margin),
        passivity_frequency=float(ev.passivity.frequency),
        solver=f"{designs[best].solver}, {len(designs)} decoupled blocks", method="+".join(methods),
        solver_objective=float(max(d.solver_objective for d in designs)),
        tightened=any(d.tightened for d in designs), note="; ".join(notes),
        iterations=sum(d.iterations for d in designs), passivity_tolerance=float(ev.passivity.tolerance),
        admittance_passivity=ev.passivity)
