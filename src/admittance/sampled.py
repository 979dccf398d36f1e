"""Beyond the paper: passivity of the sampled-data closed-loop admittance.

The paper checks passivity in continuous time, but the controller runs
sampled. Here the robot (6) is discretized exactly under a zero-order hold on
``u`` and on the force ``τ = w2`` (the standard sampled-data model; note that
:func:`~admittance.controller.sampled_controller` interpolates ``τ`` linearly
instead, so in this analysis its residual ``f`` is not exactly zero and ``Q``
has an ``O(T)`` effect), the controller as given (a
:class:`~admittance._lti.Sampled` one, or discretized by
:func:`~admittance._lti.discretize`),
and the admittance output is the **sample-averaged velocity**

    ζ[k] = (1/T) ∫_{kT}^{(k+1)T} z2(t) dt,

which makes the discrete-time passivity inequality exact in energy terms:
``Σ τ[k]' ζ[k] T = ∫ τ(t)' z2(t) dt`` for a held force. The verdict is therefore about forces
held over each sample; a person's force is not, and passivity of the physical port for continuous
forces is :func:`admittance.envelope.port_passivity`. (The point sample
``z2(kT)`` would be strictly proper in discrete time, and a strictly proper
discrete-time system is never positive real: sampled at the instants, no
sampled admittance is passive.)

The discrete positive-real condition ``G(e^{jθ}) + G(e^{jθ})^H >= 0`` on the
unit circle is decided exactly by mapping ``G`` through the bilinear
transformation ``z = (1 + s)/(1 - s)``, which maps the unit circle onto the
imaginary axis and the disc onto the left half-plane, and applying the exact
continuous-time test of :func:`admittance.analysis.passivity`. A frequency
``ω_c`` of the transformed system is the physical frequency ``2 atan(ω_c)/T``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.linalg as sla

from ._lti import SS, Sampled, StateSpaceData, discretize
from ._threads import problem_order, with_blas_policy
from .exceptions import InfeasibleError, InvalidInputError
from .problem import AdmittanceProblem
from .validation import rate_value

__all__ = ["SampledPassivity", "sampled_admittance", "sampled_passivity", "sampled_loop_passivity", "lowest_passive_rate",
           "MAX_RATE"]


@dataclass(frozen=True)
class SampledPassivity:
    """Stability and passivity of the sampled closed-loop admittance at one rate.

    Attributes
    ----------
    rate
        Sampling rate [Hz].
    stable
        All closed-loop eigenvalues strictly inside the unit circle.
    spectral_radius
        Largest closed-loop eigenvalue modulus.
    passive
        Stable and discrete-time positive real (exact test).
    margin
        Minimum over the unit circle of ``λ_min(G + G^H)``.
    frequency
        Physical frequency [rad/s] where the margin is attained.
    tolerance
        The tolerance a negative margin was accepted to
        (:attr:`admittance.analysis.PassivityResult.tolerance` of the bilinear image).
    """

    rate: float
    stable: bool
    spectral_radius: float
    passive: bool
    margin: float
    frequency: float
    tolerance: float = math.nan

    @property
    def verdict(self) -> str:
        """``"passive"``, ``"passive within tolerance T"`` or ``"not passive"`` (:func:`~admittance.analysis.passivity_verdict`)."""
        from .analysis import passivity_verdict

        return passivity_verdict(self.passive, self.margin, self.tolerance)


def sampled_admittance(problem: AdmittanceProblem, controller: SS | Sampled, rate: float, method: str = "tustin") -> SS:
    """Discrete closed-loop map ``τ[k] -> ζ[k]`` (sample-averaged ``z2``) at ``rate`` Hz.

    Parameters
    ----------
    problem
        The design problem (the nominal plant, ``w1 = 0``).
    controller
        Controller with inputs ``[y; w2]`` and output ``u``: continuous-time
        (discretized by ``method``) or :class:`~admittance._lti.Sampled` at ``rate``.
    rate
        Sampling rate [Hz].
    method
        Controller discretization (see :func:`~admittance._lti.discretize`).

    Returns
    -------
    SS
        Discrete-time realization ``(Φ, Γ, H, J)`` with state ``[x; x_k]``.
    """
    rate = rate_value("rate", rate)
    P = problem.plant
    n, m, p, q2 = P.n, P.m, P.p, P.q2
    T = 1.0 / rate
    # Augmented continuous system [x; ξ], ξ' = Cd x, inputs [τ, u] held over the sample.
    Bx = np.hstack([P.B2, P.B3])
    nin = q2 + m
    M = np.zeros((n + q2 + nin, n + q2 + nin))
    M[:n, :n] = P.A
    M[:n, n + q2 :] = Bx
    M[n : n + q2, :n] = P.Cd
    E = sla.expm(M * T)
    Phi, Gam = E[:n, :n], E[:n, n + q2 :]
    Hx, Hu = E[n : n + q2, :n] / T, E[n : n + q2, n + q2 :] / T
    G2, G3 = Gam[:, :q2], Gam[:, q2:]
    H2, H3 = Hu[:, :q2], Hu[:, q2:]
    if isinstance(controller, Sampled):
        if abs(controller.period - T) > 1e-12 * T:
            raise InvalidInputError(f"the controller is sampled at {1 / controller.period:g} Hz, not {rate:g} Hz")
        Ak, Bk, Ck, Dk = controller.system
    else:
        Ak, Bk, Ck, Dk = discretize(controller, T, method)
    Bky, Bkt, Dky, Dkt = Bk[:, :p], Bk[:, p:], Dk[:, :p], Dk[:, p:]
    # u[k] = Dky C3 x + Ck xk + Dkt τ
    Acl = np.block([[Phi + G3 @ Dky @ P.C3, G3 @ Ck], [Bky @ P.C3, Ak]])
    Bcl = np.vstack([G2 + G3 @ Dkt, Bkt])
    Ccl = np.hstack([Hx + H3 @ Dky @ P.C3, H3 @ Ck])
    Dcl = H2 + H3 @ Dkt
    return SS(Acl, Bcl, Ccl, Dcl)


@with_blas_policy(problem_order)
def sampled_passivity(
    problem: AdmittanceProblem, controller: SS | Sampled, rate: float, method: str = "tustin"
) -> SampledPassivity:
    """Stability and exact discrete-time passivity of the sampled admittance at ``rate`` Hz.

    Parameters
    ----------
    problem : AdmittanceProblem
        The design problem.
    controller : SS or Sampled
        A continuous controller (discretized by ``method``) or one already sampled at ``rate``.
    rate : float
        Sampling rate [Hz].
    method : str
        Controller discretization, ``"tustin"`` or ``"zoh"``.
    """
    from .freedrive import finite_sampled_loop, free_directions

    Gd = sampled_admittance(problem, controller, rate, method)
    if free_directions(problem.desired.Ad):
        # Free drive: the desired model's drift (eigenvalue 1) is removed when it is unobservable in ζ.
        Gd = finite_sampled_loop(problem, Gd) or Gd
    return sampled_loop_passivity(Gd, rate)


def sampled_loop_passivity(Gd: SS, rate: float) -> SampledPassivity:
    """Stability and exact discrete-time passivity of a sampled admittance loop ``(Φ, Γ, H, J)`` at ``rate`` Hz.

    The second half of :func:`sampled_passivity`, for a loop already built (and reduced).

    Parameters
    ----------
    Gd : SS
        The discrete loop ``τ[k] -> ζ[k]`` (:func:`sampled_admittance`).
    rate : float
        Its sampling rate [Hz] (for the frequency reported).
    """
    from .analysis import passivity

    Phi, Gam, H, J = Gd
    rho = float(np.abs(np.linalg.eigvals(Phi)).max()) if Phi.size else 0.0
    if rho >= 1.0:
        return SampledPassivity(rate, False, rho, False, -math.inf, math.nan)
    W = np.eye(Phi.shape[0]) + Phi  # invertible: no eigenvalue at z = -1 for a stable Φ
    Wi_G = np.linalg.solve(W, Gam)
    Hc = np.linalg.solve(W.T, H.T).T
    Gc = SS(np.linalg.solve(W, Phi - np.eye(Phi.shape[0])), math.sqrt(2) * Wi_G, math.sqrt(2) * Hc, J - H @ Wi_G)
    res = passivity(Gc)
    w = res.frequency
    phys = (math.pi if math.isinf(w) else 2 * math.atan(w)) * rate
    return SampledPassivity(rate, True, rho, bool(res.passive), float(res.margin), phys, float(res.tolerance))


#: Highest rate :func:`lowest_passive_rate` tries [Hz] (2^20, about 1 MHz).
MAX_RATE = 2.0**20


@with_blas_policy(problem_order)
def lowest_passive_rate(
    problem: AdmittanceProblem,
    controller: SS | Callable[[float], SS | Sampled],
    start: float = 1000.0,
    *,
    rtol: float = 0.01,
    floor: float = 1.0,
    method: str = "tustin",
) -> float:
    """Lowest sampling rate [Hz] at which the sampled closed loop is stable and passive.

    One definition, whatever the caller's starting point: the threshold lies
    between two consecutive powers of two ``2^j`` (failing) and ``2^(j+1)``
    (passing), found by doubling or halving from the power of two nearest
    ``start``; that bracket is bisected in ``log(rate)`` until its relative
    width is at most ``rtol``, and its passing (upper) end is returned. The
    bracket, hence every probe and the result, depends only on the problem,
    the controller, ``rtol`` and ``floor``: ``start`` only saves tests.
    Assumes the property persists at all rates above the returned one, as it
    does when the continuous-time design is strictly stable and passive; the
    result is a measured threshold, not a proof of that.

    Parameters
    ----------
    problem
        The design problem.
    controller
        A continuous-time controller (discretized by ``method`` at each rate),
        or a function of the rate returning the controller to use at that rate.
    start
        Where the search begins [Hz] (it does not change the result).
    rtol
        Relative accuracy of the threshold.
    floor
        Lowest rate considered [Hz].
    method
        Discretization of a continuous-time ``controller``.

    Returns
    -------
    float
        The rate; ``floor`` if even ``floor`` passes.

    Raises
    ------
    InfeasibleError
        If no rate up to :data:`MAX_RATE` passes (the continuous-time margin is
        zero, as for a strictly proper admittance, and sampling leaves it negative).
    """
    def ok(rate: float) -> bool:
        K = controller if isinstance(controller, StateSpaceData) else controller(rate)
        return sampled_passivity(problem, K, rate, method).passive

    if not (math.isfinite(start) and start > 0):
        raise InvalidInputError(f"start must be a positive number of Hz; found {start!r}")
    hi = min(max(2.0 ** round(math.log2(start)), 2.0 ** math.ceil(math.log2(floor))), MAX_RATE)
    if ok(hi):
        while hi / 2 >= floor and ok(hi / 2):
            hi /= 2
        lo = hi / 2
    else:
        while True:
            if hi >= MAX_RATE:
                raise InfeasibleError(
                    f"the sampled closed loop is not stable and passive at any rate up to {MAX_RATE:.4g} Hz"
                )
            hi *= 2
            if ok(hi):
                break
        lo = hi / 2
    if lo < floor:
        if ok(floor):
            return floor
        lo = floor
    while hi / lo > 1 + rtol:
        mid = math.sqrt(hi * lo)
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi
