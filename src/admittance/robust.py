"""Robustification controller ``Q`` (18) and the optimal gamma: Theorem 1.

With ``w2 = 0`` the plant (6), (9) is the standard H-infinity problem
``w1 -> z1`` with ``D11 = 0``, ``D12 = D13``, ``D21 = D31``, ``D22 = 0``; the
augmented system (16) seen by ``Q`` has the same achievable ``T_z1w1``, since
every stabilizing controller is the observer-based one with some stable ``Q``
(Youla). This module implements, in the notation of the paper:

* the H-infinity Riccati equations (17) with cross terms,

  .. math::

      P_1 A + A'P_1 + \\gamma^{-2} P_1 B_1 B_1' P_1 + C_1'C_1
          - (P_1 B_3 + C_1'D_{13}) R_1^{-1} (P_1 B_3 + C_1'D_{13})' = 0,

      P_2 A' + A P_2 + \\gamma^{-2} P_2 C_1' C_1 P_2 + B_1 B_1'
          - (P_2 C_3' + B_1 D_{31}') R_3^{-1} (P_2 C_3' + B_1 D_{31}')' = 0,

  solved as the cross-term CAREs of :func:`~admittance.riccati.solve_care` with
  ``B = [B1 B3]``, the indefinite ``R = diag(-γ² I, R1)`` and
  ``S = [0, C1'D13]`` (and the dual with ``[C1' C3']``, ``diag(-γ² I, R3)``,
  ``[0, B1 D31']``): Zhou, Doyle & Glover (1996), ch. 16-17, with ``D11 = 0``;
* the existence test of Theorem 1: stabilizing ``P1 >= 0``, ``P2 >= 0`` and
  ``ρ(P1 P2) < γ²``;
* the central controller ``K_h = (A_h, B_h, F_h)`` (Glover & Doyle 1988;
  ZDG ch. 16-17) with

  .. math::

      F_h = -R_1^{-1}(P_1 B_3 + C_1'D_{13})', \\quad
      L_h = -(P_2 C_3' + B_1 D_{31}') R_3^{-1}, \\quad
      B_h = -(I - \\gamma^{-2} P_2 P_1)^{-1} L_h,

      A_h = A + \\gamma^{-2} B_1 B_1' P_1 + B_3 F_h - B_h (C_3 + \\gamma^{-2} D_{31} B_1' P_1),

  ``x_h' = A_h x_h + B_h y``, ``u = F_h x_h``;
* ``Q`` of (18), driven by the residual ``f = C3 x_hat - y``,

  .. math::

      \\tilde Q = \\left[\\begin{array}{cc|c} A & B_3 F_h & L \\\\ B_h C_3 & A_h & -B_h \\\\ \\hline
                 -F & F_h & 0 \\end{array}\\right];

* the optimal gamma by bisection on the existence test, each test an ordered
  Schur form of the two Hamiltonians of (17) (fast, no residual check), and the
  design at the chosen gamma with the verified solver and the closed-loop checks.

Departures from the printed text (the extraction is damaged; each point was
checked on the closed loop actually built, see ``tests/test_robust.py``):

* Theorem 1 (ii) prints ``ρ(P1 P2) < γ``; the condition is ``ρ(P1 P2) < γ²``
  (ZDG ch. 16). On the paper's example at ``γ = 11``, ``ρ(P1 P2) = 112.5``:
  the printed test would reject a ``γ`` that the central controller achieves
  (``||T_z1w1||_∞ = 10.9988 < 11``), and ``γ_opt = 10.8788`` agrees with SB10AD.
* ``B_h`` is printed with ``(I - γ^{-2} P1 P2)^{-1}``; the factor is
  ``Z = (I - γ^{-2} P2 P1)^{-1}`` (ZDG's ``Z∞ = (I - γ^{-2} Y∞ X∞)^{-1}``).
  The two differ unless ``P1, P2`` commute; with the printed order the paper's
  example gives ``||T_z1w1||_∞ = 11.63 > γ = 11``.
* (17), ``A_h``, ``F_h``, ``L_h`` and (18) check out as printed, signs included.
  (18) follows from Youla: ``Q`` runs a copy ``x_a`` of the observer
  (``x_a' = (A + B3 F) x_a + B3 u_f + L f``), rebuilds ``y = C3 x_a - f``, runs
  ``K_h`` on it and outputs ``u_f = F_h x_h - F x_a``, so that
  ``u = F x_hat + u_f = F_h x_h``: Theorem 2 (ii) holds exactly.
* ``Q`` is stable, as Theorem 1 claims: its state matrix is the state matrix
  of the central closed loop (19), Hurwitz because ``K_h`` is stabilizing
  (``A_h`` itself need not be Hurwitz).
* The proof's intermediate ``P̄1, P̄2`` and the printed ``A_q`` of the
  augmented system are not used; the realization above is the one verified.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ._hamiltonian import _bisect, _existence_test, _HamiltonianData
from ._lti import SS, restrict_states, subsystem, unstable_pole
from ._threads import problem_order, with_blas_policy
from .assumptions import check_weights
from .closedloop import closed_loop, loop_states
from .controller import assemble_controller
from .defaults import DEFAULT_GAMMA_MARGIN
from .exceptions import InfeasibleError, InvalidInputError, VerificationError
from .nominal import NominalDesign
from .problem import AdmittanceProblem
from .riccati import RiccatiSolution, solve_care
from .tolerances import GAMMA_RTOL, HINF_RTOL
from .validation import relative_tolerance

__all__ = [
    "DEFAULT_GAMMA_MARGIN",
    "GAMMA_RTOL",
    "HinfRiccati",
    "RobustDesign",
    "central_closed_loop",
    "central_controller",
    "gamma_optimal",
    "hinf_feasible",
    "hinf_riccati",
    "robust_design",
    "robustification_controller",
    "w1_loop",
]

Matrix = NDArray[np.float64]




# --------------------------------------------------------------------------- public API


def _hamiltonian_data(problem: AdmittanceProblem) -> _HamiltonianData:
    """The data of (17), after the check that ``R1 > 0`` and ``R3 > 0`` (both are inverted)."""
    check_weights(problem)
    return _HamiltonianData.of(problem.plant)


def _check_rtol(rtol: float) -> float:
    return relative_tolerance("rtol", rtol, 1e-12, 0.1, "below 1e-12 the test itself is not that accurate")


@with_blas_policy(problem_order)
def gamma_optimal(problem: AdmittanceProblem, *, rtol: float = GAMMA_RTOL) -> float:
    """Smallest feasible gamma of Theorem 1, by bisection on the existence test.

    Each test solves the two Riccati equations (17) through an ordered Schur
    form of their Hamiltonians and evaluates ``ρ(P1 P2) < γ²``; bisection in
    ``log γ``, accelerated by secant steps on the coupling gap, reaches
    ``rtol = 1e-6`` in about 15 tests (no verified solve: :func:`robust_design`
    verifies at the gamma it designs for).

    Parameters
    ----------
    problem
        The design problem (only its plant matters).
    rtol
        Relative width of the final bracket ``[lo, hi]``, in ``[1e-12, 0.1]``; ``hi`` is returned,
        so the returned value passes the existence test and ``(1 - rtol)`` times
        it does not (up to the test's own accuracy).

    Returns
    -------
    float
        ``gamma_opt`` such that a stable ``Q`` with ``||T_z1w1||_∞ < γ`` exists
        for every ``γ > gamma_opt``; ``0.0`` if every gamma down to ``1e-150``
        is feasible.

    Raises
    ------
    InfeasibleError
        If no gamma up to 1e150 is feasible (an assumption fails).
    AssumptionError
        If ``R1 = D13'D13`` or ``R3 = D31 D31'`` is singular (for example ``D31 = 0``).

    Notes
    -----
    On the paper's example the result agrees with SLICOT's SB10AD
    (``control.hinfsyn``, 10.8788105) to 2.5e-7. On random plants SB10AD's
    gamma is sometimes off (its own closed loop then misses it, or a verified
    design of ours beats it); ``tests/test_robust.py`` measures both cases.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> round(gamma_optimal(paper()), 4)
    10.8788
    """
    return _bisect(_hamiltonian_data(problem), _check_rtol(rtol))


def hinf_feasible(problem: AdmittanceProblem, gamma: float) -> bool:
    """Whether the existence condition of Theorem 1 (corrected) holds at ``gamma``.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    gamma : float
        The bound to test.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> hinf_feasible(paper(), 11.0), hinf_feasible(paper(), 10.0)
    (True, False)
    """
    return _existence_test(_hamiltonian_data(problem), _check_gamma(gamma)).feasible


def _infeasible(gamma: float, reason: str, gamma_opt: float) -> InfeasibleError:
    return InfeasibleError(
        f"gamma = {gamma:.10g} is below the optimum ({reason}): the smallest feasible gamma is "
        f"{gamma_opt:.10g} (relative tolerance {GAMMA_RTOL:g}); choose gamma > {gamma_opt:.10g} "
        'or gamma = "optimal"'
    )


def _check_gamma(gamma: float) -> float:
    from .limits import check_gamma

    return check_gamma(gamma)


@dataclass(frozen=True)
class HinfRiccati:
    """Verified stabilizing solutions of the H-infinity Riccati equations (17).

    Attributes
    ----------
    gamma
        The bound they were solved for.
    control, filter
        The verified solutions (``P1 = control.X``, ``P2 = filter.X``), with
        their relative residuals and closed-loop poles.
    rho
        ``ρ(P1 P2)``, below ``gamma**2``.
    """

    gamma: float
    control: RiccatiSolution
    filter: RiccatiSolution
    rho: float

    @property
    def P1(self) -> Matrix:
        """Stabilizing solution of the control equation (17)."""
        return self.control.X

    @property
    def P2(self) -> Matrix:
        """Stabilizing solution of the filter equation (17)."""
        return self.filter.X


def hinf_riccati(problem: AdmittanceProblem, gamma: float) -> HinfRiccati:
    """Solve and verify (17) at ``gamma``, with the existence test of Theorem 1.

    The equations are solved by :func:`~admittance.riccati.solve_care` (residual,
    symmetry, stabilizing and ``P >= 0`` checked) with the indefinite weight
    ``R = diag(-γ² I, R1)`` (resp. ``diag(-γ² I, R3)``).

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    gamma : float
        The bound (above ``gamma_opt``).

    Raises
    ------
    InfeasibleError
        If the existence condition fails; the message states the smallest
        feasible gamma.
    RiccatiError
        If the fast test passes but the verified solve fails (``gamma`` within
        numerical noise of ``gamma_opt``).

    Examples
    --------
    >>> from admittance.examples import paper
    >>> ric = hinf_riccati(paper(), 11.0)
    >>> bool(ric.rho < 11.0**2), bool(ric.rho > 11.0)   # ρ(P1 P2) < γ², not < γ
    (True, True)
    """
    g = _check_gamma(gamma)
    H = _hamiltonian_data(problem)
    test = _existence_test(H, g)
    if not test.feasible:
        raise _infeasible(g, test.reason, _bisect(H, GAMMA_RTOL))
    return _verified_riccati(problem, H, g)


def _verified_riccati(problem: AdmittanceProblem, H: _HamiltonianData, g: float) -> HinfRiccati:
    """(17) at a gamma that passed the fast test, by the verified solver."""
    P = problem.plant
    n, q1, q3 = P.n, P.q1, P.q3
    # The disturbance channel enters as B1/γ with weight -I rather than B1 with -γ² I: the same
    # equation, but R stays of the data's scale, so a large γ (the H2 limit) is solved as
    # accurately as a small one (with -γ² I, scipy's pencil is singular to working precision
    # from γ ≈ 1e6 on the paper's example).
    ctrl = solve_care(
        P.A,
        np.hstack([P.B1 / g, P.B3]),
        P.C1.T @ P.C1,
        sla.block_diag(-np.eye(q1), P.R1),
        np.hstack([np.zeros((n, q1)), P.C1.T @ P.D13]),
        equation="(17) control (P1)",
    )
    filt = solve_care(
        P.A.T,
        np.hstack([P.C1.T / g, P.C3.T]),
        P.B1 @ P.B1.T,
        sla.block_diag(-np.eye(q3), P.R3),
        np.hstack([np.zeros((n, q3)), P.B1 @ P.D31.T]),
        equation="(17) filter (P2)",
    )
    rho = float(np.abs(np.linalg.eigvals(ctrl.X @ filt.X)).max())
    if not rho < g * g:
        reason = f"the coupling condition fails: ρ(P1 P2) = {rho:.10g} >= γ² = {g * g:.10g}"
        raise _infeasible(g, reason, _bisect(H, GAMMA_RTOL))
    return HinfRiccati(gamma=g, control=ctrl, filter=filt, rho=rho)


def central_controller(problem: AdmittanceProblem, riccati: HinfRiccati) -> SS:
    """The central H-infinity controller ``(A_h, B_h, F_h)`` for ``w1 -> z1`` (input ``y``, output ``u``).

    Formulas in the module docstring; note ``B_h = -(I - γ^{-2} P2 P1)^{-1} L_h``
    (the printed text has ``P1 P2``).

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    riccati : HinfRiccati
        The verified solutions of (17).

    Examples
    --------
    >>> from admittance.examples import paper
    >>> p = paper()
    >>> K = central_controller(p, hinf_riccati(p, 11.0))
    >>> K.A.shape, K.B.shape, K.C.shape
    ((2, 2), (2, 1), (1, 2))
    """
    P = problem.plant
    A, B1, B3, C1, D13, C3, D31 = P.A, P.B1, P.B3, P.C1, P.D13, P.C3, P.D31
    g2 = riccati.gamma**-2
    P1, P2 = riccati.P1, riccati.P2
    n = P.n
    Fh = -np.linalg.solve(P.R1, (P1 @ B3 + C1.T @ D13).T)
    Lh = -np.linalg.solve(P.R3, (P2 @ C3.T + B1 @ D31.T).T).T
    Bh = -np.linalg.solve(np.eye(n) - g2 * P2 @ P1, Lh)
    Ah = A + g2 * B1 @ B1.T @ P1 + B3 @ Fh - Bh @ (C3 + g2 * D31 @ B1.T @ P1)
    return SS(Ah, Bh, Fh, np.zeros((P.m, P.p)))


def robustification_controller(problem: AdmittanceProblem, F: Matrix, L: Matrix, central: SS) -> SS:
    """``Q`` of (18): residual ``f = C3 x_hat - y`` to ``u_f``, states ``[x_a; x_h]``.

    Parameters
    ----------
    problem
        The design problem.
    F, L
        The nominal gains (13) used by the complete controller (11).
    central
        A strictly proper controller ``y -> u`` (the central one, from
        :func:`central_controller`); any such stabilizing controller gives the
        ``Q`` that makes (11) equal to it on ``w1 -> z1``.

    Returns
    -------
    SS
        ``[[A, B3 F_h], [B_h C3, A_h]]``, ``[L; -B_h]``, ``[-F, F_h]``, ``0``.

    Examples
    --------
    >>> import numpy as np
    >>> from admittance.examples import paper
    >>> from admittance.nominal import h2_design
    >>> p = paper(); nom = h2_design(p)
    >>> Q = robustification_controller(p, nom.F, nom.L, central_controller(p, hinf_riccati(p, 11.0)))
    >>> bool(np.linalg.eigvals(Q.A).real.max() < 0)   # Q is stable
    True
    """
    P = problem.plant
    Ah, Bh, Fh, _ = central
    Aq = np.block([[P.A, P.B3 @ Fh], [Bh @ P.C3, Ah]])
    Bq = np.vstack([np.asarray(L, dtype=float), -Bh])
    Cq = np.hstack([-np.asarray(F, dtype=float), Fh])
    return SS(Aq, Bq, Cq, np.zeros((P.m, P.p)))


def central_closed_loop(problem: AdmittanceProblem, central: SS) -> SS:
    """``T_z1w1`` of plant (6), (9) with ``w2 = 0`` under a ``y -> u`` controller: (19).

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    central : SS
        A controller ``y -> u``: the central controller (strictly proper), or the feedback of a
        controller (11) whose ``Q`` has a direct term
        (:func:`admittance.envelope.alignment.align_static_stiffness`).
    """
    P = problem.plant
    Ah, Bh, Fh, Dh = (np.atleast_2d(np.asarray(X, dtype=float)) for X in central)
    A = np.block([[P.A + P.B3 @ Dh @ P.C3, P.B3 @ Fh], [Bh @ P.C3, Ah]])
    B = np.vstack([P.B1 + P.B3 @ Dh @ P.D31, Bh @ P.D31])
    C = np.hstack([P.C1 + P.D13 @ Dh @ P.C3, P.D13 @ Fh])
    return SS(A, B, C, P.D13 @ Dh @ P.D31)


def w1_loop(problem: AdmittanceProblem, controller: SS) -> SS:
    """``T_z1w1`` of :func:`~admittance.closedloop.closed_loop` without the ``x_d`` states.

    ``controller`` must be a realization of (11) from
    :func:`~admittance.controller.assemble_controller` (states ``[x_hat; x_d; x_q]``).
    The plant's and the controller's copies of the desired model (7) are
    driven by ``w2`` only: uncontrollable from ``w1``, they are dropped, so the
    stability of what remains (states ``[x; x_hat; x_q]``) is the stability of
    the feedback loop.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    controller : SS
        A realization of (11) from :func:`~admittance.controller.assemble_controller`.
    """
    P = problem.plant
    T = subsystem(closed_loop(problem, controller), slice(0, P.q3), slice(0, P.q1))
    return restrict_states(T, loop_states(problem, controller).feedback)


@dataclass(frozen=True)
class RobustDesign:
    """The robustification of Theorem 1, verified on the closed loop.

    Attributes
    ----------
    gamma
        The bound designed for.
    gamma_opt
        Smallest feasible gamma (relative tolerance :data:`GAMMA_RTOL`); always
        computed, since it costs ~25 Hamiltonian Schur forms.
    riccati
        The verified solutions of (17) at ``gamma`` (``P1``, ``P2``, residuals, ``rho``).
    central
        The central controller ``(A_h, B_h, F_h, 0)``, input ``y``, output ``u``.
    Q
        The robustification controller (18), input ``f``, output ``u_f``.
    hinf_z1w1, peak_frequency
        ``||T_z1w1||_∞`` (exact) of the closed loop with the complete
        controller (11), and the frequency (rad/s) where it peaks.
    hinf_z1w1_without_q, peak_frequency_without_q
        The same with the nominal controller (``Q = None``).
    closed_loop_poles
        Poles of the ``w1`` feedback loop with the complete controller.
    feedback
        ``None`` for Theorem 1's ``Q``. For a ``Q`` that is not Theorem 1's (aligned:
        :func:`admittance.envelope.alignment.align_static_stiffness`) the feedback ``y -> u`` the
        controller realizes, against which Theorem 2 (ii) is measured (``central`` stays Theorem 1's).
    note
        What ``Q`` is when it is not Theorem 1's (``""`` otherwise); ``hinf_z1w1`` may then exceed ``gamma``.
    """

    gamma: float
    gamma_opt: float
    riccati: HinfRiccati
    central: SS
    Q: SS
    hinf_z1w1: float
    peak_frequency: float
    hinf_z1w1_without_q: float
    peak_frequency_without_q: float
    closed_loop_poles: NDArray[np.complex128]
    feedback: SS | None = None
    note: str = ""

    @property
    def P1(self) -> Matrix:
        """Stabilizing solution of the control equation (17)."""
        return self.riccati.P1

    @property
    def P2(self) -> Matrix:
        """Stabilizing solution of the filter equation (17)."""
        return self.riccati.P2

    @property
    def residuals(self) -> dict[str, float]:
        """Relative residuals of the two equations (17), by name."""
        r = self.riccati
        return {r.control.equation: r.control.residual, r.filter.equation: r.filter.residual}

    @property
    def rho(self) -> float:
        """``ρ(P1 P2)`` (below ``gamma**2``)."""
        return self.riccati.rho

    @property
    def Ah(self) -> Matrix:
        """State matrix of the central controller."""
        return self.central.A

    @property
    def Bh(self) -> Matrix:
        """Input matrix of the central controller."""
        return self.central.B

    @property
    def Fh(self) -> Matrix:
        """Output (state-feedback) matrix of the central controller."""
        return self.central.C

    @property
    def Aq(self) -> Matrix:
        """State matrix of ``Q``."""
        return self.Q.A

    @property
    def Bq(self) -> Matrix:
        """Input matrix of ``Q``."""
        return self.Q.B

    @property
    def Cq(self) -> Matrix:
        """Output matrix of ``Q``."""
        return self.Q.C

    @property
    def Dq(self) -> Matrix:
        """Direct term of ``Q`` (zero)."""
        return self.Q.D


@with_blas_policy(problem_order)
def robust_design(
    problem: AdmittanceProblem,
    nominal: NominalDesign,
    gamma: float | str | None = None,
    *,
    gamma_margin: float = DEFAULT_GAMMA_MARGIN,
) -> RobustDesign:
    """Robustification controller ``Q`` of Theorem 1 for the nominal design, verified.

    Parameters
    ----------
    problem
        The design problem.
    nominal
        The nominal design (13) whose ``(F, L)`` the complete controller (11) uses.
    gamma
        A positive bound, ``"optimal"``, or ``None`` for ``problem.gamma``.
    gamma_margin
        With ``"optimal"``, design at ``(1 + gamma_margin) * gamma_opt``
        (default :data:`DEFAULT_GAMMA_MARGIN` = 0.01).

    Returns
    -------
    RobustDesign

    Raises
    ------
    InfeasibleError
        If ``gamma`` is below the optimum; the message states ``gamma_opt``.
    RiccatiError
        If (17) cannot be solved accurately (``gamma`` within noise of ``gamma_opt``).
    VerificationError
        If ``Q`` is not stable, the closed loop with the complete controller
        is not stable, or its exact ``||T_z1w1||_∞`` is not below ``gamma``.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> from admittance.nominal import h2_design
    >>> p = paper()
    >>> rd = robust_design(p, h2_design(p), 11.0)
    >>> round(rd.gamma_opt, 4), bool(rd.hinf_z1w1 < 11.0), round(rd.hinf_z1w1_without_q, 2)
    (10.8788, True, 16.57)
    """
    from .analysis import hinf_norm  # local: analysis imports nothing from here

    g_req = problem.gamma if gamma is None else gamma
    from .limits import check_gamma_margin

    margin = check_gamma_margin(gamma_margin)
    H = _hamiltonian_data(problem)
    g_opt = _bisect(H, GAMMA_RTOL)
    if isinstance(g_req, str):
        if g_req != "optimal":
            raise InvalidInputError(f'gamma must be a positive number or "optimal"; found {g_req!r}')
        if g_opt == 0.0:
            raise InfeasibleError(
                "gamma_opt is 0 (every gamma down to 1e-150 is feasible: T_z1w1 = 0 is achievable), so "
                '"optimal" has no positive bound to design at; pass a positive gamma instead'
            )
        g = (1.0 + margin) * g_opt
    else:
        g = _check_gamma(g_req)
        test = _existence_test(H, g)
        if not test.feasible:
            raise _infeasible(g, test.reason, g_opt)
    ric = _verified_riccati(problem, H, g)
    K_h = central_controller(problem, ric)
    Q = robustification_controller(problem, nominal.F, nominal.L, K_h)
    q_pole = unstable_pole(Q.A)
    if q_pole is not None:
        raise VerificationError(
            f"Q is not stable (pole {q_pole:.6g}): the central controller does "
            "not stabilize the plant; gamma is too close to gamma_opt for a reliable design"
        )

    P = problem.plant
    zero_ff = (np.zeros((P.m, problem.nd)), np.zeros((P.m, P.q2)))  # T_z1w1 does not depend on (Fd, Fw2)
    T = w1_loop(problem, assemble_controller(problem, nominal.F, nominal.L, *zero_ff, Q=Q))
    poles = np.linalg.eigvals(T.A)
    pole = unstable_pole(T.A, poles)
    if pole is not None:
        raise VerificationError(
            f"the closed loop with the complete controller (11) is not stable "
            f"(pole {pole:.6g})"
        )
    hinf, w_peak = hinf_norm(T, rtol=HINF_RTOL)
    # hinf_norm certifies hinf <= ||T||_inf < (1 + rtol) hinf: require the upper end below gamma.
    if not hinf * (1.0 + HINF_RTOL) < g:
        raise VerificationError(
            f"the closed loop with the complete controller has ||T_z1w1||_inf = {hinf:.15g}, not "
            f"certifiably below gamma = {g:.15g}; gamma is too close to gamma_opt = {g_opt:.10g} "
            f"for a reliable design (try gamma_margin >= 1e-4)"
        )
    T0 = w1_loop(problem, assemble_controller(problem, nominal.F, nominal.L, *zero_ff))
    hinf0, w_peak0 = hinf_norm(T0, rtol=HINF_RTOL)
    return RobustDesign(
        gamma=g,
        gamma_opt=g_opt,
        riccati=ric,
        central=K_h,
        Q=Q,
        hinf_z1w1=float(hinf),
        peak_frequency=float(w_peak),
        hinf_z1w1_without_q=float(hinf0),
        peak_frequency_without_q=float(w_peak0),
        closed_loop_poles=poles,
    )
