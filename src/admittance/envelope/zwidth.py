"""The Z-width map: the stable region of the sampled coupled loop in environment mass and stiffness (issue #23).

For each damping level, the spectral radius of the exact sampled coupled loop
(:class:`~admittance.envelope.loop.SampledCoupledLoop`) on a grid of environment masses and
stiffnesses (the same on every port), at the deployment's rate, delay and filter. This is a
picture on grid points, not a certificate: :func:`~admittance.envelope.coverage.box_stability`
covers a box. The name is Colgate and Brown's (1994): the range of impedances a haptic device
renders stably.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from .._lti import SS, Sampled
from .._threads import problem_order, with_blas_policy
from ..exceptions import InvalidInputError
from ..problem import AdmittanceProblem
from .box import Deployment, EnvironmentBox
from .loop import SampledCoupledLoop

__all__ = ["ZWidthMap", "zwidth_map", "stability_limit"]


@dataclass(frozen=True)
class ZWidthMap:
    """Spectral radius of the sampled coupled loop over (damping, mass, stiffness).

    Attributes
    ----------
    mass, stiffness, damping
        The grid (mass and stiffness axes, damping levels), units as the port.
    spectral_radius
        ``(len(damping), len(mass), len(stiffness))``.
    deployment
        Rate, delay, filter, hold.
    box
        The declared environment box, if any (drawn on the figure).
    """

    mass: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    damping: NDArray[np.float64]
    spectral_radius: NDArray[np.float64]
    deployment: Deployment
    box: EnvironmentBox | None = None

    @property
    def stable(self) -> NDArray[np.bool_]:
        """Where the spectral radius is below 1."""
        return self.spectral_radius < 1.0

    def largest_stable_mass(self, damping_index: int = 0, stiffness_index: int = 0) -> float:
        """Largest grid mass below which every grid mass is stable, at one damping and stiffness (``nan`` if none).

        Parameters
        ----------
        damping_index, stiffness_index
            Which damping level and stiffness.
        """
        ok = self.stable[damping_index, :, stiffness_index]
        return float(self.mass[np.argmin(ok) - 1]) if not ok.all() and ok[0] else (
            float(self.mass[-1]) if ok.all() else float("nan"))

    def largest_stable_stiffness(self, damping_index: int = 0, mass_index: int = 0) -> float:
        """Largest grid stiffness below which every grid stiffness is stable (``nan`` if none).

        Parameters
        ----------
        damping_index, mass_index
            Which damping level and mass.
        """
        ok = self.stable[damping_index, mass_index, :]
        return float(self.stiffness[np.argmin(ok) - 1]) if not ok.all() and ok[0] else (
            float(self.stiffness[-1]) if ok.all() else float("nan"))


@with_blas_policy(problem_order)
def zwidth_map(problem: AdmittanceProblem, controller: SS | Sampled, deployment: Deployment,
               mass: Sequence[float], stiffness: Sequence[float], damping: Sequence[float] = (0.0,),
               box: EnvironmentBox | None = None) -> ZWidthMap:
    """The Z-width map on a grid (module docstring).

    Parameters
    ----------
    problem
        The problem (its plant is the robot).
    controller
        The deployed discrete controller at the deployment rate.
    deployment
        Rate, delay, filter, hold.
    mass, stiffness
        Grid axes (every port gets the same value).
    damping
        Damping levels (one panel each).
    box
        The declared box, kept for the figure.

    Returns
    -------
    ZWidthMap
    """
    axes = [np.asarray(v, dtype=float).ravel() for v in (mass, stiffness, damping)]
    for name, v in zip(("mass", "stiffness", "damping"), axes):
        if v.size == 0 or not np.all(np.isfinite(v)) or np.any(v < 0):
            raise InvalidInputError(f"{name} must be a non-empty list of finite non-negative values")
    ms, ks, ds = axes
    loop = SampledCoupledLoop(problem, controller, deployment, stiffness=bool(ks.any()), mass=bool(ms.any()))
    T = deployment.period
    rho = np.empty((ds.size, ms.size, ks.size))
    for a, d in enumerate(ds):
        for i, m in enumerate(ms):
            for j, k in enumerate(ks):
                W = loop.force_map(m, d, k)
                A = loop.closed(sla.expm(loop.generator(W) * T), W)
                rho[a, i, j] = loop.radius(A, k)  # without the exact drift of a free-drive design
    return ZWidthMap(ms, ks, ds, rho, deployment, box)


@with_blas_policy(problem_order)
def stability_limit(problem: AdmittanceProblem, controller: SS | Sampled, deployment: Deployment, parameter: str,
                    upper: float, *, mass: ArrayLike = 0.0, damping: ArrayLike = 0.0, stiffness: ArrayLike = 0.0,
                    points: int = 200, rtol: float = 1e-6) -> float:
    """The first value of one environment parameter, from 0 up, at which the sampled coupled loop loses stability.

    A grid of ``points`` values on ``[0, upper]`` finds the first unstable one (spectral radius at
    least 1); the crossing is then bisected to ``rtol``. Stable values beyond a gap of the grid are
    not looked for: the result is the end of the first stable interval, measured, not certified
    (:func:`~admittance.envelope.coverage.box_stability` certifies a box).

    Parameters
    ----------
    problem
        The problem (its plant is the robot).
    controller
        The deployed discrete controller at the deployment rate.
    deployment
        Rate, delay, filter, hold.
    parameter
        ``"mass"``, ``"damping"`` or ``"stiffness"`` (the same on every port).
    upper
        End of the search.
    mass, damping, stiffness
        The other parameters' values (the one searched is ignored); a scalar applies to every port, a
        vector is per port.
    points
        Grid points of the first scan.
    rtol
        Relative accuracy of the bisection.

    Returns
    -------
    float
        The threshold; ``inf`` if the whole range is stable, ``0.0`` if already 0 is unstable.
    """
    if parameter not in ("mass", "damping", "stiffness"):
        raise InvalidInputError(f'parameter must be "mass", "damping" or "stiffness"; found {parameter!r}')
    env = {"mass": mass, "damping": damping, "stiffness": stiffness}
    loop = SampledCoupledLoop(problem, controller, deployment, stiffness=True)
    T = deployment.period

    def rho(v: float) -> float:
        e = dict(env, **{parameter: v})
        W = loop.force_map(e["mass"], e["damping"], e["stiffness"])
        return loop.radius(loop.closed(sla.expm(loop.generator(W) * T), W), e["stiffness"])

    grid = np.linspace(0.0, float(upper), int(points))
    if rho(0.0) >= 1.0:
        return 0.0
    lo = 0.0
    for v in grid[1:]:
        if rho(v) >= 1.0:
            hi = float(v)
            break
        lo = float(v)
    else:
        return float("inf")
    while hi - lo > rtol * hi:
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
    return lo
