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
from numpy.typing import NDArray

from .._lti import SS, Sampled
from ..exceptions import InvalidInputError
from ..problem import AdmittanceProblem
from .box import Deployment, EnvironmentBox
from .loop import SampledCoupledLoop

__all__ = ["ZWidthMap", "zwidth_map"]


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
    loop = SampledCoupledLoop(problem, controller, deployment, stiffness=bool(ks.any()))
    T = deployment.period
    rho = np.empty((ds.size, ms.size, ks.size))
    for a, d in enumerate(ds):
        for i, m in enumerate(ms):
            for j, k in enumerate(ks):
                W = loop.force_map(m, d, k)
                A = loop.closed(sla.expm(loop.generator(W) * T), W)
                rho[a, i, j] = np.abs(np.linalg.eigvals(A)).max()
    return ZWidthMap(ms, ks, ds, rho, deployment, box)
