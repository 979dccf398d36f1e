"""Robots from URDF files: loading, linearization, nonlinear simulation (issue 13).

pinocchio (the optional extra ``pip install "admittance[robots]"``) is imported
only inside this subpackage, and only when a function needs it; everything it
hands to the rest of the package is plain matrices.

* :mod:`~admittance.robots.model` — load a URDF (by path or by name:
  the shipped ``planar_arm`` or example-robot-data's ``panda``, ``ur5``, ...),
  lock joints, add rotor inertia;
* :mod:`~admittance.robots.linearize` — ``M(q0)``, the gravity stiffness
  ``dg/dq(q0)``, ``g(q0)`` and the frame Jacobian about a pose;
* :mod:`~admittance.robots.perturb` — the robot with a payload at a frame and scaled link
  inertias (the sweep's uncertain parameters);
* :mod:`~admittance.robots.problem` — the design problem of a URDF robot,
  joint-space or Cartesian at a frame (:func:`~admittance.taskspace.cartesian_problem`);
* :mod:`~admittance.robots.simulate` — the sampled controller against
  pinocchio's forward dynamics (ABA);
* :mod:`~admittance.config.robot` (the configuration), :mod:`~admittance.robots.cli` — the
  ``model = "urdf"`` configuration and the ``simulate`` / ``plot`` commands for robots.
"""

from __future__ import annotations

from .linearize import Linearization, frame_jacobian, frame_placement, linearize
from .model import SHIPPED_ROBOTS, RobotModel, available_robots, load_robot, require_pinocchio, robot_urdf
from .perturb import payload_frame, perturbed_robot

__all__ = [
    "RobotModel", "load_robot", "robot_urdf", "available_robots", "require_pinocchio", "SHIPPED_ROBOTS",
    "Linearization", "linearize", "frame_jacobian", "frame_placement", "perturbed_robot", "payload_frame",
]
