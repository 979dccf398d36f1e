"""The design problem of a URDF robot: joint-space, or Cartesian at a frame.

:func:`urdf_problem` loads and linearizes the robot
(:mod:`~admittance.robots.model`, :mod:`~admittance.robots.linearize`) and hands
the matrices to the builders that know nothing of pinocchio:
:func:`~admittance.builders.joints_problem` for a joint-space admittance
(``w2`` the joint torques, the desired model per joint) or
:func:`~admittance.taskspace.cartesian_problem` for a Cartesian admittance at
``frame`` (``w2`` the wrench on the selected axes). The problem's
``metadata["robot"]`` keeps the :class:`RobotSetup` for the nonlinear
simulation (:mod:`~admittance.robots.simulate`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..builders import joints_problem
from ..defaults import DEFAULT_EFFORT_WEIGHT, DEFAULT_GAMMA, DEFAULT_POSITION_WEIGHT, DEFAULT_VELOCITY_WEIGHT
from ..exceptions import InvalidInputError
from ..problem import AdmittanceProblem
from .linearize import Linearization, linearize
from .model import RobotModel, load_robot

__all__ = ["RobotSetup", "urdf_problem", "robot_setup", "robot_summary"]

Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class RobotSetup:
    """What the nonlinear simulation needs to rebuild the robot of a problem.

    Attributes
    ----------
    robot
        The loaded model.
    linearization
        The linear model about the pose the design used.
    axes
        Selected Cartesian axes at the frame, or ``None`` for joint-space interaction.
    """

    robot: RobotModel
    linearization: Linearization
    axes: tuple[str, ...] | None = None

    @property
    def cartesian(self) -> bool:
        """Whether the interaction is a wrench at a frame (else joint torques)."""
        return self.axes is not None


def robot_setup(problem: AdmittanceProblem) -> RobotSetup:
    """The :class:`RobotSetup` of a URDF problem; a clear error for any other problem.

    Parameters
    ----------
    problem
        A problem built by :func:`urdf_problem`.

    Returns
    -------
    RobotSetup
    """
    setup = problem.metadata.get("robot")
    if not isinstance(setup, RobotSetup):
        raise InvalidInputError("this problem has no robot model (it was not built from a URDF, model = \"urdf\")")
    return setup


def urdf_problem(
    *,
    urdf: str | Path | None = None,
    robot: str | None = None,
    pose: ArrayLike,
    desired_inertia: ArrayLike,
    desired_damping: ArrayLike,
    desired_stiffness: ArrayLike,
    frame: str | None = None,
    axes: Sequence[str] | None = None,
    locked_joints: Sequence[str] = (),
    joint_damping: ArrayLike | None = None,
    rotor_inertia: ArrayLike | None = None,
    gear_ratio: ArrayLike | None = None,
    noise: ArrayLike = 0.001,
    position_weight: ArrayLike = DEFAULT_POSITION_WEIGHT,
    velocity_weight: ArrayLike = DEFAULT_VELOCITY_WEIGHT,
    effort_weight: ArrayLike = DEFAULT_EFFORT_WEIGHT,
    null_position_weight: ArrayLike = 100.0,
    null_velocity_weight: ArrayLike = 10.0,
    effort_reference: str = "auto",
    gamma: float | str = DEFAULT_GAMMA,
    description: str = "",
    robot_model: RobotModel | None = None,
) -> AdmittanceProblem:
    """Design problem of a URDF robot linearized about ``pose``.

    Parameters
    ----------
    urdf, robot
        The robot file, or its name (:func:`~admittance.robots.model.robot_urdf`); exactly one.
    pose
        Joint positions of the design pose [rad or m], one per (unlocked) joint.
    desired_inertia, desired_damping, desired_stiffness
        The desired model per axis (Cartesian) or per joint (joint space): a
        number, a list, or a matrix.
    frame
        Interaction (force-sensor) frame; ``None`` for joint-space interaction.
    axes
        Selected Cartesian axes (default ``["x", "y", "z"]``); only with ``frame``.
    locked_joints
        As in :func:`~admittance.robots.model.load_robot`.
    joint_damping
        Viscous joint damping (default the URDF's ``<dynamics damping>``).
    rotor_inertia, gear_ratio
        As in :func:`~admittance.robots.model.load_robot`.
    noise
        Joint-encoder noise scale [rad], a number or one per joint.
    position_weight, velocity_weight, effort_weight, null_position_weight, null_velocity_weight
        Weights of ``z1`` (:func:`~admittance.taskspace.cartesian_problem`;
        the null-space weights only for a Cartesian admittance).
    effort_reference
        ``"auto"``, ``"absolute"`` or ``"holding"``: the effort row of ``z1``, absolute or
        relative to the torque that holds the desired pose (needed for free-drive axes);
        see :func:`~admittance.taskspace.cartesian_problem`.
    gamma
        H-infinity bound of the robustification, or ``"optimal"``.
    description
        Free text for reports.
    robot_model
        The robot already loaded from ``urdf``/``robot`` with these ``locked_joints`` and rotor
        data, possibly with changed inertias (:func:`~admittance.robots.perturb.perturbed_robot`);
        used instead of loading the file again. Not kept in ``metadata["urdf_build"]``.

    Returns
    -------
    AdmittanceProblem
        With ``metadata["robot"]`` a :class:`RobotSetup`,
        ``metadata["gravity_torque"]`` the compensated ``g(q0)`` and
        ``metadata["urdf_build"]`` the arguments of this call (``urdf_problem(**build)``
        rebuilds the problem; :class:`~admittance.sweep.plant.PlantFamily` varies its ``pose``).
    """
    from ..taskspace import cartesian_problem, mechanical_matrix

    build = dict(locals())  # every argument: a sweep rebuilds the problem at another pose with them
    build.pop("cartesian_problem")
    build.pop("mechanical_matrix")
    build.pop("robot_model")
    model = robot_model if robot_model is not None else load_robot(
        urdf, robot, locked_joints=locked_joints, rotor_inertia=rotor_inertia, gear_ratio=gear_ratio)
    if frame is None and axes is not None:
        raise InvalidInputError("plant.axes needs plant.frame (the frame whose motion the axes describe)")
    lin = linearize(model, pose, frame=frame, joint_damping=joint_damping)
    k = lin.k
    name = robot or Path(str(urdf)).name
    if frame is None:
        problem = joints_problem(
            inertia=lin.inertia, damping=lin.damping, stiffness=lin.stiffness,
            desired_inertia=mechanical_matrix("desired.inertia", desired_inertia, k, positive=True),
            desired_damping=mechanical_matrix("desired.damping", desired_damping, k, positive=False),
            desired_stiffness=mechanical_matrix("desired.stiffness", desired_stiffness, k, positive=False),
            noise=noise, position_weight=position_weight, velocity_weight=velocity_weight,
            effort_weight=effort_weight, effort_reference=effort_reference, gamma=gamma,
            description=description or f"{name}: joint-space admittance, {k} joints")
        sel = None
    else:
        sel = tuple(axes) if axes is not None else ("x", "y", "z")
        problem = cartesian_problem(
            lin.inertia, lin.damping, lin.stiffness, lin.jacobian, sel,
            desired_inertia, desired_damping, desired_stiffness, noise=noise,
            position_weight=position_weight, velocity_weight=velocity_weight, effort_weight=effort_weight,
            null_position_weight=null_position_weight, null_velocity_weight=null_velocity_weight,
            effort_reference=effort_reference, gamma=gamma,
            description=description or f"{name}: Cartesian admittance at {frame} on {', '.join(sel)}, {k} joints")
    problem.metadata["robot"] = RobotSetup(robot=model, linearization=lin, axes=sel)
    problem.metadata["gravity_torque"] = lin.gravity_torque
    problem.metadata["urdf_build"] = build
    return problem


def robot_summary(problem: AdmittanceProblem) -> dict[str, object] | None:
    """The robot's part of the design report (``None`` for a problem without a robot).

    Parameters
    ----------
    problem
        Any problem.

    Returns
    -------
    dict or None
        ``source``, ``joints``, ``locked_joints``, ``pose``, ``gravity_torque``
        (``g(q0)``, compensated by a constant feed-forward), ``effort_limit``,
        ``frame``, ``axes``, ``frame_position`` and the linearization matrices
        ``inertia``, ``damping``, ``stiffness``, ``jacobian``.
    """
    setup = problem.metadata.get("robot")
    if not isinstance(setup, RobotSetup):
        return None
    lin = setup.linearization

    def lst(a: Matrix | None) -> object:
        return None if a is None else np.asarray(a, dtype=float).tolist()

    return {
        "source": str(setup.robot.source), "joints": list(lin.joint_names),
        "locked_joints": list(setup.robot.locked_joints), "pose": lst(lin.pose),
        "gravity_torque": lst(lin.gravity_torque), "effort_limit": lst(lin.effort_limit),
        "frame": lin.frame, "axes": None if setup.axes is None else list(setup.axes),
        "frame_position": lst(lin.frame_position), "inertia": lst(lin.inertia), "damping": lst(lin.damping),
        "stiffness": lst(lin.stiffness), "jacobian": lst(lin.jacobian),
    }
