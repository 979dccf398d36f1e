"""The classical admittance controllers of Fig. 1, as LTI controllers with inputs ``[y; τ]``.

* ``pd_position`` (Fig. 1a): the desired model (7) turns the measured force
  into a reference ``q_d``; a PD position controller tracks it,
  ``u = Kp (q_d - y) + Kd (q_d' - v)``, with ``v`` a filtered derivative of ``y``
  (``v = N s/(s + N) y``).
* ``force_feedforward`` (Fig. 1b): the same plus the model-based force
  feed-forward that makes the nominal robot follow the desired model exactly,
  ``u_ff = M M_d^{-1} (τ - B_d q_d' - K_d q_d) + B q_d' + K q_d - τ``
  (for the paper's ``0.2 (m, b, k)`` desired model this is ``4 τ``).

Default gains place the PD loop ``M s^2 + (B + Kd) s + (K + Kp)`` at natural
frequency ``omega = 30 rad/s`` with damping ``zeta = 0.7``:
``Kp = omega^2 M - K``, ``Kd = 2 zeta omega M - B``. For the paper's joint this
gives ``Kp = 1070``, ``Kd = 43.2``, close to the H2 state feedback
``-F = [990, 43]``, so the comparison is between structures, not between
tunings. The derivative filter is ``N = 200 rad/s``.
"""

from __future__ import annotations

import numpy as np

from ._lti import SS
from .exceptions import InvalidInputError
from .problem import AdmittanceProblem
from .simulation import mechanics as _mech
from .validation import as_matrix

__all__ = ["pd_position_controller", "force_feedforward_controller", "pd_gains"]


def pd_gains(problem: AdmittanceProblem, omega: float = 30.0, zeta: float = 0.7) -> tuple[np.ndarray, np.ndarray]:
    """PD gains ``(Kp, Kd)`` placing ``M s^2 + (B + Kd) s + (K + Kp)`` at ``omega``, ``zeta``.

    Parameters
    ----------
    problem : AdmittanceProblem
        A problem built from a mechanical model.
    omega : float
        Closed-loop natural frequency [rad/s].
    zeta : float
        Closed-loop damping ratio.

    Examples
    --------
    >>> from admittance.examples import paper
    >>> Kp, Kd = pd_gains(paper())
    >>> round(float(Kp[0, 0]), 3), round(float(Kd[0, 0]), 3)
    (1070.0, 43.168)
    """
    mech = _mech(problem)
    M, B, K = mech["inertia"], mech["damping"], mech["stiffness"]
    return omega**2 * M - K, 2 * zeta * omega * M - B


def pd_position_controller(
    problem: AdmittanceProblem,
    Kp: np.ndarray | None = None,
    Kd: np.ndarray | None = None,
    derivative_filter: float = 200.0,
    *,
    feedforward: bool = False,
) -> SS:
    """PD position controller tracking the desired model's ``q_d`` (Fig. 1a).

    Parameters
    ----------
    problem
        A mechanical problem.
    Kp, Kd : (k, k) arrays, optional
        Gains; :func:`pd_gains` by default.
    derivative_filter
        Bandwidth ``N`` [rad/s] of the filtered derivative of ``y``.
    feedforward
        Add the model-based force feed-forward (Fig. 1b).

    Returns
    -------
    SS
        Inputs ``[y; τ]``, output ``u``, states ``[q_d; q_d'; ξ]`` (``ξ`` the derivative filter).
    """
    mech = _mech(problem)
    k = mech["inertia"].shape[0]
    if Kp is None or Kd is None:
        Kp0, Kd0 = pd_gains(problem)
        Kp = Kp0 if Kp is None else Kp
        Kd = Kd0 if Kd is None else Kd
    Kp, Kd = as_matrix("Kp", Kp, (k, k)), as_matrix("Kd", Kd, (k, k))
    if not (derivative_filter > 0 and np.isfinite(derivative_filter)):
        raise InvalidInputError(f"derivative_filter must be positive; found {derivative_filter!r}")
    Nf = derivative_filter
    Dm = problem.desired
    I, Z = np.eye(k), np.zeros((k, k))
    # States [x_d (2k); ξ (k)], ξ' = N (y - ξ), v = N (y - ξ).
    A = np.block([[Dm.Ad, np.zeros((2 * k, k))], [np.zeros((k, 2 * k)), -Nf * I]])
    B = np.block([[np.zeros((2 * k, k)), Dm.Bd], [Nf * I, Z]])
    # u = Kp (q_d - y) + Kd (q_d' - N y + N ξ)
    C = np.hstack([Kp, Kd, Kd * Nf])
    D = np.hstack([-Kp - Kd * Nf, Z])
    if feedforward:
        M, Bm, Km = mech["inertia"], mech["damping"], mech["stiffness"]
        Md, Bd, Kd_ = mech["desired_inertia"], mech["desired_damping"], mech["desired_stiffness"]
        G = M @ np.linalg.inv(Md)
        C = C + np.hstack([Km - G @ Kd_, Bm - G @ Bd, Z])
        D = D + np.hstack([Z, G - I])
    return SS(A, B, C, D)


def force_feedforward_controller(problem: AdmittanceProblem, **kwargs) -> SS:
    """PD position controller plus model-based force feed-forward (Fig. 1b); see :func:`pd_position_controller`.

    Parameters
    ----------
    problem : AdmittanceProblem
        A problem built from a mechanical model (:func:`~admittance.builders.joints_problem`).
    **kwargs
        Passed to :func:`pd_position_controller` (``Kp``, ``Kd``, ``omega``, ``zeta``).
    """
    return pd_position_controller(problem, feedforward=True, **kwargs)
