"""Closed-loop maps of the admittance problem.

Two constructions, kept independent on purpose so that each can check the other:

* :func:`nominal_maps` writes ``T_z1w2`` and ``T_z2w2`` directly from
  equation (15) (the nominal loop, ``w1 = 0``, in which the observer error is
  zero and the residual ``f`` vanishes, so ``Q`` plays no part);
* :func:`closed_loop` interconnects the plant (6), the desired model (7) and
  *any* LTI controller with inputs ``[y; w2]`` and output ``u`` (for example
  the complete controller (11)), giving the map ``[w1; w2] -> [z1; z2]``.

Equation (15) as printed checks out: with ``w1 = 0`` and ``x_hat(0) = x(0)``,
``u = F x + F_d x_d + F_w2 w2``, which gives the realization below on the
state ``[x; x_d]``. Both constructions use the generalised tracking output
``z1 = C1 x - C1d x_d + D13 u`` (9') (:mod:`admittance.problem`), so ``x_d`` may
have its own dimension ``n_d``; the paper's (9) is ``C1d = C1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._lti import SS, subsystem
from .exceptions import InvalidInputError
from .problem import AdmittanceProblem
from .validation import as_matrix

__all__ = ["nominal_maps", "closed_loop", "subsystem", "LoopStates", "loop_states"]


def nominal_maps(problem: AdmittanceProblem, F: ArrayLike, Fd: ArrayLike, Fw2: ArrayLike) -> tuple[SS, SS]:
    """``T_z1w2`` and ``T_z2w2`` of equation (15) on the state ``[x; x_d]``.

    Parameters
    ----------
    problem
        The design problem.
    F : (m, n) array
        State-feedback gain of the nominal controller (13).
    Fd : (m, n_d) array
        Feed-forward gain on the desired state ``x_d``.
    Fw2 : (m, q2) array
        Feed-forward gain on the interaction force ``w2``.

    Returns
    -------
    (T_z1w2, T_z2w2) : tuple of SS
        On the state ``[x; x_d]``, with ``z1 = (C1 + D13 F) x + (D13 F_d - C1d) x_d + D13 F_w2 w2``.
        For a free-drive desired model (``Ad`` with eigenvalues at 0, Remark 1) the same maps on
        ``[x - X eta; xi]``, the drift ``eta`` of the desired model removed after checking that it
        is unobservable (:func:`admittance.freedrive.finite_nominal_maps`), so both are Hurwitz.
    """
    from .freedrive import axis_modes, finite_nominal_maps, free_directions, steady_state

    P, Dm = problem.plant, problem.desired
    n, m, q2, nd = P.n, P.m, P.q2, problem.nd
    F = as_matrix("F", F, (m, n))
    Fd = as_matrix("Fd", Fd, (m, nd))
    Fw2 = as_matrix("Fw2", Fw2, (m, q2))
    if free_directions(Dm.Ad):
        modes = axis_modes(Dm)
        return finite_nominal_maps(problem, F, Fd, Fw2, modes, steady_state(problem, modes))
    Acl = np.block([[P.A + P.B3 @ F, P.B3 @ Fd], [np.zeros((nd, n)), Dm.Ad]])
    Bcl = np.vstack([P.B2 + P.B3 @ Fw2, Dm.Bd])
    C_z1 = np.hstack([P.C1 + P.D13 @ F, -problem.C1d + P.D13 @ Fd])
    C_z2 = np.hstack([P.Cd, np.zeros((q2, nd))])
    return SS(Acl, Bcl, C_z1, P.D13 @ Fw2), SS(Acl, Bcl, C_z2, np.zeros((q2, q2)))


def closed_loop(problem: AdmittanceProblem, controller: SS) -> SS:
    """Closed loop of plant (6), desired model (7) and an LTI controller.

    Parameters
    ----------
    problem
        The design problem.
    controller
        Realization with inputs ``[y; w2]`` (``p + q2``) and output ``u`` (``m``).

    Returns
    -------
    SS
        The map ``[w1; w2] -> [z1; z2]`` on the state ``[x; x_d; x_k]``, where
        ``z1 = C1 x - C1d x_d + D13 u`` (9') and ``z2 = Cd x`` (10).
    """
    P, Dm = problem.plant, problem.desired
    n, m, p, q1, q2, nd = P.n, P.m, P.p, P.q1, P.q2, problem.nd
    Ak, Bk, Ck, Dk = controller
    nk = Ak.shape[0]
    if Bk.shape != (nk, p + q2) or Ck.shape != (m, nk) or Dk.shape != (m, p + q2):
        raise InvalidInputError(
            f"controller must map [y; w2] ({p + q2} signals) to u ({m}): expected B ({nk}, {p + q2}), "
            f"C ({m}, {nk}), D ({m}, {p + q2}) but found B {Bk.shape}, C {Ck.shape}, D {Dk.shape}"
        )
    Bky, Bkw = Bk[:, :p], Bk[:, p:]
    Dky, Dkw = Dk[:, :p], Dk[:, p:]
    Z = np.zeros
    A = np.block(
        [
            [P.A + P.B3 @ Dky @ P.C3, Z((n, nd)), P.B3 @ Ck],
            [Z((nd, n)), Dm.Ad, Z((nd, nk))],
            [Bky @ P.C3, Z((nk, nd)), Ak],
        ]
    )
    B = np.block(
        [
            [P.B1 + P.B3 @ Dky @ P.D31, P.B2 + P.B3 @ Dkw],
            [Z((nd, q1)), Dm.Bd],
            [Bky @ P.D31, Bkw],
        ]
    )
    C = np.block(
        [
            [P.C1 + P.D13 @ Dky @ P.C3, -problem.C1d, P.D13 @ Ck],
            [P.Cd, Z((q2, nd)), Z((q2, nk))],
        ]
    )
    D = np.block([[P.D13 @ Dky @ P.D31, P.D13 @ Dkw], [Z((q2, q1)), Z((q2, q2))]])
    return SS(A, B, C, D)


@dataclass(frozen=True)
class LoopStates:
    """Where each part of the state of :func:`closed_loop` sits: ``[x; x_d; x_k]``.

    For a controller (11) from :func:`~admittance.controller.assemble_controller`
    (states ``[x_hat; x_d; x_q]``) the controller's states split further into
    :attr:`observer`, :attr:`model_copy` and :attr:`robustifier`.

    Attributes
    ----------
    n, nd, nk : int
        Orders of the plant, the desired model and the controller.
    """

    n: int
    nd: int
    nk: int

    @property
    def plant(self) -> slice:
        """The plant state ``x`` (6)."""
        return slice(0, self.n)

    @property
    def desired(self) -> slice:
        """The desired model's state ``x_d`` (7)."""
        return slice(self.n, self.n + self.nd)

    @property
    def controller(self) -> slice:
        """The controller's state ``x_k``."""
        return slice(self.n + self.nd, self.total)

    @property
    def observer(self) -> slice:
        """``x_hat`` of the controller (11)."""
        return slice(self.n + self.nd, 2 * self.n + self.nd)

    @property
    def model_copy(self) -> slice:
        """The controller's copy of ``x_d`` (11)."""
        return slice(2 * self.n + self.nd, 2 * (self.n + self.nd))

    @property
    def robustifier(self) -> slice:
        """``x_q``, the states of ``Q`` in (11) (empty without ``Q``)."""
        return slice(2 * (self.n + self.nd), self.total)

    @property
    def total(self) -> int:
        """Order of the closed loop."""
        return self.n + self.nd + self.nk

    @property
    def feedback(self) -> NDArray[np.intp]:
        """``[x; x_hat; x_q]``: the states a ``w1`` can reach under (11) (both copies of ``x_d`` are driven by
        ``w2`` only)."""
        states: NDArray[np.intp] = np.r_[self.plant, self.observer, self.robustifier]
        return states


def loop_states(problem: AdmittanceProblem, controller: SS) -> LoopStates:
    """The named state slices of ``closed_loop(problem, controller)``.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    controller : SS
        The controller passed to :func:`closed_loop`.

    Returns
    -------
    LoopStates
        The slices of ``[x; x_d; x_k]``.
    """
    return LoopStates(problem.plant.n, problem.nd, controller.A.shape[0])
