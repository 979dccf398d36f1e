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

import numpy as np
from numpy.typing import ArrayLike

from ._lti import SS
from .exceptions import InvalidInputError
from .problem import AdmittanceProblem, as_matrix

__all__ = ["assemble_controller", "controller_signal_names"]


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
    Fd : (m, n) array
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
    n, m, p, q2 = P.n, P.m, P.p, P.q2
    F = as_matrix("F", F, (m, n))
    L = as_matrix("L", L, (n, p))
    Fd = as_matrix("Fd", Fd, (m, n))
    Fw2 = as_matrix("Fw2", Fw2, (m, q2))
    if Q is None:
        Aq, Bq, Cq, Dq = np.zeros((0, 0)), np.zeros((0, p)), np.zeros((m, 0)), np.zeros((m, p))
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
            [P.A + L @ P.C3, Z((n, n)), Z((n, nq))],
            [Z((n, n)), Dm.Ad, Z((n, nq))],
            [Bq @ P.C3, Z((nq, n)), Aq],
        ]
    )
    B0 = np.block([[-L, P.B2], [Z((n, p)), Dm.Bd], [-Bq, Z((nq, q2))]])
    Bu = np.vstack([P.B3, Z((n, m)), Z((nq, m))])
    return SS(A0 + Bu @ Cu, B0 + Bu @ Du, Cu, Du)


def controller_signal_names(problem: AdmittanceProblem, nq: int) -> dict[str, list[str]]:
    """Signal names of :func:`assemble_controller`'s realization, for export."""
    P = problem.plant
    return {
        "inputs": [f"y[{i}]" for i in range(P.p)] + [f"w2[{i}]" for i in range(P.q2)],
        "outputs": [f"u[{i}]" for i in range(P.m)],
        "states": [f"x_hat[{i}]" for i in range(P.n)]
        + [f"x_d[{i}]" for i in range(P.n)]
        + [f"x_q[{i}]" for i in range(nq)],
    }
