"""Units of a robot's signals: per Cartesian axis and per joint (one table for export, CSV and figures).

A translation axis (``x``, ``y``, ``z``) moves in m at m/s under a force in N; a rotation axis
(``rx``, ``ry``, ``rz``) in rad at rad/s under a moment in N·m; a revolute joint in rad under
N·m, a prismatic one in m under N. An admittance is a velocity per force: m/s per N,
rad/s per N·m.
"""

from __future__ import annotations

from typing import Any

__all__ = ["AXIS_UNITS", "axis_units", "joint_units", "admittance_unit"]

#: Units of the selectable Cartesian axes: (force, position, velocity).
AXIS_UNITS = {"x": ("N", "m", "m/s"), "y": ("N", "m", "m/s"), "z": ("N", "m", "m/s"),
              "rx": ("N·m", "rad", "rad/s"), "ry": ("N·m", "rad", "rad/s"), "rz": ("N·m", "rad", "rad/s")}


def axis_units(axis: str) -> tuple[str, str, str]:
    """``(force, position, velocity)`` units of a Cartesian axis.

    Parameters
    ----------
    axis
        ``"x"``, ``"y"``, ``"z"``, ``"rx"``, ``"ry"`` or ``"rz"``.

    Returns
    -------
    tuple of str
    """
    return AXIS_UNITS[axis]


def joint_units(model: Any | None, k: int) -> list[tuple[str, str]]:
    """``(position, effort)`` unit of each joint: ``("m", "N")`` for a prismatic joint, else ``("rad", "N·m")``.

    Parameters
    ----------
    model
        A pinocchio model, or ``None`` (a joint model of the paper's kind: revolute joints).
    k
        Number of joints (used when ``model`` is ``None``).

    Returns
    -------
    list of (str, str)
    """
    if model is None:
        return [("rad", "N·m")] * k
    kinds = [str(model.joints[i].shortname()) for i in range(1, model.njoints)]
    return [("m", "N") if ("Prismatic" in kd or kd.startswith("JointModelP")) else ("rad", "N·m") for kd in kinds]


def admittance_unit(force: str, velocity: str) -> str:
    """The unit of a velocity per force, ``"m/s per N"``; ``""`` if either is unknown.

    Parameters
    ----------
    force, velocity
        The units (``""``: unknown).

    Returns
    -------
    str
    """
    return f"{velocity} per {force}" if force and velocity else ""
