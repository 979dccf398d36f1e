"""A robot model with uncertain inertial parameters: a payload at a frame, scaled link inertias.

The sweep (:mod:`admittance.sweep.plant`) puts a robot's design on robots that differ from the
model the way real ones do: a payload held at the tool, link masses and inertias known to some
percent. :func:`perturbed_robot` returns a copy of the pinocchio model with

* every link's spatial inertia (mass, centre of mass unchanged, rotational inertia) multiplied
  by ``inertia_scale``; the armature (reflected rotor inertia) is a separate, known term and
  stays as it is;
* a point mass ``payload`` [kg] at the origin of ``frame``, added to the inertia of the joint
  that carries the frame (``pinocchio.Inertia`` addition: the combined mass, centre of mass and
  rotational inertia of the two bodies). A negative payload is a body lighter than the model.

Linearizing the copy (:func:`~admittance.robots.linearize.linearize`) then gives ``M(q0)`` by
CRBA and the gravity stiffness ``dg/dq(q0)`` and torque ``g(q0)`` of the perturbed robot, all
consistent with one rigid-body model, so a payload changes inertia and gravity together. A point
mass at the frame origin adds ``m Jv' Jv`` to ``M`` and ``-m Jv(q)' g0`` to ``g(q)`` (``Jv`` the
origin's linear Jacobian in world axes, ``g0`` the gravity vector): the test suite checks both
against that formula.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import InvalidInputError
from .model import RobotModel, require_pinocchio

__all__ = ["perturbed_robot", "payload_frame"]


def payload_frame(robot: RobotModel, frame: str | None) -> str:
    """The frame that carries a payload: ``frame``, or the last frame of the chain's last body.

    For joint-space interaction (no frame) the tool is the frame listed last among those
    attached to the last joint (a URDF lists the end effector's links after the wrist's).

    Parameters
    ----------
    robot
        The robot.
    frame
        The interaction frame, or ``None``.
    """
    if frame is not None:
        return frame
    model = robot.model
    last = model.njoints - 1
    attached = [f.name for f in model.frames if int(f.parentJoint) == last]
    return attached[-1] if attached else str(model.names[last])


def perturbed_robot(robot: RobotModel, *, payload: float = 0.0, frame: str | None = None,
                    inertia_scale: float = 1.0) -> RobotModel:
    """A copy of ``robot`` with scaled link inertias and a point-mass payload at ``frame``.

    Parameters
    ----------
    robot
        The nominal robot (not modified).
    payload
        Point mass [kg] at the origin of ``frame``; negative for a lighter body. ``0``: none.
    frame
        The frame carrying the payload (:func:`payload_frame`); needed with a payload.
    inertia_scale
        Factor on every link's mass and rotational inertia (``> 0``).

    Returns
    -------
    RobotModel
        ``robot`` itself when nothing changes (``payload = 0``, ``inertia_scale = 1``), so the
        nominal case reproduces the nominal model exactly.

    Raises
    ------
    InvalidInputError
        A non-positive or non-finite scale, a non-finite payload, an unknown frame, or a
        negative payload larger than the mass of the body that carries it.
    """
    pin = require_pinocchio()
    if not np.isfinite(inertia_scale) or inertia_scale <= 0:
        raise InvalidInputError(f"inertia_scale must be a positive number; found {inertia_scale!r}")
    if not np.isfinite(payload):
        raise InvalidInputError(f"payload must be a finite mass [kg]; found {payload!r}")
    if payload == 0.0 and inertia_scale == 1.0:
        return robot
    model = pin.Model(robot.model)  # a copy: the nominal model is shared by every case
    if inertia_scale != 1.0:
        for i in range(1, model.njoints):
            body = model.inertias[i]
            model.inertias[i] = pin.Inertia(inertia_scale * body.mass, np.array(body.lever),
                                            inertia_scale * np.array(body.inertia))
    if payload != 0.0:
        if frame is None:
            raise InvalidInputError("a payload needs the frame that carries it")
        f = model.frames[robot.frame_id(frame)]
        joint = int(f.parentJoint)
        body = model.inertias[joint]
        if body.mass + payload <= 0:
            raise InvalidInputError(
                f"a payload of {payload:g} kg at {frame} leaves the body of joint {model.names[joint]} "
                f"({body.mass:g} kg) without mass")
        point = pin.Inertia(float(payload), np.array(f.placement.translation), np.zeros((3, 3)))
        model.inertias[joint] = body + point
    return RobotModel(model=model, source=robot.source, locked_joints=robot.locked_joints)
