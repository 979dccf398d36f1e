"""Analysis of the deployed loop: the environment box, the sampled coupled loop, port passivity, Z-width.

Issue #23 (items 1 and 2). One module per concern:

* :mod:`~admittance.envelope.box` — :class:`EnvironmentBox`, :class:`Deployment`;
* :mod:`~admittance.envelope.loop` — the exact sampled coupled loop and its spectral radius;
* :mod:`~admittance.envelope.coverage` — coupled stability certified over a whole environment box;
"""

from __future__ import annotations

from .box import Deployment, EnvironmentBox
from .coverage import BoxStability, Cell, box_stability
from .loop import SampledCoupledLoop, coupled_transition, port_position, spectral_radius

__all__ = ["BoxStability", "Cell", "box_stability", "Deployment", "EnvironmentBox", "SampledCoupledLoop", "coupled_transition", "port_position",
           "spectral_radius"]
