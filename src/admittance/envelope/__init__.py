"""Analysis of the deployed loop: the environment box, the sampled coupled loop, port passivity, Z-width.

Issue #23 (items 1 and 2). One module per concern:

* :mod:`~admittance.envelope.box` — :class:`EnvironmentBox`, :class:`Deployment`;
* :mod:`~admittance.envelope.loop` — the exact sampled coupled loop and its spectral radius;
"""

from __future__ import annotations

from .box import Deployment, EnvironmentBox
from .loop import SampledCoupledLoop, coupled_transition, port_position, spectral_radius

__all__ = ["Deployment", "EnvironmentBox", "SampledCoupledLoop", "coupled_transition", "port_position",
           "spectral_radius"]
