"""Nominal observer-based H2 controller ``(F, L)``: equation (13).

Under Assumptions 1 and 3 and ``R1, R3 > 0`` the H2-optimal output-feedback
controller for ``w1 -> z1`` (12) is ``u = F x_hat`` with the observer gain
``L`` (Zhou, Doyle & Glover 1996, Section 14.5):

.. math::

    F = -R_1^{-1} (\\Pi_1 B_3 + C_1' D_{13})', \\qquad
    L = -(\\Pi_2 C_3' + B_1 D_{31}') R_3^{-1},

with ``Π1, Π2 >= 0`` the stabilizing solutions of the two Riccati equations (13).
The printed formulas check out; the design is verified on the closed loop
(stable, H2 norm equal to the Riccati formula) before it is returned.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._lti import restrict_states, subsystem, unstable_pole
from .closedloop import closed_loop, loop_states
from .controller import assemble_controller
from .exceptions import VerificationError
from .problem import AdmittanceProblem
from .riccati import RiccatiSolution, solve_care

__all__ = ["NominalDesign", "h2_design"]

Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class NominalDesign:
    """The nominal H2 design of (13).

    Attributes
    ----------
    F : (m, n) array
        State-feedback gain.
    L : (n, p) array
        Observer gain.
    control, filter
        The verified Riccati solutions (``Π1 = control.X``, ``Π2 = filter.X``).
    h2_z1w1
        ``||T_z1w1||_2`` of the closed loop (Gramian of the closed loop you build).
    closed_loop_poles
        Poles of the nominal closed loop (``A + B3 F`` and ``A + L C3``).
    """

    F: Matrix
    L: Matrix
    control: RiccatiSolution
    filter: RiccatiSolution
    h2_z1w1: float
    closed_loop_poles: NDArray[np.inexact[Any]]

    @property
    def Pi1(self) -> Matrix:
        """Stabilizing solution of the control Riccati equation (13)."""
        return self.control.X

    @property
    def Pi2(self) -> Matrix:
        """Stabilizing solution of the filter Riccati equation (13)."""
        return self.filter.X


def h2_design(problem: AdmittanceProblem) -> NominalDesign:
    """Nominal H2 gains ``(F, L)`` of equation (13), verified on the closed loop.

    Parameters
    ----------
    problem
        The design problem; its assumptions should have been checked
        (:func:`admittance.assumptions.check_assumptions`), otherwise a Riccati
        failure reports the symptom.

    Returns
    -------
    NominalDesign

    Raises
    ------
    RiccatiError
        If either equation (13) has no acceptable stabilizing solution.
    VerificationError
        If the closed loop is not stable or its H2 norm disagrees with the
        Riccati formula ``||T||_2^2 = tr(B1' Π1 B1) + tr(R1 F Π2 F')``.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> d = h2_design(paper())
    >>> d.F.round(4).tolist(), d.L.T.round(4).tolist()
    ([[-990.05, -43.0514]], [[-7.6537, -29.2894]])
    """
    from .analysis import h2_norm  # local: analysis imports nothing from here

    P = problem.plant
    R1, R3 = P.R1, P.R3
    ctrl = solve_care(P.A, P.B3, P.C1.T @ P.C1, R1, P.C1.T @ P.D13, equation="(13) control (Π1)")
    filt = solve_care(P.A.T, P.C3.T, P.B1 @ P.B1.T, R3, P.B1 @ P.D31.T, equation="(13) filter (Π2)")
    F = -ctrl.K
    L = -filt.K.T

    # Verify on the closed loop actually built: plant (6) with w2 = 0 under u = F x_hat.
    K = assemble_controller(problem, F, L, np.zeros((P.m, problem.nd)), np.zeros((P.m, P.q2)))
    G = closed_loop(problem, K)
    T = subsystem(G, slice(0, P.q3), slice(0, P.q1))
    # The desired-model states are driven only by w2: drop them (uncontrollable from w1).
    T = restrict_states(T, loop_states(problem, K).feedback)
    poles = np.linalg.eigvals(T.A)
    pole = unstable_pole(T.A, poles)
    if pole is not None:
        raise VerificationError(f"the nominal H2 closed loop is not stable (pole {pole:.6g})")
    h2 = h2_norm(T)
    h2_riccati = float(np.sqrt(np.trace(P.B1.T @ ctrl.X @ P.B1) + np.trace(R1 @ F @ filt.X @ F.T)))
    if abs(h2 - h2_riccati) > 1e-6 * max(h2, 1.0):
        raise VerificationError(
            f"the nominal closed-loop H2 norm {h2:.10g} disagrees with the Riccati formula "
            f"{h2_riccati:.10g}; the problem is too badly conditioned for a reliable design"
        )
    return NominalDesign(F=F, L=L, control=ctrl, filter=filt, h2_z1w1=h2, closed_loop_poles=poles)
