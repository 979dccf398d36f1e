"""Linearization of a robot's rigid-body dynamics about a pose, for the design.

The robot obeys ``M(q) q'' + C(q, q') q' + g(q) + D q' = tau`` (``D`` the
joint damping, diagonal). About a pose ``q0`` at rest, with ``q = q0 + dq`` and
the gravity torque ``g(q0)`` compensated by a constant feed-forward,

    M(q0) dq'' + D dq' + K dq = u,    K = dg/dq(q0),

to first order: the Coriolis and centrifugal terms are quadratic in ``q'`` and
vanish with their derivatives at zero velocity, and the derivative of
``M(q) q''`` with respect to ``q`` multiplies ``q'' = 0``. ``M(q0)`` comes from
CRBA (``pinocchio.crba``, armature included), ``K`` from pinocchio's analytical
derivatives (``computeGeneralizedGravityDerivatives``; symmetric, the Hessian
of the potential energy), the interaction frame's Jacobian from
``getFrameJacobian`` in ``LOCAL_WORLD_ALIGNED`` coordinates (the frame
origin's linear velocity and the angular velocity, both in world axes), so
that a wrench ``F`` applied at the frame origin, in world axes, acts as the
joint torque ``J(q0)' F``. The test suite checks the whole model against
finite differences of pinocchio's forward dynamics (ABA).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidInputError
from ..limits import PARAMETER_MAX
from .model import RobotModel, require_pinocchio

__all__ = ["Linearization", "linearize", "frame_jacobian", "frame_placement", "pose_error", "POSE_MAX"]

Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class Linearization:
    """The linear model of a robot about a pose (matrices only: the rest of the package sees these).

    Attributes
    ----------
    joint_names
        Joint names, in the order of ``q``.
    pose : (k,) array
        The design pose ``q0`` [rad or m].
    inertia : (k, k) array
        ``M(q0)`` (CRBA, armature included).
    damping : (k, k) array
        Joint damping ``D`` (diagonal).
    stiffness : (k, k) array
        Gravity stiffness ``K = dg/dq(q0)`` (symmetric; negative eigenvalues where
        gravity destabilizes the pose).
    gravity_torque : (k,) array
        ``g(q0)``, compensated by a constant feed-forward.
    effort_limit : (k,) array
        URDF effort limits.
    frame
        The interaction frame, or ``None`` for joint-space interaction.
    jacobian : (6, k) array or None
        The frame's Jacobian ``J(q0)`` (LOCAL_WORLD_ALIGNED: ``[v; omega]`` in world axes).
    frame_position : (3,) array or None
        The frame origin's position at ``q0`` [m].
    """

    joint_names: tuple[str, ...]
    pose: Matrix
    inertia: Matrix
    damping: Matrix
    stiffness: Matrix
    gravity_torque: Matrix
    effort_limit: Matrix
    frame: str | None = None
    jacobian: Matrix | None = None
    frame_position: Matrix | None = None

    @property
    def k(self) -> int:
        """Number of joints."""
        return len(self.joint_names)


#: Largest pose entry [rad or m] of a joint whose URDF gives no position limits (``lower = upper``): 100 rad
#: is 16 turns, 100 m beyond any arm; a larger entry is a typing error, not a pose.
POSE_MAX = 100.0


def pose_error(robot: RobotModel, index: int, value: float, name: str) -> str | None:
    """Why ``value`` cannot be the position of joint ``index``, or ``None`` if it can.

    A position must lie within the joint's URDF limits (``<limit lower upper>``); a joint without
    them (both zero) takes magnitudes up to :data:`POSE_MAX`.

    Parameters
    ----------
    robot
        The robot.
    index
        The joint's index in ``q`` (0-based).
    value
        The position [rad or m].
    name
        How the value is named in the message (``"plant.pose[1]"``, ``"q2"``).

    Returns
    -------
    str or None
    """
    joint = robot.joint_names[index]
    lo = float(robot.model.lowerPositionLimit[index])
    hi = float(robot.model.upperPositionLimit[index])
    if not math.isfinite(value):
        return f"{name} ({joint}) must be finite; found {value!r}"
    if lo < hi and math.isfinite(lo) and math.isfinite(hi) and max(abs(lo), abs(hi)) < 1e300:
        if not lo <= value <= hi:
            return (f"{name} = {value:g} is outside the URDF limits of joint {joint}, [{lo:g}, {hi:g}]; "
                    "give a pose the robot can take")
        return None
    if abs(value) > POSE_MAX:
        return (f"{name} = {value:g} for joint {joint} (no URDF limits) is beyond {POSE_MAX:g} rad or m; "
                "give a pose the robot can take")
    return None


def _pose(robot: RobotModel, pose: ArrayLike) -> Matrix:
    q = np.atleast_1d(np.asarray(pose, dtype=float))
    k = robot.nv
    if q.ndim != 1 or q.size != k:
        raise InvalidInputError(
            f"plant.pose must list {k} joint positions ({', '.join(robot.joint_names)}); found {q.size}")
    if not np.all(np.isfinite(q)):
        raise InvalidInputError(f"plant.pose must be finite; found {q.tolist()}")
    for i, v in enumerate(q):
        why = pose_error(robot, i, float(v), f"plant.pose[{i}]")
        if why is not None:
            raise InvalidInputError(why)
    return q


def frame_jacobian(robot: RobotModel, data: object, q: Matrix, frame_id: int) -> Matrix:
    """The frame's Jacobian ``(6, k)`` at ``q`` in LOCAL_WORLD_ALIGNED coordinates.

    Parameters
    ----------
    robot
        The robot.
    data
        A ``pinocchio.Data`` of its model (overwritten).
    q
        Joint positions.
    frame_id
        :meth:`RobotModel.frame_id` of the frame.

    Returns
    -------
    (6, k) array
    """
    pin = require_pinocchio()
    return np.array(pin.computeFrameJacobian(robot.model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED))


def frame_placement(robot: RobotModel, data: object, q: Matrix, frame_id: int) -> tuple[Matrix, Matrix]:
    """The frame's position ``(3,)`` and rotation ``(3, 3)`` in the world at ``q``.

    Parameters
    ----------
    robot
        The robot.
    data
        A ``pinocchio.Data`` of its model (overwritten).
    q
        Joint positions.
    frame_id
        :meth:`RobotModel.frame_id` of the frame.

    Returns
    -------
    tuple of arrays
    """
    pin = require_pinocchio()
    pin.framesForwardKinematics(robot.model, data, q)
    oMf = data.oMf[frame_id]
    return np.array(oMf.translation), np.array(oMf.rotation)


def linearize(
    robot: RobotModel,
    pose: ArrayLike,
    *,
    frame: str | None = None,
    joint_damping: ArrayLike | None = None,
) -> Linearization:
    """Linearize the robot about a pose at rest.

    Parameters
    ----------
    robot
        From :func:`~admittance.robots.model.load_robot`.
    pose
        Joint positions ``q0`` (one per joint) [rad or m].
    frame
        The interaction (force-sensor) frame; ``None`` for joint-space interaction.
    joint_damping
        Viscous damping per joint (a number or one per joint) [N·m·s/rad];
        default the URDF's ``<dynamics damping>``.

    Returns
    -------
    Linearization

    Raises
    ------
    InvalidInputError
        Wrong pose length, unknown frame, negative damping, or a mass matrix
        that is not positive definite (a link without inertia).
    """
    pin = require_pinocchio()
    q0 = _pose(robot, pose)
    k = robot.nv
    model = robot.model
    data = model.createData()
    M = np.array(pin.crba(model, data, q0))
    M = np.triu(M) + np.triu(M, 1).T  # CRBA fills the upper triangle
    eig = np.linalg.eigvalsh(M)
    if eig.min() <= 0:
        raise InvalidInputError(
            f"the mass matrix M(q0) is not positive definite (smallest eigenvalue {eig.min():.3g}): a joint moves "
            "no inertia; check the URDF's <inertial> blocks or add plant.rotor_inertia")
    if eig.min() <= 1e-12 * max(1.0, eig.max()):
        raise InvalidInputError(
            f"the mass matrix M(q0) is too ill-conditioned to design with (eigenvalues from {eig.min():.3g} to "
            f"{eig.max():.3g}, a ratio above 1e12): a joint moves almost no inertia next to another's; check the "
            "URDF's <inertial> blocks, plant.rotor_inertia and plant.gear_ratio")
    K = np.array(pin.computeGeneralizedGravityDerivatives(model, data, q0))
    K = (K + K.T) / 2  # exactly symmetric in exact arithmetic (a Hessian); remove rounding
    g = np.array(pin.computeGeneralizedGravity(model, data, q0))
    if joint_damping is None:
        damp = robot.urdf_damping
    else:
        arr = np.atleast_1d(np.asarray(joint_damping, dtype=float))
        if arr.ndim != 1 or arr.size not in (1, k) or not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"plant.joint_damping must be a number or a list of {k} finite numbers; found {arr.tolist()}")
        damp = np.broadcast_to(arr, (k,)).astype(float)
    if np.any(damp < 0):
        raise InvalidInputError(f"plant.joint_damping must be >= 0; found {damp.tolist()}")
    for i, d in enumerate(damp):
        if d > PARAMETER_MAX:
            origin = "plant.joint_damping" if joint_damping is not None else "the URDF's <dynamics damping>"
            raise InvalidInputError(
                f"{origin} of joint {robot.joint_names[i]} = {d:.6g} N·m·s/rad (or N·s/m) is outside the accepted "
                f"range (at most {PARAMETER_MAX:.0e}, SI units): such damping locks the joint, and the design's "
                "matrices would span more decades than double precision resolves; give the joint's real damping")
    J = pos = None
    if frame is not None:
        fid = robot.frame_id(frame)
        J = frame_jacobian(robot, data, q0, fid)
        pos, _ = frame_placement(robot, data, q0, fid)
    return Linearization(
        joint_names=tuple(robot.joint_names), pose=q0, inertia=M, damping=np.diag(damp), stiffness=K,
        gravity_torque=g, effort_limit=robot.effort_limit, frame=frame, jacobian=J, frame_position=pos,
    )
