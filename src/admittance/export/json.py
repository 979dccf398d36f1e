"""JSON file of a deployed controller: matrices, signals, initial state, limits, certificates, hashes.

One object (matrices as nested lists, row-major; non-finite numbers as the strings
``"inf"``, ``"-inf"``, ``"nan"``)::

    {"format": "admittance-controller/1", "rate": ..., "period": ...,
     "controller": {"A", "B", "C", "D", "inputs", "input_units", "outputs", "output_units",
                    "states", "x0", "saturation": {"u_min", "u_max"} | null},
     "certificates": {"gamma", "hinf_z1w1", "hinf_z1w2", "continuous_passivity",
                      "sampled_passivity", "theorem2", "envelope" (only when declared)},
     "feedforward": {"Fd", "Fw2", "redesigned_for_rate"},
     "float_deviation": {...} | null,
     "wiring": {"y", "w2", "u" (per signal: index, name, quantity, unit), "y_offset", "u_offset",
                "q0", "g_q0", "joints", "frame", "axes", "wrench_axes", "port"},
     "guard": {"enabled_by_default", "period_tolerance", "torque_limit", "torque_rate_limit",
               "passivity_observer": {"port_position", "force_to_torque", "damping_limit"} | null,
               "status_bits", "order"},
     "problem_sha256": ..., "controller_sha256": ...}

``certificates.envelope`` (present only when an environment box or deployment options were
given; :meth:`admittance.envelope.EnvelopeCertificate.as_dict`) states the rate, delay, filter
and environment box the deployed loop was certified for, and each verdict with its margins and
what it assumes. ``wiring`` is the contract a robot programmer wires up (``y = q - q0`` or ``q``; apply
``tau = g(q0) + u`` or ``u``; the wrench's frame and axes); ``guard`` the run-time guard
of :mod:`~admittance.export.runtime` that the C step function runs.
"""

from __future__ import annotations

import json as _json
import math
from typing import Any

import numpy as np

from .deployed import DeployedController
from .runtime import STATUS_BITS

__all__ = ["controller_dict", "render_json", "JSON_FILE", "FORMAT"]

#: File name of the JSON export.
JSON_FILE = "admittance_controller.json"
#: Format tag written into the file.
FORMAT = "admittance-controller/1"


def _clean(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def _mat(M: Any) -> list[list[float]]:
    return np.atleast_2d(np.asarray(M, dtype=float)).tolist()


def controller_dict(controller: DeployedController) -> dict[str, Any]:
    """The JSON object of ``controller`` (see the module docstring).

    Parameters
    ----------
    controller
        The deployed controller.

    Returns
    -------
    dict
        JSON-ready (finite floats, lists, strings).
    """
    K = controller
    d = K.rate_design.design
    dev = K.float_deviation
    sat = None if K.u_min is None else {"u_min": K.u_min.tolist(), "u_max": K.u_max.tolist()}
    return _clean({
        "format": FORMAT,
        "rate": K.rate,
        "period": K.period,
        "controller": {
            "A": _mat(K.A), "B": _mat(K.B), "C": _mat(K.C), "D": _mat(K.D),
            "inputs": K.inputs, "input_units": K.input_units, "outputs": K.outputs, "output_units": K.output_units,
            "states": K.states, "x0": K.x0.tolist(), "saturation": sat,
            "equations": "s[k+1] = A s[k] + B [y[k]; w2[k]], u[k] = C s[k] + D [y[k]; w2[k]]",
            "discretization": "admittance.controller.sampled_controller (ZOH on u, first-order hold on w2, "
                              "exact observer model; Q by Tustin)",
        },
        "certificates": K.certificates(),
        "feedforward": {"Fd": _mat(d.feedforward.Fd), "Fw2": _mat(d.feedforward.Fw2),
                        "redesigned_for_rate": K.rate_design.redesigned},
        "float_deviation": None if dev is None else {"max_abs": dev.max_abs, "max_relative": dev.max_relative,
                                                     "samples": dev.samples, "scenario": dev.scenario},
        "wiring": K.wiring,
        "guard": {
            "enabled_by_default": True,
            "period_tolerance": K.guard.period_tolerance,
            "torque_limit": sat,
            "torque_rate_limit": None if K.torque_rate_limit is None else K.torque_rate_limit.tolist(),
            "passivity_observer": None if K.port is None else {
                "port_position": _mat(K.port.position), "force_to_torque": _mat(K.port.force_to_torque),
                "damping_limit": K.port.damping_limit,
                "energy": "E[k] = sum_j (w2[j] + w2[j-1]) / 2 . (p[j] - p[j-1]), p = port_position y",
                "damper": "while E < 0: u += force_to_torque (-alpha v), v = (p[k] - p[k-1]) / dt, "
                          "alpha = min(-E / (dt |v|^2), damping_limit)"},
            "status_bits": dict(STATUS_BITS),
            "order": ["start", "input check", "passivity observer", "period check", "linear controller",
                      "passivity controller", "torque-rate limit", "saturation"],
            "runtime": "admittance.export.runtime.Runtime",
        },
        "problem_sha256": K.problem_sha256,
        "controller_sha256": K.controller_sha256,
    })


def render_json(controller: DeployedController) -> dict[str, str]:
    """File name -> text of the JSON export.

    Parameters
    ----------
    controller
        The deployed controller.

    Returns
    -------
    dict
        ``{JSON_FILE: text}``.
    """
    return {JSON_FILE: _json.dumps(controller_dict(controller), indent=2, allow_nan=False) + "\n"}
