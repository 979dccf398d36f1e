"""Robot models from URDF files, through pinocchio (the only module that imports it).

pinocchio (PyPI ``pin``) and example-robot-data are an optional extra,
``pip install "admittance[robots]"``; without them every entry point here
raises :class:`~admittance.exceptions.MissingExtraError` naming the extra.

A robot is found by a file (``urdf = PATH``) or by name (``robot = "panda"``):
the shipped ``planar_arm`` (package data, so the tests need no large file) or
any URDF of example-robot-data, which installs its files under its bundled
prefix ``cmeel.prefix/share/example-robot-data/robots/<name>_description/urdf/``
without a loader module; the files are located through the distribution's
record (:func:`importlib.metadata.distribution`). Only the kinematic and
inertial description is read (no meshes).

Joints listed in ``locked_joints`` (gripper fingers, say) are removed with
``pinocchio.buildReducedModel`` at their neutral position. Rotor inertias
reflected through gear ratios, ``rotor_inertia * gear_ratio**2``, are added to
the model's armature, which pinocchio's CRBA and ABA both include.
"""

from __future__ import annotations

import difflib
import math
import os
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from types import ModuleType
from typing import Any, Iterator, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidInputError, MissingExtraError
from ..limits import PARAMETER_MAX

__all__ = ["RobotModel", "load_robot", "robot_urdf", "available_robots", "require_pinocchio", "check_urdf",
           "SHIPPED_ROBOTS"]

Vector = NDArray[np.float64]

#: Robots shipped in the package data (name -> file under ``admittance/data``).
SHIPPED_ROBOTS = {"planar_arm": "planar_arm.urdf"}
#: Names that example-robot-data spells with a suffix (``ur5`` is ``ur5_robot.urdf``).
_SUFFIXES = ("", "_robot", "7")
_EXTRA = 'pip install "admittance[robots]"'


def require_pinocchio() -> ModuleType:
    """The pinocchio module, or an error naming the extra that installs it.

    Raises
    ------
    MissingExtraError
        pinocchio is not importable.
    """
    try:
        import pinocchio
    except ImportError as exc:
        raise MissingExtraError(
            f"robot models (model = \"urdf\") need pinocchio, which is not installed ({exc}); "
            f"install the robots extra: {_EXTRA}", "robots") from None
    return pinocchio


@lru_cache(maxsize=1)
def _erd_urdfs() -> dict[str, Path]:
    """Every URDF of example-robot-data by file stem (empty when the package is missing)."""
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return {}
    root = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not root.is_dir():
        return {}
    found: dict[str, Path] = {}
    for path in sorted(root.glob("*/**/*.urdf")):
        found.setdefault(path.stem, path)
    return found


def available_robots() -> list[str]:
    """Names accepted by :func:`robot_urdf`: the shipped robots and every example-robot-data URDF."""
    return sorted(set(SHIPPED_ROBOTS) | set(_erd_urdfs()))


def robot_urdf(name: str) -> Path:
    """The URDF file of a robot given by name.

    Parameters
    ----------
    name
        ``"planar_arm"`` (shipped), or an example-robot-data file name without
        ``.urdf`` (``"panda"``, ``"ur5"`` for ``ur5_robot``, ``"xarm"`` for ``xarm7``, ...).

    Returns
    -------
    Path

    Raises
    ------
    InvalidInputError
        Unknown name (with the closest known one).
    MissingExtraError
        The name is not shipped and example-robot-data is not installed.

    Examples
    --------
    >>> robot_urdf("planar_arm").name
    'planar_arm.urdf'
    """
    if name in SHIPPED_ROBOTS:
        return Path(str(resources.files("admittance").joinpath("data", SHIPPED_ROBOTS[name])))
    urdfs = _erd_urdfs()
    if not urdfs:
        raise MissingExtraError(
            f"robot {name!r} is looked up in example-robot-data, which is not installed; install the robots "
            f"extra ({_EXTRA}) or give the file with urdf = PATH", "robots")
    for suffix in _SUFFIXES:
        if name + suffix in urdfs:
            return urdfs[name + suffix]
    close = difflib.get_close_matches(name, available_robots(), n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    raise InvalidInputError(f"no robot named {name!r} in the shipped robots or example-robot-data{hint}")


@dataclass(frozen=True)
class RobotModel:
    """A loaded robot: the pinocchio model with locked joints removed and armature set.

    Attributes
    ----------
    model
        The (reduced) ``pinocchio.Model``.
    source
        The URDF file it was read from.
    locked_joints
        Names of the joints removed (held at their neutral position).
    """

    model: Any
    source: Path
    locked_joints: tuple[str, ...] = ()

    @property
    def nv(self) -> int:
        """Number of joints (degrees of freedom) left."""
        return int(self.model.nv)

    @property
    def joint_names(self) -> list[str]:
        """Names of the joints, in the order of ``q``."""
        return [str(n) for n in list(self.model.names)[1:]]

    @property
    def effort_limit(self) -> Vector:
        """The URDF ``<limit effort>`` of each joint [N·m or N]."""
        return np.array(self.model.effortLimit, dtype=float)

    @property
    def urdf_damping(self) -> Vector:
        """The URDF ``<dynamics damping>`` of each joint [N·m·s/rad or N·s/m]."""
        return np.array(self.model.damping, dtype=float)

    def frame_id(self, frame: str) -> int:
        """Index of a frame by name; an error with the closest names if there is none.

        Parameters
        ----------
        frame
            A link, joint or fixed frame of the URDF.

        Returns
        -------
        int
        """
        names = [f.name for f in self.model.frames]
        if frame not in names:
            close = difflib.get_close_matches(frame, names, n=3, cutoff=0.4)
            hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else f"; frames: {', '.join(names)}"
            raise InvalidInputError(f"plant.frame: the robot has no frame {frame!r}{hint}")
        return int(self.model.getFrameId(frame))


def _per_joint(name: str, value: ArrayLike, k: int, *, positive: bool = False) -> Vector:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or arr.size not in (1, k):
        raise InvalidInputError(f"{name} must be a number or a list of {k} numbers (one per joint); found {arr.size}")
    arr = np.broadcast_to(arr, (k,)).astype(float)
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite; found {arr.tolist()}")
    if positive and np.any(arr <= 0):
        raise InvalidInputError(f"{name} must be positive; found {arr.tolist()}")
    if not positive and np.any(arr < 0):
        raise InvalidInputError(f"{name} must be >= 0; found {arr.tolist()}")
    return arr


@contextmanager
def _stderr_captured() -> Iterator[list[str]]:
    """Send file descriptor 2 to a temporary file inside the block; the list gets what was written there.

    urdfdom (pinocchio's URDF parser, C++) prints its diagnostics on the process's stderr, not into
    the exception; they would come before the program's one ``error:`` line. The text is kept for
    the message instead.
    """
    got: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no usable fd 2 (an embedded interpreter): leave it
        yield got
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield got
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            got.append(tmp.read().decode("utf-8", "replace"))


def _parser_message(captured: list[str]) -> str:
    """The parser's own words from captured stderr, on one line (its source locations left out)."""
    text = "".join(captured)
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.strip().startswith("at line")]
    said = " ".join(" ".join(ln.split()) for ln in lines)
    said = said.removeprefix("Error:").strip()
    return said if len(said) <= 300 else said[:297] + "..."


def check_urdf(path: Path) -> None:
    """Refuse a file that is not URDF, or a link whose inertia no body has, naming the link.

    Checked before pinocchio parses the file: XML syntax (with the line), the root element
    ``<robot>``, and each link's ``<inertial>``: a finite mass >= 0 and a rotational inertia
    ``ixx ... izz`` that is finite and positive semidefinite (a negative mass otherwise shows up
    later as a mass matrix with eigenvalue -1e94 and a wrong diagnosis).

    Parameters
    ----------
    path
        The URDF file.

    Raises
    ------
    InvalidInputError
        Not XML, not a URDF, or a link with an impossible inertia.
    """
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InvalidInputError(f"{path} is not valid XML ({exc}); a URDF is an XML file with a <robot> "
                                "element") from None
    except OSError as exc:
        raise InvalidInputError(f"cannot read the URDF {path}: {exc.strerror or exc}") from None
    if root.tag != "robot":
        raise InvalidInputError(f"{path} is not a URDF: its root element is <{root.tag}>, a URDF's is <robot>")
    for link in root.iter("link"):
        name = link.get("name", "?")
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass_el = inertial.find("mass")
        try:
            mass = float(mass_el.get("value", "0")) if mass_el is not None else 0.0
        except ValueError:
            raise InvalidInputError(f"{path}: link {name}: <mass value> must be a number; "
                                    f"found {mass_el.get('value')!r}") from None  # type: ignore[union-attr]
        if not (math.isfinite(mass) and mass >= 0):
            raise InvalidInputError(f"{path}: link {name} has mass {mass:g} kg in its <inertial> block; a mass must "
                                    "be a finite number >= 0")
        inertia_el = inertial.find("inertia")
        if inertia_el is None:
            continue
        try:
            c = {k: float(inertia_el.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        except ValueError:
            raise InvalidInputError(f"{path}: link {name}: the <inertia> entries must be numbers") from None
        inertia = np.array([[c["ixx"], c["ixy"], c["ixz"]], [c["ixy"], c["iyy"], c["iyz"]],
                            [c["ixz"], c["iyz"], c["izz"]]])
        if not np.all(np.isfinite(inertia)):
            raise InvalidInputError(f"{path}: link {name}: the <inertia> entries must be finite")
        eig = np.linalg.eigvalsh(inertia)
        if eig.min() < -1e-9 * max(1.0, float(np.abs(eig).max())):
            raise InvalidInputError(
                f"{path}: link {name} has a rotational inertia that no body has (eigenvalues "
                f"{', '.join(f'{e:.3g}' for e in eig)} kg·m²; they must be >= 0)")


def load_robot(
    urdf: str | Path | None = None,
    robot: str | None = None,
    *,
    locked_joints: Sequence[str] = (),
    rotor_inertia: ArrayLike | None = None,
    gear_ratio: ArrayLike | None = None,
) -> RobotModel:
    """Load a robot from a URDF file or by name.

    Parameters
    ----------
    urdf
        Path of a URDF file.
    robot
        A robot name (:func:`robot_urdf`); exactly one of ``urdf`` and ``robot``.
    locked_joints
        Joints to remove, held at their neutral position (gripper fingers, say).
    rotor_inertia
        Motor rotor inertia per remaining joint [kg·m²], reflected to the joint
        as ``rotor_inertia * gear_ratio**2`` and added to the URDF's armature.
    gear_ratio
        Gear ratio per joint (default 1); needs ``rotor_inertia``.

    Returns
    -------
    RobotModel

    Raises
    ------
    MissingExtraError
        pinocchio is not installed.
    InvalidInputError
        Missing or unreadable file, unknown joint, a joint with more than one
        coordinate (continuous, spherical, floating: not supported), bad
        rotor data.

    Examples
    --------
    >>> arm = load_robot(robot="planar_arm")  # doctest: +SKIP
    >>> arm.joint_names  # doctest: +SKIP
    ['shoulder', 'elbow', 'wrist']
    """
    pin = require_pinocchio()
    if (urdf is None) == (robot is None):
        raise InvalidInputError("give the robot as exactly one of urdf = PATH and robot = NAME")
    path = robot_urdf(robot) if robot is not None else Path(urdf)  # type: ignore[arg-type]
    if not path.is_file():
        raise InvalidInputError(f"URDF file not found: {path}")
    check_urdf(path)
    try:
        with _stderr_captured() as captured:
            model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        said = _parser_message(captured)
        raise InvalidInputError(f"cannot read the URDF {path}: {' '.join(str(exc).split())}"
                                + (f" (the URDF parser: {said})" if said else "")) from None
    names = [str(n) for n in list(model.names)[1:]]
    locked = tuple(str(j) for j in locked_joints)
    for j in locked:
        if j not in names:
            close = difflib.get_close_matches(j, names, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; joints: {', '.join(names)}"
            raise InvalidInputError(f"plant.locked_joints: the robot has no joint {j!r}{hint}")
    if locked:
        ids = [model.getJointId(j) for j in locked]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    if model.nv == 0:
        raise InvalidInputError(f"{path.name}: no joint is left to control")
    if model.nq != model.nv:
        multi = [str(model.names[i]) for i in range(1, model.njoints) if model.joints[i].nq != model.joints[i].nv]
        raise InvalidInputError(
            f"{path.name}: joints {multi} have more coordinates than velocities (continuous, spherical or floating); "
            "only revolute and prismatic joints are supported: lock them (plant.locked_joints) or change the URDF")
    if rotor_inertia is not None:
        rotor = _per_joint("plant.rotor_inertia", rotor_inertia, model.nv)
        gear = np.ones(model.nv) if gear_ratio is None else _per_joint("plant.gear_ratio", gear_ratio, model.nv, positive=True)
        reflected = rotor * gear**2
        for i, r in enumerate(reflected):
            if r > PARAMETER_MAX:
                raise InvalidInputError(
                    f"joint {model.names[i + 1]}: the reflected rotor inertia "
                    f"plant.rotor_inertia * plant.gear_ratio**2 = {rotor[i]:.6g} * {gear[i]:.6g}**2 = {r:.6g} kg·m² "
                    f"is outside the accepted range (at most {PARAMETER_MAX:.0e}, SI units); check the gear ratio "
                    "(real gears are below about 1e3) and the rotor inertia (kg·m², at the motor)")
        model.armature = np.array(model.armature, dtype=float) + reflected
    elif gear_ratio is not None:
        raise InvalidInputError("plant.gear_ratio needs plant.rotor_inertia (the reflected inertia is rotor_inertia * gear_ratio**2)")
    return RobotModel(model=model, source=path, locked_joints=locked)
