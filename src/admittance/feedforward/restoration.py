"""Exact evaluation of gains and passivity restoration towards the model-matching anchor.

:func:`evaluate` builds the closed loop (15) with given gains and applies the
exact norm and passivity tests (:class:`Evaluation`). When the actuators can
impose the desired dynamics exactly, :func:`model_matching_anchor` gives exactly
passive gains, and :func:`restore` moves non-passive gains the smallest fraction
of the way towards them that passes (the passive set is convex).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..closedloop import nominal_maps
from ..problem import AdmittanceProblem
from ..tolerances import (
    MODEL_MATCHING_TOL,
    OSP_LADDER,
    RESTORATION_BISECTION_RTOL,
    ROUNDING_VERDICT_FACTOR,
    VANISHING_TOL,
)
from .channels import Channel, SplitChannel, frequency_grid, gain_curve, theta_to_gains

if TYPE_CHECKING:
    from ..analysis import PassivityResult

__all__ = ["OSP_LADDER", "Evaluation", "evaluate", "Anchor", "model_matching_anchor", "model_matching_gains",
           "certification_limit", "Restored", "restore",
           "admittance_scale", "restored_note", "VANISHING", "vanishing"]

Matrix = NDArray[np.float64]


@dataclass
class Evaluation:
    """Gains ``theta`` judged on the closed loop (15): exact ``||T_z1w2||_inf`` and exact passivity of ``T_z2w2``."""

    theta: NDArray[np.float64]
    Fd: Matrix
    Fw2: Matrix
    hinf: float
    peak: float
    passivity: PassivityResult


def evaluate(problem: AdmittanceProblem, F: Matrix, theta: NDArray[np.float64]) -> Evaluation:
    """The closed loop (15) with the gains ``theta = [vec(Fd); vec(Fw2)]``, measured by the exact tests.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The state-feedback gain.
    theta : array
        ``[vec(Fd); vec(Fw2)]``.
    """
    from ..analysis import hinf_norm, passivity  # local: analysis imports nothing from here

    P = problem.plant
    Fd, Fw2 = theta_to_gains(theta, problem.nd, P.m, P.q2)
    T1, T2 = nominal_maps(problem, F, Fd, Fw2)
    h, wpk = hinf_norm(T1)
    return Evaluation(theta, Fd, Fw2, float(h), float(wpk), passivity(T2))


@dataclass(frozen=True)
class Anchor:
    """Exactly passive gains to restore passivity towards: exact model matching, ``x = x_d``."""

    phi: NDArray[np.float64]
    ev: Evaluation


def model_matching_anchor(problem: AdmittanceProblem, F: Matrix, M: Matrix) -> Anchor | None:
    """The model-matching gains, if the actuators can impose the desired dynamics exactly.

    With ``B3 (F + F_d) = A_d - A`` and ``B3 F_w2 = B_d - B_2`` the tracking error
    ``e = x - x_d`` of (15) obeys ``e' = (A + B3 F) e``, so ``T_z2w2`` is the desired
    admittance ``C_d (sI - A_d)^{-1} B_d``: passive with the structural zeros every
    admittance of the plant has (a mechanical plant with a desired model of the
    same order always admits it). Returns ``None`` when the equations have no exact
    solution or the result fails the exact passivity test.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The state-feedback gain.
    M : array
        The whitening, ``theta = M phi``.
    """
    matched = model_matching_gains(problem, F, M)
    return matched if matched is not None and matched.ev.passivity.passive else None


def model_matching_gains(problem: AdmittanceProblem, F: Matrix, M: Matrix) -> Anchor | None:
    """The exact model-matching gains of :func:`model_matching_anchor` and their exact test, passive or not.

    ``None`` when the actuators cannot impose the desired dynamics exactly. Their
    ``T_z2w2`` is the desired admittance in exact arithmetic, so an exact test that
    fails on them measures the rounding of the loop's realization, not the gains
    (:func:`certification_limit`).

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The state-feedback gain.
    M : array
        The whitening, ``theta = M phi``.
    """
    P, Dm = problem.plant, problem.desired
    if Dm.Ad.shape != P.A.shape:  # x_d in coordinates of its own (9'): no x = x_d to match
        return None
    rhs = np.hstack([Dm.Ad - P.A, Dm.Bd - P.B2])
    X = np.linalg.lstsq(P.B3, rhs, rcond=None)[0]
    if np.linalg.norm(P.B3 @ X - rhs) > MODEL_MATCHING_TOL * max(np.linalg.norm(rhs), np.linalg.norm(P.B3) * np.linalg.norm(X)):
        return None
    Fd, Fw2 = X[:, : P.n] - F, X[:, P.n:]
    theta = np.r_[Fd.ravel(order="F"), Fw2.ravel(order="F")]
    phi = np.linalg.lstsq(M, theta, rcond=None)[0]
    return Anchor(phi, evaluate(problem, F, M @ phi))


def certification_limit(problem: AdmittanceProblem, F: Matrix, M: Matrix) -> str | None:
    """Why the exact passivity test of the loop (15) is decided by rounding in these coordinates, or ``None``.

    When the exact model-matching gains exist, their admittance ``T_z2w2`` *is* the
    desired one (passive by Assumption 2) in exact arithmetic. If the exact test
    still fails on them, by less than ``ROUNDING_VERDICT_FACTOR`` times its own
    rounding level there, the loop's realization evaluates ``T_z2w2`` with a
    rounding error larger than the test's tolerance where it fails (typically at
    ``w = 0``, where ``T_z2w2`` of a mechanical plant vanishes for every gain while
    its terms do not: badly conditioned state coordinates). Every other gain is
    judged through the same realization, so whether gains pass there is decided by
    rounding (a limit of double precision in these coordinates), and a design that
    found none says so.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The state-feedback gain.
    M : array
        The whitening, ``theta = M phi``.
    """
    matched = model_matching_gains(problem, F, M)
    if matched is None or matched.ev.passivity.passive:
        return None
    pr = matched.ev.passivity
    if not -pr.margin <= ROUNDING_VERDICT_FACTOR * pr.tolerance:  # beyond the test's rounding: a real verdict
        return None
    where = "at w = 0" if pr.frequency == 0 else f"at w = {pr.frequency:.4g} rad/s"
    cond = float(np.linalg.cond(problem.plant.A))
    return (f"the feed-forward design found no gains that pass the exact passivity test, and in these state "
            f"coordinates that test is decided by rounding: the exact model-matching gains, whose T_z2w2 is the "
            f"desired (passive) admittance in exact arithmetic, fail it by {-pr.margin:.2g} {where}, where the loop's "
            f"realization evaluates T_z2w2 with a rounding error of about {pr.tolerance:.2g} (cond(A) = {cond:.2g}); "
            "pose the problem in better-conditioned (physical or balanced) state coordinates")


@dataclass(frozen=True)
class Restored:
    """Exactly passive gains ``phi`` found by :func:`restore`, a fraction ``fraction`` of the way to the anchor."""

    ev: Evaluation
    phi: NDArray[np.float64]
    fraction: float


def restore(problem: AdmittanceProblem, F: Matrix, M: Matrix, phi: NDArray[np.float64], anchor: Anchor
            ) -> Restored | None:
    """Exactly passive gains ``(1 - lam) phi + lam phi_anchor`` with (nearly) the smallest ``lam``.

    The passive set is convex and contains the anchor, so the segment enters it
    and stays; ``||T_z1w2||`` is convex along it, so the cost of restoring is at
    most ``lam (||T_z1w2(anchor)|| - ||T_z1w2(phi)||)``. ``lam`` is found by a
    decade search from ``1e-12`` then bisection to 1 % (exact passivity tests only).

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        The state-feedback gain.
    M : array
        The whitening, ``theta = M phi``.
    phi : array
        The non-passive whitened gains.
    anchor : Anchor
        The exactly passive model-matching gains.
    """
    from ..analysis import passivity

    P = problem.plant

    def passive(lam: float) -> bool:
        Fd, Fw2 = theta_to_gains(M @ ((1 - lam) * phi + lam * anchor.phi), problem.nd, P.m, P.q2)
        return bool(passivity(nominal_maps(problem, F, Fd, Fw2)[1], indices=False).passive)

    lo, hi = 0.0, None
    for k in range(-12, 1):
        lam = 10.0 ** k
        if passive(lam):
            hi = lam
            break
        lo = lam
    if hi is None:
        return None
    while lo > 0 and hi - lo > RESTORATION_BISECTION_RTOL * hi:  # lo = 0: the first trial (1e-12) passed, small enough
        mid = np.sqrt(lo * hi)
        if passive(mid):
            hi = mid
        else:
            lo = mid
    new = (1 - hi) * phi + hi * anchor.phi
    ev = evaluate(problem, F, M @ new)
    return Restored(ev, new, hi) if ev.passivity.passive else None


def admittance_scale(ch2: Channel | SplitChannel, phi: NDArray[np.float64]) -> float:
    """A size of ``T_z2w2``: the largest sampled gain.

    Parameters
    ----------
    ch2 : Channel or SplitChannel
        The ``z2`` channel.
    phi : array
        Whitened gains.
    """
    return float(max(gain_curve(ch2, phi)(frequency_grid(ch2, ch2, 24)).max(), np.finfo(float).tiny))


def restored_note(lam: float, cost: float) -> str:
    """The note recording a restoration by the fraction ``lam`` towards the anchor and its ``cost`` in the norm.

    Parameters
    ----------
    lam : float
        The fraction of the way to the anchor.
    cost : float
        The change of ``||T_z1w2||_inf``.
    """
    return (f"restored by moving a fraction {lam:.3g} of the way to the exactly passive model-matching gains "
            f"(cost {cost:+.3g} in the norm)")


VANISHING = (
    "the only passive choices make T_z2w2 vanish identically (the feed-forward cancels w2 in z2 "
    "completely, Q2 = 0 in the KYP certificate), and a numerically zero admittance cannot be certified "
    "passive by the exact test; this happens when the passivity output Cd is not colocated with the "
    "interaction input B2 - check Cd")


def vanishing(ch2: Channel, phi: NDArray[np.float64]) -> bool:
    """True if ``T_z2w2`` is zero to the solver's accuracy: its input matrix is tiny next to its parts.

    Parameters
    ----------
    ch2 : Channel
        The ``z2`` channel.
    phi : array
        Whitened gains.
    """
    b = ch2.B0 + np.tensordot(phi, ch2.Bt, 1)
    ref = float(np.linalg.norm(ch2.B0)) + sum(abs(float(f)) * float(np.linalg.norm(B)) for f, B in zip(phi, ch2.Bt))
    return float(np.linalg.norm(b)) <= VANISHING_TOL * max(ref, np.finfo(float).tiny)
