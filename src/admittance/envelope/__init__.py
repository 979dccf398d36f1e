"""Analysis of the deployed loop: the environment box, the sampled coupled loop, port passivity, Z-width.

Issue #23 (items 1, 2 and 3). One module per concern:

* :mod:`~admittance.envelope.box` — :class:`EnvironmentBox`, :class:`Deployment`;
* :mod:`~admittance.envelope.declared` — :class:`Uncertainty`, and :class:`Envelope` grouping the three
  (the configuration's ``[environment]``, ``[uncertainty]``, ``[deployment]``);
* :mod:`~admittance.envelope.uncertainty` — :class:`ParameterBox`: the declared ranges as vertex plants;
* :mod:`~admittance.envelope.design` — :func:`design_for_envelope`, (14) carrying the envelope (item 3);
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
from .declared import Envelope, Uncertainty
from .design import EnvelopeDesign, MemberCertificate, design_for_envelope, screen_radius
from .loop import SampledCoupledLoop, coupled_transition, port_position, spectral_radius
from .port import PortPassivity, lifted_port, port_passivity
from .uncertainty import ParameterBox
from .zwidth import ZWidthMap, stability_limit, zwidth_map

__all__ = ["BoxStability", "Cell", "box_stability", "Deployment", "EnvironmentBox", "Envelope", "Uncertainty",
           "ParameterBox", "SampledCoupledLoop", "coupled_transition", "port_position", "PortPassivity", "lifted_port",
           "port_passivity", "ZWidthMap", "zwidth_map", "stability_limit", "spectral_radius", "EnvelopeDesign",
           "MemberCertificate", "design_for_envelope", "screen_radius", "EnvelopeCertificate", "ParameterLimit",
           "certify_envelope"]
