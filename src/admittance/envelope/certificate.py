"""The deployed loop's certificate: the verdicts of issue #23 item 2 on one controller, each with what it assumes.

:func:`certify_envelope` takes the discrete controller that runs (at the deployment's rate), the
deployment and the declared environment box, and decides:

* **coupled stability over the whole box** (:func:`~admittance.envelope.coverage.box_stability`:
  exact sampled coupled loop at the rate, with the delay and the filter; the box covered cell by
  cell, three-way). When the box is not certified, the largest **limb inertia** and the largest
  **contact stiffness** on their own are named: each swept from 0 up with the other parameters at
  the box's lower corner, the crossing measured by :func:`~admittance.envelope.zwidth.stability_limit`
  (bisected, not certified), and the range from the box's lower end up to
  ``(1 - ENVELOPE_LIMIT_BACKOFF)`` times the crossing (at most the declared upper end) certified by
  ``box_stability`` in its turn;
* **passivity of the sampled robot's physical port** (:func:`~admittance.envelope.port.port_passivity`:
  continuous force in, continuous velocity out, intersample behaviour included, by fast-sampled
  lifting), which implies stability with every passive person or environment;
* **the held-force sampled passivity** that ``admittance export`` prints
  (:func:`admittance.sampled.sampled_passivity`): the same controller, the force held over each
  sample and the sample-averaged velocity; it models neither a computational delay nor a force
  filter, and says nothing about a force that varies within a sample.

:meth:`EnvelopeCertificate.as_dict` is the ``certificates.envelope`` object of the export's JSON
(and of ``admittance envelope --json``); :meth:`EnvelopeCertificate.lines` its wording, one line
per verdict; :meth:`EnvelopeCertificate.zwidth` (:func:`zwidth_around`) the Z-width map for the figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._lti import SS, Sampled
from ..problem import AdmittanceProblem
from ..sampled import SampledPassivity
from ..tolerances import ENVELOPE_LIMIT_BACKOFF
from .box import Deployment, EnvironmentBox, unit_suffixes
from .coverage import DEFAULT_MAX_CELLS, BoxStability, box_stability, limit_cells
from .port import PortPassivity, port_passivity
from .zwidth import ZWidthMap, stability_limit, zwidth_map

__all__ = ["ParameterLimit", "EnvelopeCertificate", "certify_envelope", "zwidth_around", "DEFAULT_MAX_CELLS", "LIMIT_PARAMETERS"]

#: The parameters whose largest stable value is named when the box is not certified, and the end of their
#: search when the box does not range over them (port units: kg or kg m^2; N/m or N m/rad).
LIMIT_PARAMETERS = {"mass": 10.0, "stiffness": 1e5}
#: The search for a crossing runs up to this multiple of the box's upper end.
_SEARCH_FACTOR = 10.0

_ASSUMES = {
    "coupled_stability": ("the environment w2 = -(M v' + D v + K p) on each port with every (M, D, K) of the box; "
                          "plant, controller, rate, delay and filter exactly as modelled; linear loop (no "
                          "saturation, no quantization)"),
    "port_passivity": ("continuous port force in, continuous port velocity out, intersample behaviour included "
                       "(fast-sampled lifting); implies stability with every passive person or environment"),
    "held_force_passivity": ("for forces held over each sample (sample-averaged velocity out); no computational "
                             "delay, no force filter"),
}


@dataclass(frozen=True)
class ParameterLimit:
    """The largest stable value of one environment parameter, with the others at the box's lower corner.

    Attributes
    ----------
    parameter
        ``"mass"`` (limb inertia) or ``"stiffness"`` (contact stiffness).
    crossing
        First value (the same on every port, from 0 up) at which the loop loses stability, bisected to
        1e-6 relative (measured, not certified); ``inf`` if none up to ``searched``.
    searched
        End of the search.
    certified
        The box from the declared lower end up to ``(1 - ENVELOPE_LIMIT_BACKOFF) crossing`` (at most the
        declared upper end), the other parameters at their lower ends, and its verdict; ``None`` when that
        range is empty.
    """

    parameter: str
    crossing: float
    searched: float
    certified: BoxStability | None

    @property
    def certified_upper(self) -> float:
        """Upper end of the certified range (largest over the ports), ``nan`` if none is certified."""
        if self.certified is None or not self.certified.stable:
            return math.nan
        return max(hi for _, hi in getattr(self.certified.box, self.parameter))

    def as_dict(self) -> dict[str, Any]:
        """The JSON object: crossing, search end, certified range and its verdict."""
        c = self.certified
        return {"crossing": self.crossing, "searched_up_to": self.searched,
                "certified_range": None if c is None else [list(r) for r in getattr(c.box, self.parameter)],
                "certified_verdict": None if c is None else c.verdict,
                "certified_cells": None if c is None else c.certified}


@dataclass(frozen=True)
class EnvelopeCertificate:
    """Every verdict of the deployed loop (module docstring).

    Attributes
    ----------
    box, deployment
        What was certified.
    coupled
        Coupled stability over the box.
    limits
        When the box is not certified: the largest limb inertia and contact stiffness (those the box
        ranges over), else empty.
    port
        Passivity of the sampled robot's physical port.
    held
        The held-force sampled passivity at the rate (the export's verdict).
    problem, controller
        The problem and the deployed controller it was computed for.
    """

    box: EnvironmentBox
    deployment: Deployment
    coupled: BoxStability
    limits: tuple[ParameterLimit, ...]
    port: PortPassivity
    held: SampledPassivity
    problem: AdmittanceProblem = field(repr=False, compare=False)
    controller: SS | Sampled = field(repr=False, compare=False)

    def limit(self, parameter: str) -> ParameterLimit | None:
        """The limit of ``parameter``, or ``None`` if not computed.

        Parameters
        ----------
        parameter
            ``"mass"`` or ``"stiffness"``.
        """
        return next((lim for lim in self.limits if lim.parameter == parameter), None)

    def held_verdict(self) -> str:
        """The held-force verdict's word: ``"passive"``, ``"passive within tolerance T"``, ``"not passive"`` or ``"unstable"``."""
        return self.held.verdict if self.held.stable else "unstable"

    def as_dict(self) -> dict[str, Any]:
        """The ``envelope`` object: rate, delay, filter, environment, and each verdict with its margins and assumptions."""
        dep, c, p, h = self.deployment, self.coupled, self.port, self.held
        point = None
        if c.unstable_point is not None:
            m, d, k = c.unstable_point
            point = {"mass": list(m), "damping": list(d), "stiffness": list(k)}
        return {
            "rate": dep.rate,
            "delay_samples": dep.delay_samples,
            "filter": None if dep.filter_cutoff is None else {"type": "butterworth", "cutoff_hz": dep.filter_cutoff,
                                                               "order": dep.filter_order},
            "hold": dep.hold,
            "environment": {name: [list(r) for r in getattr(self.box, name)] for name in ("mass", "damping", "stiffness")},
            "coupled_stability": {
                "verdict": c.verdict, "assumes": _ASSUMES["coupled_stability"],
                "certified_cells": c.certified, "evaluated_cells": c.evaluated, "undecided_cells": len(c.undecided),
                "worst_spectral_radius": c.worst_radius, "unstable_point": point,
                "unstable_spectral_radius": c.unstable_radius,
                "drift_modes": c.drift_modes, "note": c.note,
                "limits": {lim.parameter: lim.as_dict() for lim in self.limits},
            },
            "port_passivity": {
                "verdict": p.verdict, "assumes": _ASSUMES["port_passivity"], "margin": p.margin,
                "subsamples": list(p.subsamples), "margins": list(p.margins), "frequencies": list(p.frequencies),
                "stable": p.stable, "spectral_radius": p.spectral_radius,
            },
            "held_force_passivity": {
                "verdict": self.held_verdict(), "assumes": _ASSUMES["held_force_passivity"], "margin": h.margin,
                "frequency": h.frequency, "tolerance": h.tolerance, "stable": h.stable,
                "spectral_radius": h.spectral_radius,
            },
        }

    def header(self, units: dict[str, str] | None = None) -> list[str]:
        """Two lines: the deployment, and the environment box per port.

        Parameters
        ----------
        units
            Unit of ``"mass"``, ``"damping"`` and ``"stiffness"`` for the text (empty: none).

        Returns
        -------
        list of str
        """
        return [f"deployment: {self.deployment.describe()}", f"environment box: {self.box.describe(units)}"]

    def rows(self, units: dict[str, str] | None = None) -> list[tuple[str, str, str]]:
        """One row per verdict and per named limit: ``(what, result, what it assumes)``.

        Parameters
        ----------
        units
            Unit of ``"mass"``, ``"damping"`` and ``"stiffness"`` for the text (empty: none).

        Returns
        -------
        list of (str, str, str)
        """
        u = unit_suffixes(units)
        c = self.coupled
        if c.verdict == "stable":
            result = f"stable with every environment of the box ({c.certified} cells certified by the small-gain test)"
            if c.drift_modes:
                result += (f"; free drive: {c.drift_modes} drift direction(s) at rest anywhere along the free axes "
                           "(eigenvalue 1, semisimple), every other mode decays")
        elif c.verdict == "unstable":
            m, d, k = c.unstable_point  # type: ignore[misc]
            result = (f"unstable with mass {_values(m)}{u['mass']}, damping {_values(d)}{u['damping']}, stiffness "
                      f"{_values(k)}{u['stiffness']} (spectral radius {c.unstable_radius:.6g})")
        elif c.note:
            result = f"undecided: {c.note}"
        else:
            result = (f"undecided: {len(c.undecided)} cells neither certified nor shown unstable, {c.certified} "
                      f"certified (largest spectral radius seen {c.worst_radius:.6g}; raise max_cells)")
        rows = [("coupled stability over the box", result,
                 "every environment of the box on the port; the loop linear, exactly as modelled"
                 + ("; no spring on a free axis" if c.drift_modes else ""))]
        for lim in self.limits:
            name = {"mass": "largest limb inertia", "stiffness": "largest contact stiffness"}[lim.parameter]
            others = " and ".join(f"{q} {_values(r[0] for r in getattr(self.box, q))}"
                                  for q in ("mass", "damping", "stiffness") if q != lim.parameter)
            unit = u[lim.parameter]
            crossing = (f"stable up to the search's end {lim.searched:.4g}{unit}" if math.isinf(lim.crossing)
                        else f"unstable from {lim.crossing:.4g}{unit} (measured)")
            if lim.certified is None:
                cert = "nothing of the declared range certified"
            elif lim.certified.stable:
                lo = min(r[0] for r in getattr(lim.certified.box, lim.parameter))
                cert = f"certified stable on [{lo:.4g}, {lim.certified_upper:.4g}]{unit}"
            else:
                cert = f"the range below the crossing is {lim.certified.verdict}"
            rows.append((f"  {name}", f"{cert}; {crossing}", f"at {others}, the box's lower corner"))
        rows.append(("port passivity of the sampled robot", _port_text(self.port),
                     "continuous force and velocity, intersample behaviour included; implies stability with "
                     "every passive person"))
        h = self.held
        held = (f"unstable (spectral radius {h.spectral_radius:.6g})" if not h.stable else
                f"{h.verdict} (margin {h.margin:.3g} at {h.frequency:.4g} rad/s)")
        extra = ("" if self.deployment.delay_samples == 0 and self.deployment.filter_cutoff is None else
                 "; without the delay and the filter, which that test does not model")
        rows.append(("held-force sampled passivity", held, f"for forces held over each sample{extra}"))
        return rows

    def lines(self, units: dict[str, str] | None = None) -> list[str]:
        """The certificate as text: :meth:`header`, then one line per row of :meth:`rows` (its assumption in brackets).

        Parameters
        ----------
        units
            Unit of ``"mass"``, ``"damping"`` and ``"stiffness"`` for the text (empty: none).

        Returns
        -------
        list of str
        """
        return self.header(units) + [f"{a}: {b} [{c}]" for a, b, c in self.rows(units)]

    def zwidth(self, points: int = 30) -> ZWidthMap:
        """The Z-width map around the box (:func:`zwidth_around`, with the limits found here).

        Parameters
        ----------
        points
            Grid points per axis.

        Returns
        -------
        ZWidthMap
        """
        return zwidth_around(self.problem, self.controller, self.deployment, self.box, points, self.limits)


def zwidth_around(problem: AdmittanceProblem, controller: SS | Sampled, deployment: Deployment, box: EnvironmentBox,
                  points: int = 30, limits: tuple[ParameterLimit, ...] = ()) -> ZWidthMap:
    """The Z-width map around a box: one damping level per panel (the box's lower end, middle, upper end).

    The mass and stiffness axes run from 0 to 1.25 times the larger of the box's upper end and the
    measured crossing (from ``limits``; measured here where the box does not range over the parameter).

    Parameters
    ----------
    problem
        The problem (its plant is the robot).
    controller
        The deployed discrete controller at the deployment rate.
    deployment
        Rate, delay, filter, hold.
    box
        The declared box (drawn).
    points
        Grid points per axis.
    limits
        Crossings already measured (:attr:`EnvelopeCertificate.limits`).

    Returns
    -------
    ZWidthMap
    """
    from .._threads import blas_policy, problem_order

    with blas_policy(problem_order(problem)):
        ext = {}
        for name, default in LIMIT_PARAMETERS.items():
            hi = max(r[1] for r in getattr(box, name))
            lim = next((x for x in limits if x.parameter == name), None)
            crossing = lim.crossing if lim is not None else math.nan
            if hi == 0 and lim is None:
                crossing = stability_limit(problem, controller, deployment, name, default)
            top = max(hi, crossing if math.isfinite(crossing) else 0.0)
            ext[name] = 1.25 * top if top > 0 else default
        dlo = min(r[0] for r in box.damping)
        dhi = max(r[1] for r in box.damping)
        levels = sorted({dlo, (dlo + dhi) / 2, dhi})
        return zwidth_map(problem, controller, deployment, np.linspace(0.0, ext["mass"], points).tolist(),
                          np.linspace(0.0, ext["stiffness"], points).tolist(), levels, box)


def _values(v: Any) -> str:
    vals = [float(x) for x in v]
    return f"{vals[0]:.6g}" if len(vals) == 1 else "[" + ", ".join(f"{x:.6g}" for x in vals) + "]"


def _port_text(p: PortPassivity) -> str:
    if not p.stable:
        return f"not passive: the sampled loop is unstable on its own (spectral radius {p.spectral_radius:.6g})"
    if p.verdict == "not passive":
        i = next(i for i, mg in enumerate(p.margins) if mg < -p.tolerances[i])
        return (f"not passive for continuous forces: a force held over T/{p.subsamples[i]} extracts energy "
                f"(lifted margin {p.margins[i]:.3g} at {p.frequencies[i]:.4g} rad/s)")
    if p.verdict == "passive":
        return f"passive for continuous forces (lifted margin {p.margin:.3g}, converged over N = {list(p.subsamples)})"
    return (f"undecided: passive for forces held over T/{p.subsamples[-1]}, not converged over "
            f"N = {list(p.subsamples)}")


def _limit(problem: AdmittanceProblem, controller: SS | Sampled, deployment: Deployment, box: EnvironmentBox,
           parameter: str, max_cells: int) -> ParameterLimit:
    """The crossing of ``parameter`` from 0 up (the others at the box's lower corner) and the certified range below it."""
    lows = {q: np.array([r[0] for r in getattr(box, q)]) for q in ("mass", "damping", "stiffness")}
    ranges = getattr(box, parameter)
    upper = _SEARCH_FACTOR * max(hi for _, hi in ranges)
    others = [q for q in lows if q != parameter]
    at = {q: lows[q] for q in ("mass", "damping", "stiffness")}
    crossing = stability_limit(problem, controller, deployment, parameter, upper, mass=at["mass"],
                               damping=at["damping"], stiffness=at["stiffness"])
    top = (1.0 - ENVELOPE_LIMIT_BACKOFF) * crossing
    seg = tuple((lo, min(hi, top)) for lo, hi in ranges)
    certified = None
    if all(hi >= lo for lo, hi in seg):
        fixed = {q: tuple((float(v), float(v)) for v in lows[q]) for q in others}
        sub = EnvironmentBox(**{parameter: seg}, **fixed)
        certified = box_stability(problem, controller, deployment, sub, max_cells=max_cells)
    return ParameterLimit(parameter, float(crossing), float(upper), certified)


def certify_envelope(problem: AdmittanceProblem, controller: SS | Sampled, deployment: Deployment,
                     box: EnvironmentBox, *, held: SampledPassivity | None = None,
                     max_cells: int = DEFAULT_MAX_CELLS) -> EnvelopeCertificate:
    """Every verdict of the deployed loop with the declared environment box (module docstring).

    Parameters
    ----------
    problem
        The problem (its plant is the robot).
    controller
        The deployed discrete controller at ``deployment.rate`` (what ``admittance export`` writes).
    deployment
        Rate, delay, force filter, hold.
    box
        The environment box (one range per port).
    held
        The held-force sampled passivity of ``controller`` at the rate if already computed (the export's
        ``rate_design.sampled``); ``None``: computed here.
    max_cells
        Cells each box certification may evaluate.

    Returns
    -------
    EnvelopeCertificate

    Raises
    ------
    InvalidInputError
        The box's port count is not the problem's; a controller at another rate.
    """
    from .._threads import blas_policy, problem_order
    from ..sampled import sampled_passivity

    with blas_policy(problem_order(problem)):
        coupled = box_stability(problem, controller, deployment, box, max_cells=max_cells)
        limits: list[ParameterLimit] = []
        if not coupled.stable:
            for name in LIMIT_PARAMETERS:
                if any(hi > lo for lo, hi in getattr(box, name)):
                    limits.append(_limit(problem, controller, deployment, box, name, limit_cells(max_cells)))
        port = port_passivity(problem, controller, deployment)
        if held is None:
            K = controller if isinstance(controller, Sampled) else Sampled(controller, deployment.period)
            held = sampled_passivity(problem, K, deployment.rate)
    return EnvelopeCertificate(box, deployment, coupled, tuple(limits), port, held, problem, controller)
