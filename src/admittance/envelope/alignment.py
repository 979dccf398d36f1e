"""Static stiffness alignment of the robustification ``Q``: a feedback that a cell of plants can share (issue #23).

Theorem 2 leaves ``Q`` out of nominal performance: ``T_z1w2`` and ``T_z2w2`` of the nominal plant depend on
``(F, F_d, F_w2)`` only. On any other plant the observer residual ``f`` responds to ``w2`` and ``Q`` does shape
``T_z2w2``, which is what a design for a cell of plants (:func:`~admittance.envelope.design.design_for_envelope`
with a grid cell or a pose box) needs.

Near DC ``T_z2w2(jw) = jw G1 + O(w^2)`` and passivity needs the rendered static compliance ``G1`` symmetric for
every plant of the cell (:func:`~admittance.feedforward.blocks.dc_blocks`). On a joint-space port (``w2`` enters
where ``u`` does, ``B2 = B3``; the port's velocity is the measured angles') ``G1 = S_i^{-1} X``, with ``S_i`` the
loop's static stiffness on plant ``i`` (the plant's own plus the feedback's static gain) and ``X`` the static
force path the feed-forward sets. A plant's stiffness differs from the nominal one by a symmetric ``dK``
(reciprocity), so if the nominal loop's static stiffness is a multiple of the desired one, ``S = c K_d``, the
feed-forward that renders the desired compliance is ``X = c I`` and ``G1 = c (c K_d + dK)^{-1}`` is symmetric on
every plant, whatever the cell. The observer-based feedback of (13) and Theorem 1's ``Q`` do not give that
(7-joint arm: a skew part of 3.37 in a static gain of entries 121), and the feed-forward alone then pays for the
symmetry with performance (the price of the cell).

:func:`align_static_stiffness` adds to ``Q`` a gain ``D a / (s + a)`` on the residual whose static value makes the
loop's static stiffness exactly ``c K_d`` (``D`` solves the controller's static linear-fractional map,
:func:`static_lft`), rolled off above the loop's slowest pole ``a`` so that the controller stays strictly proper
(a constant ``D`` would pass encoder noise straight to the torque: a gain of ~1,000 on the 7-joint arm), with
``c`` chosen to keep ``||T_z1w1||_inf`` smallest. That ``Q`` is not Theorem 1's: ``||T_z1w1||_inf`` is measured on
the loop built and is in general above Theorem 1's ``gamma`` (the robustness the alignment costs, printed with
the price); Theorem 2 (i) still holds and is verified, and (ii) is verified against the feedback the aligned
controller realizes (``T_z1w1`` depends on ``(F, L, Q)`` only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .._lti import SS, Matrix
from ..exceptions import InvalidInputError, NumericalError, UnstableSystemError
from ..problem import AdmittanceProblem
from ..synthesis import Design
from ..tolerances import ALIGNMENT_RTOL

__all__ = ["StiffnessAlignment", "align_static_stiffness", "check_alignable", "joint_port", "static_lft",
           "static_stiffness"]


@dataclass(frozen=True)
class StiffnessAlignment:
    """The aligned design and what it cost (:func:`align_static_stiffness`).

    Attributes
    ----------
    design
        The design with the aligned ``Q`` (feed-forward unchanged), Theorem 2 re-verified.
    scale
        ``c``: the nominal loop's static stiffness is ``c K_d``.
    correction
        The static gain ``D`` added to ``Q`` on the residual ``f`` (as ``D a / (s + a)``).
    rolloff
        ``a`` [rad/s].
    hinf_z1w1
        ``||T_z1w1||_inf`` of the loop with the aligned ``Q`` (exact).
    hinf_z1w1_theorem1
        The same with Theorem 1's ``Q``.
    gamma
        Theorem 1's bound (the aligned design need not meet it).
    residual
        Relative error of the static stiffness of the loop built against ``c K_d``.
    """

    design: Design
    scale: float
    correction: Matrix
    rolloff: float
    hinf_z1w1: float
    hinf_z1w1_theorem1: float
    gamma: float
    residual: float

    @property
    def robust(self) -> bool:
        """Whether the aligned loop still meets Theorem 1's ``gamma``."""
        return self.hinf_z1w1 < self.gamma

    def as_dict(self) -> dict[str, float | bool]:
        """The JSON record."""
        return {"scale": self.scale, "rolloff": self.rolloff, "hinf_z1w1": self.hinf_z1w1, "hinf_z1w1_theorem1": self.hinf_z1w1_theorem1,
                "gamma": self.gamma, "meets_gamma": self.robust, "stiffness_residual": self.residual}


def joint_port(problem: AdmittanceProblem) -> bool:
    """Whether the problem's port is one the alignment applies to (:func:`check_alignable`).

    Parameters
    ----------
    problem
        The design problem.
    """
    try:
        check_alignable(problem)
    except InvalidInputError:
        return False
    return True


def check_alignable(problem: AdmittanceProblem) -> None:
    """Refuse a problem the alignment does not apply to: a Cartesian port, or a free axis of the desired admittance.

    Parameters
    ----------
    problem
        The design problem.

    Raises
    ------
    InvalidInputError
        Saying what is missing and what to do.
    """
    P = problem.plant
    if not (P.m == P.p == P.q2):
        raise InvalidInputError(
            f"stiffness alignment needs a joint-space port (as many inputs, measured angles and port forces); "
            f"this model has {P.m} inputs, {P.p} measurements and {P.q2} port forces (a Cartesian port: design "
            "without align_stiffness)")
    if not np.allclose(P.B2, P.B3, rtol=1e-12, atol=1e-12 * float(np.abs(P.B3).max(initial=1.0))):
        raise InvalidInputError("stiffness alignment needs the port force to enter where u does (B2 = B3: joint "
                                "torques); design without align_stiffness")
    Ad = problem.desired.Ad
    if np.linalg.matrix_rank(Ad) < Ad.shape[0]:
        raise InvalidInputError("stiffness alignment needs a desired stiffness on every axis (the desired "
                                "admittance's Ad is singular: a free axis); design without align_stiffness")


def static_lft(problem: AdmittanceProblem, design: Design) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    """The controller's static gain ``y -> u`` as a linear-fractional map of a static gain added to ``Q``.

    With ``u_f = (Q + D) f``, ``f = C3 x_hat - y`` and ``w2 = 0``, the static gain of (11) from ``y`` to ``u`` is
    ``J11 + J12 D (I - J22 D)^{-1} J21``.

    Parameters
    ----------
    problem
        The design problem.
    design
        Its design (``F``, ``L``, ``Q``).

    Returns
    -------
    tuple of arrays
        ``(J11, J12, J21, J22)``.
    """
    P = problem.plant
    F, L = design.nominal.F, design.nominal.L
    Aq, Bq, Cq, Dq = (np.atleast_2d(np.asarray(X, dtype=float)) for X in design.robust.Q)
    n, m, p, nq = P.n, P.m, P.p, Aq.shape[0]
    # States [x_hat; x_q]; inputs y and v (added to u); outputs u and f.
    Cu = np.hstack([F + Dq @ P.C3, Cq])
    Bu = np.vstack([P.B3, np.zeros((nq, m))])
    A = np.block([[P.A + L @ P.C3, np.zeros((n, nq))], [Bq @ P.C3, Aq]]) + Bu @ Cu
    By = np.vstack([-L, -Bq]) + Bu @ (-Dq)
    Cf = np.hstack([P.C3, np.zeros((p, nq))])
    Xy, Xv = np.linalg.solve(A, By), np.linalg.solve(A, Bu)
    return -Dq - Cu @ Xy, np.eye(m) - Cu @ Xv, -np.eye(p) - Cf @ Xy, -Cf @ Xv


def static_stiffness(problem: AdmittanceProblem, controller: SS) -> Matrix:
    """The nominal loop's static stiffness: the inverse of its static compliance from a torque at ``u`` to ``y``.

    The loop is the plant under the controller's feedback (``w1 = w2 = 0``); for a mechanical plant
    ``K q = u + d`` under a static gain ``u = K_y y`` it is ``K - K_y``, and it exists when the plant has no
    stiffness on some axis (a free base joint), where ``C3 (-A)^{-1} B3`` does not.

    Parameters
    ----------
    problem
        The design problem.
    controller
        A controller ``[y; w2] -> u`` (:func:`~admittance.controller.assemble_controller`).
    """
    from ..feedforward.vertices import loop_matrix

    P = problem.plant
    A = loop_matrix(problem, controller)
    nk = A.shape[0] - P.n
    B = np.vstack([P.B3, np.zeros((nk, P.m))])
    C = np.hstack([P.C3, np.zeros((P.p, nk))])
    return np.linalg.inv(-C @ np.linalg.solve(A, B))


def _desired_stiffness(problem: AdmittanceProblem) -> Matrix:
    D = problem.desired
    G1 = -D.Cd @ np.linalg.solve(D.Ad, np.linalg.solve(D.Ad, D.Bd))  # the desired static compliance
    return np.linalg.inv(G1)


def align_static_stiffness(problem: AdmittanceProblem, design: Design, *, scale: float | None = None,
                           rolloff: float | None = None) -> StiffnessAlignment:
    """Align the nominal loop's static stiffness with the desired one through ``Q`` (module docstring).

    Parameters
    ----------
    problem
        The design problem (a joint-space port; a desired stiffness on every axis).
    design
        Its design (:func:`admittance.synthesis.design`).
    scale
        ``c`` in ``S = c K_d``; default: the ``c`` that keeps ``||T_z1w1||_inf`` smallest (a log search).
    rolloff
        The correction's roll-off ``a`` [rad/s] (it enters ``Q`` as ``D a / (s + a)``); default: the slowest
        pole of the ``w1`` loop under Theorem 1's ``Q``.

    Returns
    -------
    StiffnessAlignment

    Raises
    ------
    InvalidInputError
        If the port is not a joint-space one, the desired admittance has a free axis, or ``scale`` or
        ``rolloff`` is not positive.
    UnstableSystemError
        If the aligned loop is unstable at ``scale`` (or at every scale searched).
    NumericalError
        If the controller's static map is singular, or the loop built does not have the aligned stiffness.

    Examples
    --------
    >>> from admittance.builders import joints_problem
    >>> from admittance.synthesis import design
    >>> p = joints_problem([[1.0, 0.2], [0.2, 0.5]], [[2.0, 0.0], [0.0, 1.0]], [[10.0, 2.0], [2.0, 5.0]],
    ...                    [[0.5, 0.0], [0.0, 0.3]], [[3.0, 0.0], [0.0, 2.0]], [[4.0, 0.0], [0.0, 2.0]])
    >>> al = align_static_stiffness(p, design(p))
    >>> bool(al.residual < 1e-8)
    True
    """
    from ..analysis import hinf_norm
    from ..controller import assemble_controller
    from ..robust import w1_loop

    check_alignable(problem)
    for name, value in (("scale", scale), ("rolloff", rolloff)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float, np.floating))
                                  or not math.isfinite(value) or value <= 0):
            raise InvalidInputError(f"{name} must be a positive number; found {value!r}")
    F, L, FF, rob = design.nominal.F, design.nominal.L, design.feedforward, design.robust
    try:
        J11, J12, J21, J22 = static_lft(problem, design)
        K0p = static_stiffness(problem, design.controller) + J11  # the plant's own static stiffness (A may be singular)
        Kd = _desired_stiffness(problem)
        J12i, J21i = np.linalg.inv(J12), np.linalg.inv(J21)
    except np.linalg.LinAlgError as exc:
        raise NumericalError(f"the controller's static map cannot be inverted ({exc}): the controller or the loop "
                             "has a pole at 0; design without align_stiffness") from exc
    Aq, Bq, Cq, Dq = (np.atleast_2d(np.asarray(X, dtype=float)) for X in rob.Q)
    I = np.eye(problem.plant.m)

    def correction(c: float) -> Matrix:
        X = J12i @ (K0p - c * Kd - J11) @ J21i  # D (I - J22 D)^{-1}
        return np.linalg.solve(I + X @ J22, X)

    nq, ny = Aq.shape[0], problem.plant.p
    if rolloff is None:  # the w1 loop's slowest pole under Theorem 1's Q: below it the loop is static
        rolloff = float(np.abs(np.linalg.eigvals(w1_loop(problem, design.controller).A)).min())

    def with_correction(Dc: Matrix) -> SS:
        # Q + Dc a/(s + a) on the residual: the static gain Dc, rolled off above a (the controller stays
        # strictly proper: no encoder noise straight to the torque).
        a = float(rolloff)
        return SS(np.block([[Aq, np.zeros((nq, ny))], [np.zeros((ny, nq)), -a * np.eye(ny)]]),
                  np.vstack([Bq, a * np.eye(ny)]), np.hstack([Cq, Dc]), Dq)

    def loop(c: float) -> tuple[float, float, SS, Matrix]:
        Dc = correction(c)
        Q = with_correction(Dc)
        K = assemble_controller(problem, F, L, FF.Fd, FF.Fw2, Q)
        W = w1_loop(problem, K)
        if W.A.size and np.linalg.eigvals(W.A).real.max() >= 0:
            return math.inf, 0.0, Q, Dc
        h, w = hinf_norm(W)
        return float(h), float(w), Q, Dc

    if scale is None:
        S0 = K0p - J11
        c0 = float(np.sum(Kd * S0) / np.sum(Kd * Kd))
        c0 = c0 if c0 > 0 else float(np.linalg.norm(S0) / np.linalg.norm(Kd))
        grid = c0 * np.geomspace(0.1, 1e4, 31)
        vals = [loop(float(c))[0] for c in grid]
        k = int(np.argmin(vals))
        if not math.isfinite(vals[k]):
            raise UnstableSystemError("no scale of the desired stiffness between 0.1 and 1e4 times the loop's "
                                      "gives a stable aligned loop; design without align_stiffness")
        lo, hi = math.log(grid[max(k - 1, 0)]), math.log(grid[min(k + 1, len(grid) - 1)])
        g = (math.sqrt(5.0) - 1.0) / 2.0
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        fa, fb = loop(math.exp(a))[0], loop(math.exp(b))[0]
        for _ in range(20):  # golden section on log c, to 1e-4 of the bracket
            if fa <= fb:
                hi, b, fb = b, a, fa
                a = hi - g * (hi - lo)
                fa = loop(math.exp(a))[0]
            else:
                lo, a, fa = a, b, fb
                b = lo + g * (hi - lo)
                fb = loop(math.exp(b))[0]
        candidates = [(vals[k], float(grid[k])), (fa, math.exp(a)), (fb, math.exp(b))]
        scale = min(candidates)[1]
    h, wpk, Q, Dc = loop(float(scale))
    if not math.isfinite(h):
        raise UnstableSystemError(f"the loop aligned to {scale:g} K_d is unstable; choose another scale or design "
                                  "without align_stiffness")
    K = assemble_controller(problem, F, L, FF.Fd, FF.Fw2, Q)
    S = static_stiffness(problem, K)
    target = float(scale) * Kd
    residual = float(np.linalg.norm(S - target) / np.linalg.norm(target))
    if not residual <= ALIGNMENT_RTOL:
        raise NumericalError(f"the aligned loop's static stiffness is off c K_d by {residual:.2e} (relative) > "
                             f"{ALIGNMENT_RTOL:g}: the controller's static map is ill-conditioned here")
    aligned = _aligned_design(problem, design, Q, K, h, wpk, float(scale))
    return StiffnessAlignment(design=aligned, scale=float(scale), correction=Dc, rolloff=float(rolloff), hinf_z1w1=h,
                              hinf_z1w1_theorem1=float(rob.hinf_z1w1), gamma=float(rob.gamma), residual=residual)


def _aligned_design(problem: AdmittanceProblem, design: Design, Q: SS, K: SS, h: float, wpk: float,
                    scale: float) -> Design:
    """``design`` with ``Q`` (controller ``K``) and the feedback it realizes recorded (Theorem 2 (ii) against it)."""
    from ..robust import w1_loop
    from ..verification import check_theorem2

    FF, rob = design.feedforward, design.robust
    K0 = design.nominal_controller  # without Q: unchanged, the feed-forward is
    P, nd = problem.plant, problem.nd
    keep = np.r_[0:P.n, P.n + nd:K.A.shape[0]]  # [x_hat; x_q]: x_d is not reachable from y
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(X, dtype=float)) for X in K)
    feedback = SS(Ak[np.ix_(keep, keep)], Bk[keep, :P.p], Ck[:, keep], Dk[:, :P.p])
    poles = np.linalg.eigvals(w1_loop(problem, K).A)  # stable: its norm h is finite
    note = (f"Q aligned (not Theorem 1's): the loop's static stiffness is {scale:.6g} K_d; ||T_z1w1||_inf "
            f"{h:.6g} against Theorem 1's {rob.hinf_z1w1:.6g} and gamma {rob.gamma:.6g}")
    robust = replace(rob, Q=Q, feedback=feedback, note=note, hinf_z1w1=h, peak_frequency=wpk, closed_loop_poles=poles)
    report = check_theorem2(problem, design.nominal, FF.Fd, FF.Fw2, robust, controllers=(K, K0),
                            hinf_z1w2=float(FF.hinf_z1w2))
    return replace(design, robust=robust, controller=K, nominal_controller=K0, theorem2=report)
