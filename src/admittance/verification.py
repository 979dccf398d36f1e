"""Theorem 2, measured: the nominal and the robust performance are decoupled.

Theorem 2 of the paper states, for the complete controller (11) with the
robustification ``Q`` of Theorem 1 (18):

(i) ``T_z1w2`` and ``T_z2w2`` (admittance tracking and passivity) are
    determined by ``(F, F_d, F_w2)`` alone, whatever ``Q`` is: they equal the
    maps (15) and the maps of the same loop without ``Q``;
(ii) ``T_z1w1`` equals the closed loop (19) of the plant with the central
    H-infinity controller alone, whatever ``(F, F_d, F_w2)`` are.

Each statement is checked as the H-infinity norm of the difference of two
transfer matrices, built by parallel connection with a minus sign
(``[[A1, 0], [0, A2]]``, ``[B1; B2]``, ``[C1, -C2]``, ``D1 - D2``): both sides are
stable realizations, so the difference is stable and
:func:`~admittance.analysis.hinf_norm` applies (the desired-model states need
``Ad`` Hurwitz, Assumption 2; for a free-drive desired model, Remark 1, both loops and
(15) are first stripped of the desired model's drift and of the controller's exactly
uncontrollable copy of it by :func:`admittance.freedrive.finite_loop`, which checks that
the couplings it removes vanish). Realizations are never compared entry by entry.
For (i) the parallel connection is put in coordinates where (15) is subtracted
from its copy inside the loop (:func:`embedded_difference`, a similarity, so the
transfer matrix is the same): the Hamiltonian pencil then sees small entries
instead of two large branches that cancel, which it resolves poorly. (ii) is
measured the same way, with the central loop (19) embedded in the w1 loop in
the coordinates of :func:`_central_in_loop`, the state groups balanced and the
exactly uncontrollable or unobservable ones removed (:func:`_group_balance`). The
residual is the exact norm for realizations up to :data:`EXACT_MAX_STATES`
states and a certified upper bound above (a single pencil solve at a level
near the sampled gain); the loop without ``Q`` is compared with (15) as well,
and the with/without-``Q`` residual is bounded by the sum of the two.

In exact arithmetic every difference is zero: (i) because the residual
``f = C3 x_hat - y`` obeys ``e' = (A + L C3) e + (B1 + L D31) w1``,
``f = -C3 e - D31 w1`` with ``e = x - x_hat``, so ``w2`` never reaches ``Q``;
(ii) because ``Q`` re-creates the central controller's input ``y`` from ``f``
(see :mod:`admittance.robust`). The measured residuals are rounding errors;
the tolerance :data:`THEOREM2_RTOL` is relative to the norm of the map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._lti import SS, difference
from ._threads import problem_order, with_blas_policy
from .closedloop import closed_loop, loop_states, nominal_maps, subsystem
from .controller import assemble_controller
from .exceptions import InvalidInputError, VerificationError
from .nominal import NominalDesign
from .problem import AdmittanceProblem
from .robust import RobustDesign, central_closed_loop, w1_loop
from .tolerances import EXACT_MAX_STATES, ROUNDING_CAP, THEOREM2_RTOL

__all__ = ["THEOREM2_RTOL", "ROUNDING_CAP", "Theorem2Check", "Theorem2Report", "check_theorem2", "difference", "embedded_difference"]


def embedded_difference(Ga: SS, Gb: SS, V: np.ndarray) -> SS:
    """``Ga - Gb`` when ``V`` maps the states of ``Gb`` onto an invariant subspace of ``Ga`` that realizes it.

    If ``A_a V = V A_b``, ``B_a = V B_b`` and ``C_a V = C_b`` (in exact arithmetic),
    the change of coordinates ``[x_a; x_b] -> [x_a - V x_b; x_b]`` of the parallel
    connection gives

    ``[[A_a, A_a V - V A_b], [0, A_b]]``, ``[B_a - V B_b; B_b]``, ``[C_a, C_a V - C_b]``,

    the same transfer matrix, in which every path from input to output crosses a
    block that is zero up to rounding. The small norm then comes from small
    matrix entries rather than from the cancellation of two large branches, which
    the Hamiltonian pencil of :func:`~admittance.analysis.hinf_norm` cannot
    resolve well (its rounding scales with the branches, ``1e6`` times the
    difference for a controller with gains of order ``1e3``). ``V`` has entries
    0 and 1 here, so forming the blocks adds no rounding of its own.

    Parameters
    ----------
    Ga, Gb : SS
        Realizations with the same numbers of inputs and outputs.
    V : array
        The embedding of the states of ``Gb`` into those of ``Ga``.
    """
    Aa, Ba, Ca, Da = Ga
    Ab, Bb, Cb, Db = Gb
    if V.shape != (Aa.shape[0], Ab.shape[0]) or Da.shape != Db.shape:
        raise InvalidInputError(f"embedding of shape {V.shape} does not fit systems of orders {Aa.shape[0]}, "
                                f"{Ab.shape[0]} (or their shapes differ: {Da.shape}, {Db.shape})")
    Bt, Ct, Aab = Ba - V @ Bb, Ca @ V - Cb, Aa @ V - V @ Ab
    sa, sb = _block_scales(Aa, Ab, Aab, Bt, Bb, Ca, Ct)
    A = np.block([[Aa, Aab * (sb / sa)], [np.zeros((Ab.shape[0], Aa.shape[0])), Ab]])
    return SS(A, np.vstack([Bt / sa, Bb / sb]), np.hstack([Ca * sa, Ct * sb]), Da - Db)


def _block_scales(Aa: np.ndarray, Ab: np.ndarray, Aab: np.ndarray, Bt: np.ndarray, Bb: np.ndarray,
                  Ca: np.ndarray, Ct: np.ndarray) -> tuple[float, float]:
    """State scalings ``(s_a, s_b)`` of the two blocks (states divided by them): a diagonal similarity.

    The main path of the difference is ``w -> x_b -> (A_a V - V A_b) -> x_a -> z``,
    small only through its middle factor. Scaling the coupling up to the size of
    ``A`` and then ``B_b`` against ``C_a`` moves that smallness into the input and
    output matrices, ``sqrt(|B_b| |A_ab| |C_a| / |A|)`` each: the level-set pencil,
    whose rounding scales with ``|C|^2 / level``, is then well scaled at levels
    near the norm. Without coupling each block is balanced on its own.
    """
    def nrm(M: np.ndarray) -> float:
        return float(np.linalg.norm(M))

    a, alpha = max(nrm(Aa), nrm(Ab)), nrm(Aab)
    beta, gamma = nrm(Bb), nrm(Ca)
    if alpha > 0 and a > 0 and beta > 0 and gamma > 0:
        r = a / alpha  # s_b / s_a
        sa = float(np.sqrt(beta / (r * gamma)))
        return sa, r * sa

    def own(B: np.ndarray, C: np.ndarray) -> float:
        nb, nc = nrm(B), nrm(C)
        return float(np.sqrt(nb / nc)) if nb > 0 and nc > 0 else 1.0

    return own(Bt, Ca), own(Bb, Ct)


def _central_difference(w1: SS, central: SS, n: int) -> SS:
    """``w1 - central`` for (ii): the central loop subtracted from its copy inside the loop, balanced by groups."""
    loop, groups = _central_in_loop(w1, n)
    Nc = central.A.shape[0]
    V = np.zeros((loop.A.shape[0], Nc))
    V[:Nc, :Nc] = np.eye(Nc)  # [x; x_c] -> [x; x_h]
    if Nc != groups[0].size:
        return difference(w1, central)  # not the structure of (18): compare plainly
    E = embedded_difference(loop, central, V)
    N = loop.A.shape[0]
    return _group_balance(E, groups + [np.arange(N, N + Nc)])


def _group_balance(G: SS, groups: list[np.ndarray], sweeps: int = 10) -> SS:
    """A block-diagonal similarity that balances each group's coupling in against its coupling out.

    Osborne's balancing on groups of states: group ``k`` is scaled by ``f`` (rows
    divided, columns multiplied, so its own block of ``A`` is unchanged) until the
    Frobenius norms of ``[A(k, other), B(k, :)]`` and ``[A(other, k); C(:, k)]``
    agree. A path whose gain is the product of a tiny and a large factor then has
    both of the size of their geometric mean, which keeps the level-set pencil's
    rounding (it scales with the largest entries) at the level of the path's gain.
    Groups that are exactly uncontrollable or unobservable are removed first.
    (For the two blocks of :func:`embedded_difference` the closed-form scaling of
    :func:`_block_scales` does better: it puts the whole smallness of the coupling
    into ``B`` and ``C``, where this iteration spreads it over three factors.)
    """
    A, B, C, D = (np.array(M, dtype=float, copy=True) for M in G)
    # A group with no coupling in at all (no input, no entry of A from other states: exactly zero, not
    # small) is uncontrollable, one with no coupling out is unobservable: either contributes nothing to the
    # transfer matrix, exactly, and is removed (it could not be balanced: one side is zero).
    while True:
        N = A.shape[0]
        drop = None
        for g, idx in enumerate(groups):
            other = np.setdiff1d(np.arange(N), idx)
            into = not (A[np.ix_(idx, other)].any() or B[idx].any())
            out = not (A[np.ix_(other, idx)].any() or C[:, idx].any())
            if into or out:
                drop = g
                break
        if drop is None or len(groups) == 1:
            break
        keep = np.setdiff1d(np.arange(N), groups[drop])
        A, B, C = A[np.ix_(keep, keep)], B[keep], C[:, keep]
        rest = [idx for g, idx in enumerate(groups) if g != drop]
        groups = [np.searchsorted(keep, idx) for idx in rest]
    N = A.shape[0]
    for _ in range(sweeps):
        changed = False
        for idx in groups:
            other = np.setdiff1d(np.arange(N), idx)
            r = float(np.sum(A[np.ix_(idx, other)] ** 2) + np.sum(B[idx] ** 2))
            c = float(np.sum(A[np.ix_(other, idx)] ** 2) + np.sum(C[:, idx] ** 2))
            if r <= 0.0 or c <= 0.0:
                continue
            f = (r / c) ** 0.25
            if abs(np.log2(f)) < 1.0:
                continue
            f = 2.0 ** np.round(np.log2(f))  # powers of two: the scaling adds no rounding
            A[idx, :] /= f
            A[:, idx] *= f
            B[idx] /= f
            C[:, idx] *= f
            changed = True
        if not changed:
            break
    return SS(A, B, C, D)


def _central_in_loop(w1: SS, n: int) -> tuple[SS, list[np.ndarray]]:
    """The w1 loop ``[x; x_hat; x_a; x_h]`` in the coordinates ``[x; x_h; x_hat - x_a; x_hat]``.

    With ``Q`` of (18) (states ``[x_a; x_h]``) the complete controller outputs
    ``u = F (x_hat - x_a) + F_h x_h`` and ``x_hat - x_a`` obeys
    ``(A + B3 F)(x_hat - x_a)`` with no input, so in these coordinates the loop is
    the central loop (19) on ``[x; x_h]``, an uncontrollable block and an
    unobservable one (``x_hat``): Theorem 2 (ii) in exact arithmetic. The change of
    coordinates has entries 0 and 1 only. Returns the system and its state groups.
    """
    N = w1.A.shape[0]
    nh = N - 3 * n
    T = np.zeros((N, N))
    I = np.eye(n)
    T[:n, :n] = I                                   # x
    T[n:n + nh, 3 * n:] = np.eye(nh)                # x_h
    T[n + nh:2 * n + nh, n:2 * n] = I               # d = x_hat - x_a
    T[n + nh:2 * n + nh, 2 * n:3 * n] = -I
    T[2 * n + nh:, n:2 * n] = I                     # x_hat
    Ti = np.zeros((N, N))                           # x = x, x_hat = x_hat, x_a = x_hat - d, x_h = x_h
    Ti[:n, :n] = I
    Ti[n:2 * n, 2 * n + nh:] = I
    Ti[2 * n:3 * n, 2 * n + nh:] = I
    Ti[2 * n:3 * n, n + nh:2 * n + nh] = -I
    Ti[3 * n:, n:n + nh] = np.eye(nh)
    A, B, C, D = w1
    # [x; x_h] is one group: it is the central loop, internally coupled at the size of the gains.
    groups = [np.arange(0, n + nh), np.arange(n + nh, 2 * n + nh), np.arange(2 * n + nh, N)]
    return SS(T @ A @ Ti, T @ B, C @ Ti, D), groups


@dataclass(frozen=True)
class Theorem2Check:
    """One statement of Theorem 2, measured.

    Attributes
    ----------
    name
        Short label, e.g. ``"(ii) T_z1w1"``.
    statement
        What is compared with what.
    absolute
        ``||T_a - T_b||_inf``.
    reference_norm
        ``||T_b||_inf`` (the map the statement is about).
    relative
        ``absolute / reference_norm`` (``0`` if both are zero).
    ok
        ``relative <= tolerance``.
    bound
        Whether ``absolute`` is a certified upper bound (difference realizations
        above :data:`EXACT_MAX_STATES` states) instead of the exact norm.
    tolerance
        What ``relative`` was held to: ``max(rtol, min(ROUNDING_CAP, rounding level))``
        (:func:`~admittance.analysis.norms.rounding_floor` of the realizations).
    part
        The part of Theorem 2 the check is about: ``"i"`` (the nominal maps do not
        depend on ``Q``) or ``"ii"`` (``T_z1w1`` is the central loop's).
    """

    name: str
    statement: str
    absolute: float
    reference_norm: float
    relative: float
    ok: bool
    bound: bool = False
    """``absolute`` is a certified upper bound rather than the exact norm (large realizations)."""
    tolerance: float = THEOREM2_RTOL
    """The tolerance ``relative`` was held to: the report's ``rtol``, or the rounding level of the
    realizations compared when that is larger (at most :data:`ROUNDING_CAP`)."""
    part: str = "i"
    """``"i"`` or ``"ii"``: the part of Theorem 2."""


@dataclass(frozen=True)
class Theorem2Report:
    """All Theorem 2 checks for one design.

    Attributes
    ----------
    checks
        The measured statements, (i) first.
    rtol
        The tolerance each relative residual was held to.
    """

    checks: tuple[Theorem2Check, ...]
    rtol: float

    @property
    def ok(self) -> bool:
        """Whether every check passed."""
        return all(c.ok for c in self.checks)

    @property
    def worst_relative(self) -> float:
        """The largest relative residual."""
        return max(c.relative for c in self.checks)

    def __getitem__(self, name: str) -> Theorem2Check:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(f"no check named {name!r}; the checks are {[c.name for c in self.checks]}")

    def as_dict(self) -> dict[str, dict[str, float | bool | str]]:
        """Plain data for reports, by check name."""
        return {
            c.name: {
                "statement": c.statement,
                "absolute": c.absolute,
                "reference_norm": c.reference_norm,
                "relative": c.relative,
                "ok": c.ok,
                "upper_bound": c.bound,
                "tolerance": c.tolerance,
                "part": c.part,
            }
            for c in self.checks
        }


def _measure(name: str, statement: str, diff: SS, rtol: float, reference: float,
             share: float = 1.0, part: str = "i") -> Theorem2Check:
    """The check ``||diff||_inf <= rtol * reference``, exact for small realizations, else a certified bound.

    ``share``: the fraction of the tolerance a bound may use (the two halves of a triangle inequality).
    """
    from .analysis import hinf_norm  # local: analysis imports nothing from here
    from .analysis.norms import hinf_upper_bound

    bound = False
    if diff.A.shape[0] <= EXACT_MAX_STATES or reference == 0:
        absolute, _ = hinf_norm(diff)
    else:
        level, _ = hinf_upper_bound(diff, share * rtol * reference)
        if level is None:
            absolute, _ = hinf_norm(diff)  # the check fails: report the exact residual
        else:
            absolute, bound = level, True
    if reference > 0:
        relative = absolute / reference
    else:
        relative = 0.0 if absolute == 0 else float("inf")
    # A certified bound at the target itself gives relative == rtol up to the rounding of the division.
    return Theorem2Check(name, statement, float(absolute), float(reference), float(relative),
                         relative <= rtol * (1 + 1e-12), bound, float(rtol), part)


@with_blas_policy(problem_order)
def check_theorem2(
    problem: AdmittanceProblem,
    nominal: NominalDesign,
    Fd: ArrayLike,
    Fw2: ArrayLike,
    robust: RobustDesign,
    *,
    rtol: float = THEOREM2_RTOL,
    controllers: tuple[SS, SS] | None = None,
    hinf_z1w2: float | None = None,
) -> Theorem2Report:
    """Measure Theorem 2 (i) and (ii) on the closed loops actually built.

    Parameters
    ----------
    problem
        The design problem.
    nominal
        The nominal design (13): gains ``F, L``.
    Fd, Fw2
        The feed-forward gains of (11), (14) (any values: the theorem holds for all).
    robust
        The robustification (Theorem 1): ``Q`` and the central controller.
    rtol
        Largest accepted relative residual (default :data:`THEOREM2_RTOL`).
    controllers
        The controller (11) with and without ``Q`` for these gains, if already
        assembled (:func:`~admittance.controller.assemble_controller`); built here otherwise.
    hinf_z1w2
        ``||T_z1w2||_inf`` of (15) with these gains, if already computed exactly
        (the feed-forward design's ``hinf_z1w2``); computed here otherwise.

    Returns
    -------
    Theorem2Report
        Seven checks: (i) ``T_z1w2`` and ``T_z2w2`` with ``Q`` against the loop
        without ``Q`` (bounded through (15) by the triangle inequality), with and
        without ``Q`` against (15); (ii) ``T_z1w1`` with ``Q`` against the
        central loop (19).

    Raises
    ------
    VerificationError
        If a relative residual exceeds ``rtol``; the message lists the
        residuals and the exception's ``report`` attribute holds the report.
    UnstableSystemError
        If a closed loop is not stable (``Ad`` not Hurwitz: Assumption 2).

    Examples
    --------
    >>> from admittance.examples import paper
    >>> from admittance.nominal import h2_design
    >>> from admittance.robust import robust_design
    >>> p = paper(); nom = h2_design(p)
    >>> rep = check_theorem2(p, nom, [[989.9736, 43.0125]], [[3.9982]], robust_design(p, nom, 11.0))
    >>> rep.ok, bool(rep.worst_relative < 1e-10)
    (True, True)
    """
    from .analysis import hinf_norm  # local: analysis imports nothing from here
    from .analysis.norms import rounding_floor

    P = problem.plant
    q1, q3 = P.q1, P.q3
    # w2 -> (z1, z2) on the whole loop (the desired model included); w1 -> z1 on the
    # feedback states only (w1_loop drops the desired-model states, unreachable from w1).
    if controllers is None:
        K_q = assemble_controller(problem, nominal.F, nominal.L, Fd, Fw2, Q=robust.Q)
        K_0 = assemble_controller(problem, nominal.F, nominal.L, Fd, Fw2)
    else:
        K_q, K_0 = controllers
    G_q, G_0 = closed_loop(problem, K_q), closed_loop(problem, K_0)
    z1, z2 = slice(0, q3), slice(q3, q3 + P.q2)
    w2 = slice(q1, q1 + P.q2)
    T15_z1w2, T15_z2w2 = nominal_maps(problem, nominal.F, Fd, Fw2)
    aligned = robust.feedback is not None  # a Q that is not Theorem 1's: (ii) against the feedback it realizes
    central = central_closed_loop(problem, robust.feedback if robust.feedback is not None else robust.central)
    # Each residual is relative to the norm of the map the statement is about, computed on its smallest
    # realization ((15) on [x; x_d], (19) on the central loop).
    ref1 = float(hinf_norm(T15_z1w2)[0]) if hinf_z1w2 is None else float(hinf_z1w2)
    ref2, ref3 = (float(hinf_norm(G)[0]) for G in (T15_z2w2, central))
    # (15) lives on [x; x_d]; in the loop it is the subspace x_hat = x, x_d(controller) = x_d, x_q = 0 of
    # the states [x; x_d; x_hat; x_d; x_q] (closed_loop, assemble_controller): the embedding V.
    n, nd = P.n, problem.nd
    S = loop_states(problem, K_q)
    V = np.zeros((S.total, n + nd))
    V[S.plant, :n] = V[S.observer, :n] = np.eye(n)
    V[S.desired, n:] = V[S.model_copy, n:] = np.eye(nd)
    V0 = V[: loop_states(problem, K_0).total]
    from .freedrive import axis_modes, finite_loop, free_directions, steady_state

    if free_directions(problem.desired.Ad):
        # Free drive (Remark 1): both loops with the desired model's drift removed by its structure
        # (admittance.freedrive.finite_loop), on [x - X eta; xi; x_hat - X eta; x_q]; (15) is on [x - X eta; xi].
        modes = axis_modes(problem.desired)
        steady = steady_state(problem, modes)
        ns = nd - modes.r
        G_q = finite_loop(problem, G_q, robust.Q.A.shape[0], modes, steady).system
        G_0 = finite_loop(problem, G_0, 0, modes, steady).system
        V = np.zeros((G_q.A.shape[0], n + ns))
        V[:n, :n] = V[n + ns:2 * n + ns, :n] = np.eye(n)
        V[n:n + ns, n:] = np.eye(ns)
        V0 = V[: G_0.A.shape[0]]
    pairs = {}
    floors: dict[tuple[int, float], float] = {}  # (15) and (19) enter two checks each: their floor once

    def floor(G: SS, ref: float) -> float:
        key = (id(G), ref)
        if key not in floors:
            floors[key] = rounding_floor(G, norm=ref)
        return floors[key]

    def tolerance(ref: float, *maps: SS) -> float:
        # Two realizations of one map agree only to their rounding level (ill-conditioned loops: weights
        # over many decades, gains of 1e5); large loops use (15) or (19) as a proxy for the cost.
        small = [G for G in maps if G.A.shape[0] <= EXACT_MAX_STATES] or [maps[-1]]
        if ref <= 0:
            return rtol
        return max(rtol, min(ROUNDING_CAP, max(floor(G, ref) for G in small)))

    for out, T15, ref in ((z1, T15_z1w2, ref1), (z2, T15_z2w2, ref2)):
        label = "T_z1w2" if out is z1 else "T_z2w2"
        Sq, S0 = subsystem(G_q, out, w2), subsystem(G_0, out, w2)
        tol_q, tol_0 = tolerance(ref, Sq, T15), tolerance(ref, S0, T15)
        with_q = _measure(f"(i) {label} = (15)",
                          f"{label} under (11) with Q against the map (15) of (F, F_d, F_w2)",
                          embedded_difference(Sq, T15, V), tol_q, ref, 0.5)
        without_q = _measure(f"(i) {label} without Q = (15)",
                             f"{label} under (11) with Q = 0 against the map (15)",
                             embedded_difference(S0, T15, V0), tol_0, ref, 0.5)
        # With against without Q, by the triangle inequality through (15): an upper bound.
        absolute = with_q.absolute + without_q.absolute
        relative = absolute / ref if ref > 0 else (0.0 if absolute == 0 else float("inf"))
        tol = max(tol_q, tol_0)
        pairs[label] = (Theorem2Check(f"(i) {label}, with vs without Q",
                                      f"{label} under (11) with Q against (11) with Q = 0 (bounded through (15))",
                                      absolute, ref, relative, relative <= tol * (1 + 1e-12), True, tol, "i"),
                        with_q, without_q)
    W1 = w1_loop(problem, K_q)
    checks = (
        pairs["T_z1w2"][0], pairs["T_z2w2"][0], pairs["T_z1w2"][1], pairs["T_z2w2"][1],
        pairs["T_z1w2"][2], pairs["T_z2w2"][2],
        _measure("(ii) T_z1w1 = central", "T_z1w1 under (11) with Q against (19), the central controller alone",
                 _central_difference(W1, central, n), tolerance(ref3, W1, central), ref3, part="ii") if not aligned else
        _measure("(ii) T_z1w1 = aligned feedback", "T_z1w1 under (11) with the aligned Q against the plant under the "
                 "feedback y -> u that controller realizes (T_z1w1 depends on (F, L, Q) only)",
                 _central_difference(W1, central, n), tolerance(ref3, W1, central), ref3, part="ii"),
    )
    report = Theorem2Report(checks=checks, rtol=float(rtol))
    if not report.ok:
        lines = "; ".join(
            f"{c.name}: relative residual {c.relative:.3e} > {c.tolerance:.1e} (absolute {c.absolute:.3e}, "
            f"||map|| = {c.reference_norm:.6g})"
            for c in checks
            if not c.ok
        )
        raise VerificationError(
            f"Theorem 2 does not hold on the closed loop to relative tolerance {rtol:g} (or the rounding level "
            f"of the realizations, where larger): {lines}",
            report=report,
        )
    return report
