"""Linear time-domain simulation of any problem, a state-space one included: the interaction force only.

A state-space model identifies no joint torque, so Section IV's disturbance
``d = gravity·sin(q) + step + pulse`` has no meaning for it; what remains
well defined is the nominal interaction: the plant (6) with ``w1 = 0``,

    x' = A x + B2 τ + B3 u,    y = C3 x (+ sensor noise),    z2 = Cd x,

and the desired model (7) ``x_d' = Ad x_d + Bd τ``, ``y_d = Cdd x_d``, driven by
the scenario's force ``τ = amplitude · sin(2π · frequency · t)`` on every
interaction channel. The controllers run sampled at the scenario's rate with a
zero-order hold on ``u``; the plant and the desired model are integrated
exactly (matrix exponentials; the sinusoid through its oscillator).

Metrics per controller: ``rms_admittance_error`` (RMS of ``z2 - y_d``, the
admittance tracking error, over the run), ``rms_z1`` (RMS of the weighted
tracking and effort output ``z1 = C1 x - C1d x_d + D13 u``) and ``peak_u``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ._lti import SS, hold_matrices
from .exceptions import InvalidInputError
from .problem import AdmittanceProblem
from .simulation import DIVERGENCE_LIMIT, Sampled, Scenario, _sine_response, as_sampled, discretize

__all__ = ["LinearSimulationResult", "simulate_linear", "LINEAR_METRIC_KEYS"]

Matrix = NDArray[np.float64]

LINEAR_METRIC_KEYS = ("rms_admittance_error", "rms_z1", "peak_u")


@dataclass(frozen=True)
class LinearSimulationResult:
    """Time series and metrics of :func:`simulate_linear`.

    Attributes
    ----------
    time : (N,) array
        Sample times [s].
    tau : (N, q2) array
        Interaction force at the samples.
    y_desired : (N, q2) array
        Desired output ``y_d = Cdd x_d``.
    z2, u : dict of name -> arrays
        Passivity output ``z2 = Cd x`` ``(N, q2)`` and control input ``(N, m)`` for each controller.
    metrics : dict of name -> dict
        :data:`LINEAR_METRIC_KEYS`; ``None`` for a controller whose loop diverged.
    diverged : dict of name -> float
        Controllers whose loop diverged (a state beyond the divergence limit), with the time [s].
    scenario : Scenario
    """

    time: Matrix
    tau: Matrix
    y_desired: Matrix
    z2: dict[str, Matrix]
    u: dict[str, Matrix]
    metrics: dict[str, dict[str, float | None]]
    diverged: dict[str, float] = field(default_factory=dict)
    scenario: Scenario = field(default_factory=Scenario, repr=False)


def simulate_linear(
    problem: AdmittanceProblem,
    controllers: Mapping[str, SS | Sampled],
    scenario: Scenario | None = None,
    *,
    method: str = "tustin",
) -> LinearSimulationResult:
    """Simulate sampled controllers against the linear plant under the interaction force (module docstring).

    Parameters
    ----------
    problem
        Any design problem (mechanical or state-space).
    controllers
        Name -> controller with inputs ``[y; w2]`` and output ``u``: continuous
        (discretized by ``method``), :class:`~admittance.simulation.Sampled` at the scenario's rate,
        or a deployed controller (:class:`admittance.export.DeployedController`: the exported matrices).
    scenario
        Duration, rate, force, sensor noise and seed are used; the disturbance keys are not (see above).
    method
        Discretization of continuous-time controllers.

    Returns
    -------
    LinearSimulationResult
    """
    sc = scenario or Scenario()
    P, Dm = problem.plant, problem.desired
    n, m, p, q2 = P.n, P.m, P.p, P.q2
    if not controllers:
        raise InvalidInputError("no controller to simulate")
    Ts = 1.0 / sc.rate
    N = int(round(sc.duration * sc.rate))
    names = list(controllers)
    disc = []
    for nm in names:
        K = as_sampled(controllers[nm])
        if isinstance(K, Sampled):
            if abs(K.period - Ts) > 1e-12 * Ts:
                raise InvalidInputError(f"controller {nm!r} is sampled at {1 / K.period:g} Hz, the scenario at {sc.rate:g} Hz")
            disc.append(K.system)
        else:
            disc.append(discretize(K, Ts, method))
        if disc[-1].B.shape[1] != p + q2 or disc[-1].C.shape[0] != m:
            raise InvalidInputError(f"controller {nm!r} must have inputs [y; w2] ({p + q2}) and outputs u ({m})")
    Phi, G0, _ = hold_matrices(P.A, P.B3, Ts)
    omega = 2 * np.pi * sc.force_frequency
    time = np.arange(N) * Ts
    tau = np.repeat(sc.force(time)[:, None], q2, axis=1)
    tau_x = _sine_response(P.A, P.B2, sc.force_amplitude, omega, Ts, time)
    tau_xd = _sine_response(Dm.Ad, Dm.Bd, sc.force_amplitude, omega, Ts, time)
    PhiD = sla.expm(Dm.Ad * Ts)
    xd = np.zeros(Dm.Ad.shape[0])
    xd_hist = np.zeros((N, xd.size))
    for i in range(N):
        xd_hist[i] = xd
        xd = PhiD @ xd + tau_xd[i]
    yd = xd_hist @ Dm.Cdd.T
    rng = np.random.default_rng(sc.seed)
    out_z2, out_u, metrics, diverged = {}, {}, {}, {}
    C1d = problem.C1d
    for nm, K in zip(names, disc):
        noise = sc.noise * rng.standard_normal((N, p)) if sc.noise > 0 else np.zeros((N, p))
        x = np.zeros(n)
        xk = np.zeros(K.A.shape[0])
        xs, us = np.zeros((N, n)), np.zeros((N, m))
        stop = None
        for i in range(N):
            if not (np.abs(x).max() <= DIVERGENCE_LIMIT and np.abs(xk).max(initial=0.0) <= DIVERGENCE_LIMIT):
                stop = i
                break
            v = np.concatenate([P.C3 @ x + noise[i], tau[i]])
            u = K.C @ xk + K.D @ v
            xs[i], us[i] = x, u
            xk = K.A @ xk + K.B @ v
            x = Phi @ x + G0 @ u + tau_x[i]
        z2 = xs @ P.Cd.T
        if stop is not None:
            diverged[nm] = float(stop * Ts)
            z2[stop:], us[stop:] = np.nan, np.nan
            metrics[nm] = dict.fromkeys(LINEAR_METRIC_KEYS)
        else:
            z1 = xs @ P.C1.T - xd_hist @ np.asarray(C1d).T + us @ P.D13.T
            metrics[nm] = {
                "rms_admittance_error": float(np.sqrt(np.mean((z2 - yd) ** 2))),
                "rms_z1": float(np.sqrt(np.mean(z1**2))),
                "peak_u": float(np.abs(us).max()),
            }
        out_z2[nm], out_u[nm] = z2, us
    return LinearSimulationResult(time=time, tau=tau, y_desired=yd, z2=out_z2, u=out_u, metrics=metrics,
                                  diverged=diverged, scenario=sc)
