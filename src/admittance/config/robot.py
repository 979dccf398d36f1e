"""The ``model = "urdf"`` configuration: a robot from a URDF file, linearized about a pose.

The keys are :data:`~admittance.config.keys.URDF_KEYS`; the ``[scenario]`` table is read by
:func:`~admittance.config.scenario.scenario_from_table`.

::

    [plant]
    model = "urdf"
    robot = "panda"            # a name (the shipped "planar_arm", example-robot-data's "panda", "ur5", ...)
    # urdf = "arm.urdf"        # or a file, relative to the configuration file
    pose = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]   # design pose [rad], one per joint
    locked_joints = ["panda_finger_joint1", "panda_finger_joint2"]   # optional, held at neutral
    joint_damping = 0.5        # optional [N·m·s/rad], number or per joint; default the URDF's
    rotor_inertia = [...]      # optional [kg·m²] per joint, reflected as rotor_inertia·gear_ratio²
    gear_ratio = [...]         # optional, with rotor_inertia
    noise = 0.001              # joint-encoder noise scale [rad] (default 0.001)
    frame = "panda_hand"       # optional: Cartesian admittance at this frame (else joint space)
    axes = ["x", "y", "z"]     # with frame: any subset of x, y, z, rx, ry, rz (default x, y, z)

    [desired]                  # per axis (or per joint): a number, a list or a matrix
    inertia = 2.0              # mass [kg] on translations, inertia [kg·m²] on rotations
    damping = 20.0             # [N·s/m]
    stiffness = [50.0, 50.0, 200.0]   # [N/m]

    [weights]                  # all optional
    position = 1000.0          # [1/m]  frame displacement error
    velocity = 10.0            # [s/m]  twist error
    effort = 1.0               # [1/(N·m)] joint torque
    null_position = 100.0      # [1/rad] null-space displacement (redundant arms)
    null_velocity = 10.0       # [s/rad] null-space velocity
    effort_reference = "auto"  # "holding" (default with a free-drive axis) or "absolute"

    [feedforward]
    method = "auto"            # or "kyp", "cutting-plane"

    [robust]
    gamma = "optimal"          # default "optimal" for robots
    gamma_margin = 0.01

    [scenario]                 # admittance simulate (RobotScenario); all optional
    rate = 1000.0
    force_amplitude = 10.0     # [N] push along each selected axis in turn
    force_frequency = 0.5      # [Hz]
    push_duration = 4.0        # [s] per axis
    payload = 1.0              # [kg] hung at the frame after the pushes (unmeasured)
    hold = 4.0                 # [s] simulated with the payload
    noise = 0.0                # encoder noise std [rad]
    seed = 0
    substeps = 1               # Runge-Kutta steps per sample
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..exceptions import ConfigError
from ..problem import AdmittanceProblem
from .keys import EFFORT_REFERENCES
from .values import choice, keyed, numbers, strings

__all__ = ["urdf_problem_from_config"]


def urdf_problem_from_config(data: dict[str, Any], source: str, gamma: float | str | None) -> AdmittanceProblem:
    """Build the problem of a validated-keys ``model = "urdf"`` configuration.

    Parameters
    ----------
    data
        The parsed TOML (sections and keys already checked against
        :data:`~admittance.config.keys.URDF_KEYS`).
    source
        The configuration's file name (relative URDF paths are resolved against its directory).
    gamma
        ``robust.gamma`` when given, else ``None`` (then ``"optimal"``).

    Returns
    -------
    AdmittanceProblem

    Raises
    ------
    ConfigError
        A missing or malformed key; any error of the robot, named with the file.
    MissingExtraError
        pinocchio is not installed.
    """
    from ..robots.problem import urdf_problem

    plant, desired, weights = data.get("plant", {}), data.get("desired", {}), data.get("weights", {})
    if ("urdf" in plant) == ("robot" in plant):
        raise ConfigError("plant: give the robot as exactly one of urdf = PATH and robot = NAME", "plant.urdf")
    urdf = None
    if "urdf" in plant:
        if not isinstance(plant["urdf"], str):
            raise ConfigError(f"plant.urdf must be a file path; found {plant['urdf']!r}", "plant.urdf")
        urdf = Path(plant["urdf"]).expanduser()
        base = Path(source).parent if Path(source).is_file() else Path(".")
        if not urdf.is_absolute():
            urdf = base / urdf
    robot = plant.get("robot")
    if robot is not None and not isinstance(robot, str):
        raise ConfigError(f"plant.robot must be a name; found {robot!r}", "plant.robot")
    if "pose" not in plant:
        raise ConfigError("missing key plant.pose (the design pose, one joint position per joint [rad])", "plant.pose")
    pose = numbers("plant.pose", plant["pose"])
    if not isinstance(pose, list):
        pose = [pose]
    frame = plant.get("frame")
    if frame is not None and not isinstance(frame, str):
        raise ConfigError(f"plant.frame must be a frame name; found {frame!r}", "plant.frame")
    axes = strings("plant.axes", plant["axes"]) if "axes" in plant else None
    locked = strings("plant.locked_joints", plant["locked_joints"]) if "locked_joints" in plant else ()
    kwargs: dict[str, Any] = {}
    for key in ("joint_damping", "rotor_inertia", "gear_ratio", "noise"):
        if key in plant:
            kwargs[key] = numbers(f"plant.{key}", plant[key])
    for key in ("inertia", "damping", "stiffness"):
        if key not in desired:
            raise ConfigError(f"missing key desired.{key}", f"desired.{key}")
        kwargs[f"desired_{key}"] = numbers(f"desired.{key}", desired[key])
    for key in ("position", "velocity", "effort", "null_position", "null_velocity"):
        if key in weights:
            kwargs[f"{key}_weight"] = numbers(f"weights.{key}", weights[key])
    if "effort_reference" in weights:
        kwargs["effort_reference"] = choice("weights.effort_reference", weights["effort_reference"], EFFORT_REFERENCES)
    with keyed(None, f"{source}: "):
        return urdf_problem(urdf=urdf, robot=robot, pose=pose, frame=frame, axes=axes, locked_joints=locked,
                            gamma="optimal" if gamma is None else gamma, **kwargs)

