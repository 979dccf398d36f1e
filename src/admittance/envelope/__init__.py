"""Analysis of the deployed loop: the environment box, the sampled coupled loop, port passivity, Z-width.

Issue #23 (items 1 and 2). One module per concern:

* :mod:`~admittance.envelope.box` — :class:`EnvironmentBox`, :class:`Deployment`;
* :mod:`~admittance.envelope.loop` — the exact sampled coupled loop and its spectral radius;
* :mod:`~admittance.envelope.coverage` — coupled stability certified over a whole environment box;
* :mod:`~admittance.envelope.port` — passivity of the sampled robot's physical port (fast-sampled lifting);
* :mod:`~admittance.envelope.zwidth` — the Z-width map (stable region in mass and stiffness);
* :mod:`~admittance.envelope.plots` — its figure;
* :mod:`~admittance.envelope.certificate` — every verdict on one deployed controller, with what it assumes
  (what ``admittance envelope`` prints and the export's ``certificates.envelope``).
"""

from __future__ import annotations

from .box import Deployment, EnvironmentBox
from .certificate import EnvelopeCertificate, ParameterLimit, certify_envelope
from .coverage import BoxStability, Cell, box_stability
from .loop import SampledCoupledLoop, coupled_transition, port_position, spectral_radius
from .port import PortPassivity, lifted_port, port_passivity
from .zwidth import ZWidthMap, stability_limit, zwidth_map

__all__ = ["EnvelopeCertificate", "ParameterLimit", "certify_envelope", "BoxStability", "Cell", "box_stability", "Deployment", "EnvironmentBox", "SampledCoupledLoop", "coupled_transition", "port_position", "PortPassivity", "lifted_port", "port_passivity", "ZWidthMap", "zwidth_map", "stability_limit",
           "spectral_radius"]
