"""The complete controller (11) as one state-space system.

.. math::

    \\dot{\\hat x} = A \\hat x + B_2 w_2 + B_3 u + L (C_3 \\hat x - y),\\qquad
    \\dot x_d = A_d x_d + B_d w_2,

    u_n = F \\hat x + F_d x_d + F_{w_2} w_2,\\qquad
    u_f = \\tilde Q(f),\\ f = C_3 \\hat x - y,\\qquad u = u_n + u_f.

Inputs ``[y; w2]``, output ``u``, states ``[x_hat; x_d; x_q]``. Without ``Q``
the same function gives the nominal controller (states ``[x_hat; x_d]``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from ._lti import SS, discretize, hold_matrices
from .exceptions import InvalidInputError
from .problem import AdmittanceProblem
from .validation import as_matrix

__all__ = ["Gains", "assemble_controller", "controller_signal_names", "sampled_controller"]

Matrix = NDArray[np.float64]


def _gains(problem: AdmittanceProblem, F: ArrayLike, L: ArrayLike, Fd: ArrayLike, Fw2: ArrayLike
           ) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    """The gains of (11) as checked matrices: ``F`` (m, n), ``L`` (n, p), ``Fd`` (m, n_d), ``Fw2`` (m, q2)."""
    P = problem.plant
    n, m, p, q2 = P.n, P.m, P.p, P.q2
    return (as_matrix("F", F, (m, n)), as_matrix("L", L, (n, p)), as_matrix("Fd", Fd, (m, problem.nd)),
            as_matrix("Fw2", Fw2, (m, q2)))


def _no_q(problem: AdmittanceProblem) -> SS:
    """The zero-state realization of ``Q = 0`` (the nominal controller)."""
    P = problem.plant
    return SS(np.zeros((0, 0)), np.zeros((0, P.p)), np.zeros((P.m, 0)), np.zeros((P.m, P.p)))


def assemble_controller(
    problem: AdmittanceProblem,
    F: ArrayLike,
    L: ArrayLike,
    Fd: ArrayLike,
    Fw2: ArrayLike,
    Q: SS | None = None,
) -> SS:
    """Realization of the controller (11).

    Parameters
    ----------
    problem
        The design problem (gives ``A, B2, B3, C3, Ad, Bd``).
    F : (m, n) array
        State-feedback gain (13).
    L : (n, p) array
        Observer gain (13).
    Fd : (m, n_d) array
        Feed-forward gain on ``x_d`` (14).
    Fw2 : (m, q2) array
        Feed-forward gain on ``w2`` (14).
    Q : SS, optional
        Robustification controller ``f -> u_f`` (18), ``p`` inputs and ``m``
        outputs; a direct term ``D_q`` is allowed (Theorem 1's is zero).

    Returns
    -------
    SS
        Inputs ``[y; w2]``, output ``u``, states ``[x_hat; x_d; x_q]``.

    Examples
    --------
    >>> import numpy as np
    >>> from admittance.examples import paper
    >>> K = assemble_controller(paper(), F=[[-1.0, -1.0]], L=[[-1.0], [-1.0]],
    ...                         Fd=[[1.0, 1.0]], Fw2=[[0.5]])
    >>> K.A.shape, K.B.shape, K.C.shape
    ((4, 4), (4, 2), (1, 4))
    """
    P, Dm = problem.plant, problem.desired
    n, m, p, q2, nd = P.n, P.m, P.p, P.q2, problem.nd
    F, L, Fd, Fw2 = _gains(problem, F, L, Fd, Fw2)
    if Q is None:
        Aq, Bq, Cq, Dq = _no_q(problem)
    else:
        Aq, Bq, Cq, Dq = (np.atleast_2d(np.asarray(M, dtype=float)) for M in Q)
        nq = Aq.shape[0]
        if Bq.shape != (nq, p) or Cq.shape != (m, nq) or Dq.shape != (m, p):
            raise InvalidInputError(
                f"Q must map the residual f ({p} signals) to u_f ({m} signals); found B {Bq.shape}, "
                f"C {Cq.shape}, D {Dq.shape}"
            )
    nq = Aq.shape[0]
    Z = np.zeros
    # u = F xh + Fd xd + Fw2 w2 + Cq xq + Dq (C3 xh - y)
    Cu = np.hstack([F + Dq @ P.C3, Fd, Cq])
    Du = np.hstack([-Dq, Fw2])
    # xh' = (A + L C3) xh + B2 w2 - L y + B3 u ; xd' = Ad xd + Bd w2 ; xq' = Aq xq + Bq (C3 xh - y)
    A0 = np.block(
        [
            [P.A + L @ P.C3, Z((n, nd)), Z((n, nq))],
            [Z((nd, n)), Dm.Ad, Z((nd, nq))],
            [Bq @ P.C3, Z((nq, nd)), Aq],
        ]
    )
    B0 = np.block([[-L, P.B2], [Z((nd, p)), Dm.Bd], [-Bq, Z((nq, q2))]])
    Bu = np.vstack([P.B3, Z((nd, m)), Z((nq, m))])
    return SS(A0 + Bu @ Cu, B0 + Bu @ Du, Cu, Du)


def controller_signal_names(problem: AdmittanceProblem, nq: int) -> dict[str, list[str]]:
    """Signal names of :func:`assemble_controller`'s realization, for export.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    nq : int
        Order of the robustification ``Q`` (0 without it).
    """
    P = problem.plant
    return {
        "inputs": [f"y[{i}]" for i in range(P.p)] + [f"w2[{i}]" for i in range(P.q2)],
        "outputs": [f"u[{i}]" for i in range(P.m)],
        "states": [f"x_hat[{i}]" for i in range(P.n)]
        + [f"x_d[{i}]" for i in range(problem.nd)]
        + [f"x_q[{i}]" for i in range(nq)],
    }


def sampled_controller(
    problem: AdmittanceProblem,
    F: ArrayLike,
    L: ArrayLike,
    Fd: ArrayLike,
    Fw2: ArrayLike,
    Q: SS | None,
    Ts: float,
) -> SS:
    """Discrete-time controller (11) that keeps Theorem 2 (i) under sampling.

    A generic discretization (Tustin, ZOH) of the assembled controller gives an
    observer whose model no longer predicts the sampled plant: the residual
    ``f`` is then nonzero even without disturbance and ``Q`` alters the nominal
    response (measured on the paper's example at 1 kHz with Tustin's map: a
    factor 2.5 between the tracking errors with and without ``Q``). Here each
    part is discretized for what it models:

    * ``u`` is held over the sample (zero-order hold), exactly as the robot sees it;
    * the force ``w2``, which varies continuously, is interpolated linearly
      between samples (a first-order "triangle" hold). Its causal realization
      has a direct term: the states are ``ξ = x_hat - Γ1 w2[k]`` and
      ``ξ_d = x_d - Γ1d w2[k]``. Unlike a zero-order hold it adds no
      half-sample lag, and unlike an extrapolation it does not amplify high
      frequencies (an extrapolating hold made the sampled admittance lose
      passivity, margin -5e-5 at 1 kHz on the paper's example);
    * the observer and the desired model integrate these inputs exactly
      (matrix exponentials); the observer gain enters as
      ``Γ_L = ∫_0^T e^{As} ds L`` (error dynamics ``e^{(A + L C3) T} + O(T^2)``);
    * ``Q`` is discretized by Tustin's map (it sees only ``f``).

    With ``w1 = 0`` and a piecewise-linear ``w2`` the observer reproduces the
    sampled plant state exactly and ``f[k] = 0``: ``Q`` has no effect. For a
    smooth force the residual is of the order of the interpolation error.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    F : (m, n) array
        State-feedback gain (13).
    L : (n, p) array
        Observer gain (13).
    Fd : (m, n_d) array
        Feed-forward gain on ``x_d`` (14).
    Fw2 : (m, q2) array
        Feed-forward gain on ``w2`` (14).
    Q : SS or None
        Robustification controller (18), or ``None`` for the nominal controller.
    Ts : float
        Sampling period [s].

    Returns
    -------
    SS
        ``(A, B, C, D)`` of ``s[k+1] = A s[k] + B [y[k]; w2[k]]``,
        ``u[k] = C s[k] + D [y[k]; w2[k]]``, states ``s = [ξ; ξ_d; x_q]``.
    """

    P, Dm = problem.plant, problem.desired
    n, m, p, q2, nd = P.n, P.m, P.p, P.q2, problem.nd
    F, L, Fd, Fw2 = _gains(problem, F, L, Fd, Fw2)
    # Inputs of the observer model: [w2, u, L f]; u and f are held, w2 interpolated:
    # x[k+1] = Φ x[k] + (Γ0 - Γ1) w2[k] + Γ1 w2[k+1] + ..., so ξ[k+1] = Φ ξ[k] + (Φ Γ1 + Γ0 - Γ1) w2[k] + ...
    Phi, G0, G1 = hold_matrices(P.A, np.hstack([P.B2, P.B3, L]), Ts)
    a = G1[:, :q2]
    G3, GL = G0[:, q2 : q2 + m], G0[:, q2 + m :]
    Phid, Gd0, b = hold_matrices(Dm.Ad, Dm.Bd, Ts)
    Aq, Bq, Cq, Dq = _no_q(problem) if Q is None else discretize(Q, Ts, "tustin")
    nq = Aq.shape[0]
    Z = np.zeros
    # f = C3 ξ - y + C3 a w2
    Cf = np.hstack([P.C3, Z((p, nd + nq))])
    Df = np.hstack([-np.eye(p), P.C3 @ a])
    # u = F x_hat + Fd x_d + Fw2 w2 + Cq x_q + Dq f, with x_hat = ξ + a w2 and x_d = ξ_d + b w2
    Cu = np.hstack([F, Fd, Cq]) + Dq @ Cf
    Du = np.hstack([Z((m, p)), F @ a + Fd @ b + Fw2]) + Dq @ Df
    A0 = sla.block_diag(Phi, Phid, Aq)
    B0 = np.vstack([
        np.hstack([Z((n, p)), Phi @ a + G0[:, :q2] - a]),
        np.hstack([Z((nd, p)), Phid @ b + Gd0 - b]),
        Z((nq, p + q2)),
    ])
    Bu = np.vstack([G3, Z((nd + nq, m))])
    Bf = np.vstack([GL, Z((nd, p)), Bq])
    return SS(A0 + Bu @ Cu + Bf @ Cf, B0 + Bu @ Du + Bf @ Df, Cu, Du)


@dataclass(frozen=True)
class Gains:
    """The gains of the controller (11), one value: ``F``, ``L`` (13), ``Fd``, ``Fw2`` (14) and ``Q`` (18).

    Attributes
    ----------
    F : (m, n) array
        State-feedback gain (13).
    L : (n, p) array
        Observer gain (13).
    Fd : (m, n_d) array
        Feed-forward gain on ``x_d`` (14).
    Fw2 : (m, q2) array
        Feed-forward gain on ``w2`` (14).
    Q : SS or None
        Robustification controller (18), ``None`` for the nominal controller.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> g = Gains(F=[[-1.0, -1.0]], L=[[-1.0], [-1.0]], Fd=[[1.0, 1.0]], Fw2=[[0.5]])
    >>> g.controller(paper()).A.shape
    (4, 4)
    """

    F: ArrayLike
    L: ArrayLike
    Fd: ArrayLike
    Fw2: ArrayLike
    Q: SS | None = None

    def without_q(self) -> "Gains":
        """The same gains with ``Q = None`` (the nominal controller)."""
        return replace(self, Q=None)

    def controller(self, problem: AdmittanceProblem) -> SS:
        """The continuous controller (11) (:func:`assemble_controller`)."""
        return assemble_controller(problem, self.F, self.L, self.Fd, self.Fw2, self.Q)

    def sampled(self, problem: AdmittanceProblem, Ts: float) -> SS:
        """The controller (11) as deployed with sampling period ``Ts`` [s] (:func:`sampled_controller`)."""
        return sampled_controller(problem, self.F, self.L, self.Fd, self.Fw2, self.Q, Ts)
