"""The ``model = "urdf"`` configuration: a robot from a URDF file, linearized about a pose.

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

from ..exceptions import ConfigError, InvalidInputError
from ..problem import AdmittanceProblem

__all__ = ["URDF_KEYS", "urdf_problem_from_config", "robot_scenario_from_config"]

_SCENARIO = {"rate", "force_amplitude", "force_frequency", "push_duration", "payload", "hold", "duration", "noise",
             "seed", "substeps"}
#: The sections and keys of a ``model = "urdf"`` configuration.
URDF_KEYS = {
    "plant": {"model", "urdf", "robot", "pose", "locked_joints", "joint_damping", "rotor_inertia", "gear_ratio",
              "noise", "frame", "axes"},
    "desired": {"inertia", "damping", "stiffness"},
    "weights": {"position", "velocity", "effort", "null_position", "null_velocity", "effort_reference"},
    "robust": {"gamma", "gamma_margin"},
    "feedforward": {"method"},
    "scenario": _SCENARIO,
}


def _numbers(key: str, value: Any) -> Any:
    """A number, a list of numbers or a matrix (list of rows), validated."""
    from ..config import _matrix, _number

    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        return _matrix(key, value)
    if isinstance(value, list):
        if not value:
            raise ConfigError(f"{key} is an empty list", key)
        return [_number(f"{key}[{i}]", v) for i, v in enumerate(value)]
    return _number(key, value)


def _strings(key: str, value: Any) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{key} must be a list of names, e.g. [\"x\", \"y\"]; found {value!r}", key)
    return list(value)


def urdf_problem_from_config(data: dict[str, Any], source: str, gamma: float | str | None) -> AdmittanceProblem:
    """Build the problem of a validated-keys ``model = "urdf"`` configuration.

    Parameters
    ----------
    data
        The parsed TOML (sections and keys already checked against :data:`URDF_KEYS`).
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
    from .problem import urdf_problem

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
    pose = _numbers("plant.pose", plant["pose"])
    if not isinstance(pose, list):
        pose = [pose]
    frame = plant.get("frame")
    if frame is not None and not isinstance(frame, str):
        raise ConfigError(f"plant.frame must be a frame name; found {frame!r}", "plant.frame")
    axes = _strings("plant.axes", plant["axes"]) if "axes" in plant else None
    locked = _strings("plant.locked_joints", plant["locked_joints"]) if "locked_joints" in plant else ()
    kwargs: dict[str, Any] = {}
    for key in ("joint_damping", "rotor_inertia", "gear_ratio", "noise"):
        if key in plant:
            kwargs[key] = _numbers(f"plant.{key}", plant[key])
    for key in ("inertia", "damping", "stiffness"):
        if key not in desired:
            raise ConfigError(f"missing key desired.{key}", f"desired.{key}")
        kwargs[f"desired_{key}"] = _numbers(f"desired.{key}", desired[key])
    for key in ("position", "velocity", "effort", "null_position", "null_velocity"):
        if key in weights:
            kwargs[f"{key}_weight"] = _numbers(f"weights.{key}", weights[key])
    if "effort_reference" in weights:
        from ..config import _effort_reference

        kwargs["effort_reference"] = _effort_reference(data)
    try:
        return urdf_problem(urdf=urdf, robot=robot, pose=pose, frame=frame, axes=axes, locked_joints=locked,
                            gamma="optimal" if gamma is None else gamma, **kwargs)
    except ConfigError:
        raise
    except InvalidInputError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def robot_scenario_from_config(body: dict[str, Any]) -> Any:
    """The :class:`~admittance.robots.simulate.RobotScenario` of a ``[scenario]`` table.

    Parameters
    ----------
    body
        The table (keys already checked).

    Returns
    -------
    RobotScenario
    """
    from ..config import _number
    from .simulate import RobotScenario

    values: dict[str, Any] = {}
    for key, raw in body.items():
        name = f"scenario.{key}"
        if key in ("seed", "substeps"):
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise ConfigError(f"{name} must be an integer; found {raw!r}", name)
            values[key] = raw
        else:
            values[key] = _number(name, raw)
    try:
        return RobotScenario(**values)
    except InvalidInputError as exc:
        raise ConfigError(str(exc), "scenario") from None
