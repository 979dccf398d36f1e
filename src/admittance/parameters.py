"""The uncertain and operating parameters of a plant family: names, meaning, unit and domain.

One table for the sweep's cases (:mod:`admittance.sweep.cases`) and the declared uncertainty of
the operating envelope (:class:`~admittance.envelope.declared.Uncertainty`, the configuration's
``[uncertainty]`` table), so that a parameter has one name and one meaning everywhere; the plant a
parameter set describes is built by :class:`~admittance.sweep.plant.PlantFamily`.
"""

from __future__ import annotations

import difflib
import math
import re
from typing import Any

from .exceptions import InvalidInputError

__all__ = ["PARAMETERS", "UNCERTAIN_PARAMETERS", "pose_index", "parameter_value"]

#: The parameters: name -> (meaning, unit, domain). Domains: ``"positive"`` (> 0),
#: ``"nonnegative"`` (>= 0), ``"finite"``.
PARAMETERS: dict[str, tuple[str, str, str]] = {
    "inertia": ("joint inertia m (one-joint model only), replaces the nominal", "N·m·s²/rad", "positive"),
    "damping": ("joint damping b (one-joint model only), replaces the nominal", "N·m·s/rad", "finite"),
    "stiffness": ("joint stiffness k (one-joint model only), replaces the nominal", "N·m/rad", "finite"),
    "inertia_scale": ("factor on the inertia matrix M", "1", "positive"),
    "damping_scale": ("factor on the damping (friction) matrix B", "1", "nonnegative"),
    "stiffness_scale": ("factor on the stiffness matrix K", "1", "finite"),
    "payload": ("point mass added at the tool (negative: lighter than the model)", "kg", "finite"),
    "noise": ("angle-sensor noise scale of every joint (D31)", "rad", "positive"),
    "rate": ("controller sampling rate", "Hz", "positive"),
    "env_mass": ("mass of the human arm / environment on each interaction port", "kg or kg·m²", "nonnegative"),
    "env_damping": ("damping of the environment", "N·s/m or N·m·s/rad", "nonnegative"),
    "env_stiffness": ("stiffness of the environment", "N/m or N·m/rad", "nonnegative"),
}

#: The parameters of the model's uncertainty that an envelope declares as ranges (with the pose box).
UNCERTAIN_PARAMETERS = ("payload", "inertia_scale", "damping_scale", "stiffness_scale")

_POSE = re.compile(r"q([1-9][0-9]*)")


def pose_index(name: str) -> int | None:
    """The joint index ``i`` of a pose parameter ``qi`` (1-based), else ``None``.

    The pose parameters ``q1 ... qN`` set the angle [rad] of joint ``i`` of a ``model = "urdf"``
    configuration (its unlocked joints in the URDF's order); the others stay at the
    configuration's ``plant.pose``, and the plant is linearized again at the case's pose.

    Parameters
    ----------
    name
        A parameter name.

    Examples
    --------
    >>> pose_index("q2"), pose_index("payload")
    (2, None)
    """
    m = _POSE.fullmatch(name)
    return int(m.group(1)) if m else None


def parameter_value(name: str, value: Any) -> float:
    """Validate one parameter: a known name and a finite number in its domain.

    Parameters
    ----------
    name
        Parameter name (a key of :data:`PARAMETERS`, or ``q1 ... qN``).
    value
        Its value (a number, or text that :func:`float` reads).

    Returns
    -------
    float

    Raises
    ------
    InvalidInputError
        Unknown name (with the closest valid one), not a number, non-finite or out of domain.

    Examples
    --------
    >>> parameter_value("damping_scale", 0.5)
    0.5
    """
    if name not in PARAMETERS and pose_index(name) is None:
        close = difflib.get_close_matches(name, list(PARAMETERS), n=1, cutoff=0.5)
        hint = (f"; did you mean {close[0]!r}?" if close else
                f"; the parameters are {', '.join(PARAMETERS)} and q1 ... qN (joint angles of a URDF model)")
        raise InvalidInputError(f"unknown case parameter {name!r}{hint}")
    if isinstance(value, bool):
        raise InvalidInputError(f"{name} must be a number; found {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a number; found {value!r}") from None
    if not math.isfinite(v):
        raise InvalidInputError(f"{name} must be finite; found {value!r}")
    domain = PARAMETERS[name][2] if name in PARAMETERS else "finite"
    if domain == "positive" and v <= 0:
        raise InvalidInputError(f"{name} must be positive; found {value!r}")
    if domain == "nonnegative" and v < 0:
        raise InvalidInputError(f"{name} must be >= 0; found {value!r}")
    return v
