"""The perturbed plant of one case, and the environment it touches.

:class:`PlantFamily` maps a case's parameters (:data:`~admittance.sweep.cases.PARAMETERS`) to an
:class:`~admittance.problem.AdmittanceProblem`: the nominal mechanical model
``M q'' + B q' + K q = u + d + tau`` of a joint or joints configuration with

* ``M -> inertia_scale * M + payload * J' J``,
* ``B -> damping_scale * B``,
* ``K -> stiffness_scale * K + payload * K_g``,

(``J``, ``K_g`` the payload's Jacobian and gravity stiffness per kilogram,
:class:`~admittance.sweep.cases.SweepSettings`), ``inertia``/``damping``/``stiffness`` replacing the
nominal values of a one-joint model first, the sensor noise scale ``noise``, the same desired
admittance and weights. A state-space model has no mechanics: only ``rate`` and the environment
parameters apply to it.

The environment on the interaction port is the impedance ``Z_h(s) = M_h s + B_h + K_h / s`` from
the port velocity ``z2`` to the force it returns, ``w2 = -Z_h(s) z2 + f``, with ``M_h = env_mass I``,
``B_h = env_damping I``, ``K_h = env_stiffness I`` (:class:`Environment`).

A ``model = "urdf"`` configuration (a problem with ``metadata["urdf_build"]``, see
:func:`~admittance.robots.problem.urdf_problem`) is a family over joint poses and the robot's
uncertain parameters: the case parameters ``q1 ... qN`` set the angles of its unlocked joints
(absent ones at the configuration's pose), and

* ``payload`` puts a point mass [kg] at the tool: the interaction frame, or for a joint-space
  admittance the last frame of the chain (:func:`~admittance.robots.perturb.payload_frame`);
* ``inertia_scale`` multiplies every link's mass and rotational inertia (the URDF's inertial
  blocks; the armature stays), so inertia and gravity change together;
* ``damping_scale`` multiplies the joint damping, ``noise`` sets the encoder noise scale;

and the problem is rebuilt by linearizing the perturbed robot
(:func:`~admittance.robots.perturb.perturbed_robot`) at that pose with the same builder (joint
space or Cartesian) and options: ``M(q0)`` by CRBA, the gravity stiffness ``dg/dq(q0)`` and the
torque ``g(q0)``, so a payload changes inertia and gravity consistently. The nominal pose and
parameters reproduce the configuration's problem exactly. ``stiffness_scale`` and the one-joint
values ``inertia``, ``damping``, ``stiffness`` do not apply (a URDF model's stiffness is the
gravity stiffness of its links); ``rate`` and the environment parameters do. The rest of the
sweep sees only the problem :meth:`PlantFamily.problem` returns.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from ..builders import joints_problem, planar_payload_terms
from ..exceptions import InvalidInputError
from ..feedforward.force_filter import same_structure
from ..problem import AdmittanceProblem
from .cases import CaseError, SweepSettings, pose_index

__all__ = ["PlantFamily", "Environment", "MECHANICAL", "ENVIRONMENT"]

Matrix = NDArray[np.float64]

#: Parameters that change the mechanical plant (need a joint or joints model).
MECHANICAL = ("inertia", "damping", "stiffness", "inertia_scale", "damping_scale", "stiffness_scale", "payload", "noise")
#: Parameters of the environment on the interaction port.
ENVIRONMENT = ("env_mass", "env_damping", "env_stiffness")


@dataclass(frozen=True)
class Environment:
    """A passive environment ``Z_h(s) = M_h s + B_h + K_h / s`` on the interaction ports.

    Attributes
    ----------
    mass, damping, stiffness
        ``(q2, q2)`` symmetric positive semidefinite matrices.
    """

    mass: Matrix
    damping: Matrix
    stiffness: Matrix

    @property
    def empty(self) -> bool:
        """No environment (every matrix zero): the loop is the robot's alone."""
        return not (self.mass.any() or self.damping.any() or self.stiffness.any())

    @classmethod
    def from_params(cls, params: Mapping[str, float], q2: int) -> "Environment":
        """The environment of a case: ``env_mass``, ``env_damping``, ``env_stiffness`` on every port.

        Parameters
        ----------
        params
            Case parameters (missing ones are zero).
        q2
            Number of interaction ports.
        """
        eye = np.eye(q2)
        return cls(params.get("env_mass", 0.0) * eye, params.get("env_damping", 0.0) * eye,
                   params.get("env_stiffness", 0.0) * eye)


class PlantFamily:
    """The plants of a sweep: the nominal problem and its perturbations by case parameters.

    Parameters
    ----------
    nominal
        The nominal problem (from the configuration).
    settings
        Payload geometry.

    Raises
    ------
    InvalidInputError
        If the payload geometry does not fit the model's joint count.
    """

    def __init__(self, nominal: AdmittanceProblem, settings: SweepSettings | None = None) -> None:
        self.nominal = nominal
        self.settings = settings or SweepSettings()
        self.urdf: dict[str, Any] | None = nominal.metadata.get("urdf_build")
        self._poses: dict[tuple[float, ...], AdmittanceProblem] = {}
        if self.urdf is not None:
            from ..robots.perturb import payload_frame

            if self.settings != SweepSettings():
                raise CaseError(
                    "--lever, --pose and [settings] place the payload on a planar arm model (a joint or joints "
                    "configuration); a URDF model takes the geometry from the URDF (the payload hangs at its frame) "
                    "and its pose from plant.pose or the case parameters q1 ... qN: drop them")
            self.mechanics = None
            setup = nominal.metadata["robot"]
            self.robot = setup.robot
            self.pose = np.array(setup.linearization.pose, dtype=float)
            self.joint_names = tuple(setup.linearization.joint_names)
            self.joint_damping = np.diag(setup.linearization.damping).copy()
            self.payload_frame = payload_frame(self.robot, setup.linearization.frame)
            self._robots: dict[tuple[float, float], Any] = {}
            # The family reproduces the nominal problem exactly at the nominal pose.
            self._check_rebuilt(self._at_pose(self.pose), "the robot linearized again at the configuration's pose")
            return
        mech = nominal.metadata.get("mechanics")
        self.mechanics = mech
        if mech is None:
            return
        P = nominal.plant
        k = mech["inertia"].shape[0]
        self.joints = k
        self.weights = (np.diag(P.C1[:k, :k]).copy(), np.diag(P.C1[k:2 * k, k:2 * k]).copy(),
                        np.diag(P.D13[2 * k:3 * k, :]).copy())
        lever, pose = self.settings.for_joints(k)
        self.payload_inertia, self.payload_stiffness = planar_payload_terms(lever, pose, self.settings.gravity)
        # The family reproduces the nominal plant exactly at the nominal parameters.
        self._check_rebuilt(self.problem({}), "its mechanics")

    def _check_rebuilt(self, rebuilt: AdmittanceProblem, how: str) -> None:
        """Refuse a family whose nominal case does not reproduce the configuration's plant exactly."""
        nominal = self.nominal
        pairs = [*((n, m, getattr(rebuilt.plant, n)) for n, m in nominal.plant.matrices().items()),
                 ("Ad", nominal.desired.Ad, rebuilt.desired.Ad), ("Bd", nominal.desired.Bd, rebuilt.desired.Bd)]
        for name, mat, other in pairs:
            if not np.array_equal(mat, other):
                raise InvalidInputError(
                    f"the configuration's plant cannot be rebuilt from {how} ({name} differs); "
                    "a sweep needs a joint or joints model built by joints_problem, or a URDF model")

    def _at_pose(self, pose: np.ndarray, payload: float = 0.0, inertia_scale: float = 1.0,
                 damping_scale: float = 1.0, noise: float | None = None) -> AdmittanceProblem:
        """The URDF problem of the robot perturbed as given, linearized at ``pose`` (cached)."""
        from ..robots.perturb import perturbed_robot
        from ..robots.problem import urdf_problem

        key = (tuple(float(v) for v in pose), float(payload), float(inertia_scale), float(damping_scale), noise)
        if key not in self._poses:
            assert self.urdf is not None
            build = dict(self.urdf)
            build["pose"] = np.array(key[0])
            where = f"pose {list(key[0])}" + (f" with a payload of {payload:g} kg at {self.payload_frame}"
                                              if payload else "")
            try:
                if (payload, inertia_scale) != (0.0, 1.0):
                    rkey = (float(payload), float(inertia_scale))
                    if rkey not in self._robots:
                        self._robots[rkey] = perturbed_robot(self.robot, payload=payload, frame=self.payload_frame,
                                                             inertia_scale=inertia_scale)
                    build["robot_model"] = self._robots[rkey]
                if damping_scale != 1.0:
                    build["joint_damping"] = damping_scale * self.joint_damping
                if noise is not None:
                    build["noise"] = noise
                self._poses[key] = urdf_problem(**build)
            except InvalidInputError as exc:
                raise CaseError(f"the plant at {where} is invalid: {exc}") from None
        return self._poses[key]

    def check(self, params: Mapping[str, float], where: str = "") -> None:
        """Refuse parameters the model cannot take (with ``where`` in the message).

        Parameters
        ----------
        params
            Case parameters.
        where
            Location for the message (a case id).
        """
        at = f"{where}: " if where else ""
        poses = [p for p in params if pose_index(p) is not None]
        if self.urdf is not None:
            absolute = [p for p in ("inertia", "damping", "stiffness") if p in params]
            if absolute:
                raise CaseError(f"{at}parameter {absolute[0]!r} replaces a one-joint value; a URDF model's comes "
                                f"from the robot at the pose: use {absolute[0]}_scale"
                                + (" (stiffness: payload or inertia_scale)" if absolute[0] == "stiffness" else ""))
            if "stiffness_scale" in params:
                raise CaseError(f"{at}parameter 'stiffness_scale' does not apply to a URDF model: its stiffness is "
                                "the gravity stiffness of its links at the pose, which payload and inertia_scale change")
            k = len(self.joint_names)
            bad = [p for p in poses if pose_index(p) > k]  # type: ignore[operator]
            if bad:
                raise CaseError(f"{at}pose parameter {bad[0]!r}: the URDF model has {k} unlocked joints "
                                f"(q1 ... q{k}: {', '.join(self.joint_names)})")
            from ..robots.linearize import pose_error

            for p in poses:
                why = pose_error(self.robot, pose_index(p) - 1, float(params[p]), p)  # type: ignore[operator]
                if why is not None:
                    raise CaseError(f"{at}{why}")
            return
        if poses:
            raise CaseError(f"{at}pose parameter {poses[0]!r} needs a URDF model (model = \"urdf\" in the "
                            "configuration); this configuration has no joint pose")
        mech = [p for p in params if p in MECHANICAL]
        if mech and self.mechanics is None:
            raise CaseError(f"{at}parameter {mech[0]!r} needs a joint or joints model; the configuration "
                            "is a state-space model (only rate and env_* apply)")
        if self.mechanics is not None and self.joints > 1:
            absolute = [p for p in ("inertia", "damping", "stiffness") if p in params]
            if absolute:
                raise CaseError(f"{at}parameter {absolute[0]!r} replaces a one-joint value; the model has "
                                f"{self.joints} joints: use {absolute[0]}_scale")

    def plant_key(self, params: Mapping[str, float]) -> tuple[tuple[str, float], ...]:
        """The parameters of a case that change its plant, sorted: equal keys, equal :meth:`problem`.

        ``rate`` and the environment parameters do not change the plant; every other one does.

        Parameters
        ----------
        params
            Case parameters.
        """
        return tuple(sorted((k, float(v)) for k, v in params.items() if k != "rate" and k not in ENVIRONMENT))

    def problem(self, params: Mapping[str, float]) -> AdmittanceProblem:
        """The perturbed problem of a case (the nominal one for a state-space model).

        Parameters
        ----------
        params
            Case parameters; absent ones keep their nominal values.

        Returns
        -------
        AdmittanceProblem

        Raises
        ------
        CaseError
            If the perturbed inertia is not positive definite (a negative payload too large), or a
            parameter does not apply to the model.
        """
        self.check(params)
        # Plants rebuilt from the mechanics keep the controller's force-filter state, if the nominal has one.
        return same_structure(self.nominal, self._rebuilt(params))

    def _rebuilt(self, params: Mapping[str, float]) -> AdmittanceProblem:
        """The perturbed problem as the mechanics give it (see :meth:`problem`)."""
        if self.urdf is not None:
            pose = self.pose.copy()
            for p, v in params.items():
                i = pose_index(p)
                if i is not None:
                    pose[i - 1] = v
            pert = (float(params.get("payload", 0.0)), float(params.get("inertia_scale", 1.0)),
                    float(params.get("damping_scale", 1.0)), None if "noise" not in params else float(params["noise"]))
            if np.array_equal(pose, self.pose) and pert == (0.0, 1.0, 1.0, None):
                return self.nominal
            return self._at_pose(pose, *pert)
        if self.mechanics is None:
            return self.nominal
        mech = self.mechanics
        M, B, K = mech["inertia"], mech["damping"], mech["stiffness"]
        if "inertia" in params:
            M = np.array([[params["inertia"]]])
        if "damping" in params:
            B = np.array([[params["damping"]]])
        if "stiffness" in params:
            K = np.array([[params["stiffness"]]])
        m = params.get("payload", 0.0)
        M = params.get("inertia_scale", 1.0) * M + m * self.payload_inertia
        B = params.get("damping_scale", 1.0) * B
        K = params.get("stiffness_scale", 1.0) * K + m * self.payload_stiffness
        eig = np.linalg.eigvalsh(0.5 * (M + M.T))
        if eig.min() <= 1e-9 * max(1.0, abs(eig).max()):
            raise CaseError(f"the perturbed inertia matrix is not positive definite (smallest eigenvalue "
                            f"{eig.min():.4g}): a negative payload of {m:g} kg is larger than the arm's inertia allows")
        noise = mech["noise"] if "noise" not in params else np.full(self.joints, params["noise"])
        wp, wv, wu = self.weights
        k = self.joints
        def scalar(a: Matrix) -> float | Matrix:  # noqa: E306 - keep one-joint models one-joint
            return float(a[0, 0]) if k == 1 else a
        try:
            return joints_problem(
                scalar(M), scalar(B), scalar(K), scalar(mech["desired_inertia"]), scalar(mech["desired_damping"]),
                scalar(mech["desired_stiffness"]), noise=noise if k > 1 else float(noise[0]),
                position_weight=wp if k > 1 else float(wp[0]), velocity_weight=wv if k > 1 else float(wv[0]),
                effort_weight=wu if k > 1 else float(wu[0]), gamma=self.nominal.gamma,
                description=self.nominal.description)
        except InvalidInputError as exc:
            raise CaseError(f"the perturbed plant is invalid: {exc}") from None

    def rate(self, params: Mapping[str, float], default: float) -> float:
        """The case's sampling rate [Hz].

        Parameters
        ----------
        params
            Case parameters.
        default
            The rate of a case that sets none (the configuration's ``scenario.rate``).
        """
        return float(params.get("rate", default))


