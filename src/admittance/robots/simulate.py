"""Validation on the nonlinear multibody robot: the sampled controller against pinocchio's ABA.

The robot is the full rigid-body model the design linearized,

    M(q) q'' + C(q, q') q' + g(q) = tau - D q' + J(q)' F_h(t) + J_p(q)' F_p(t),

integrated by pinocchio's forward dynamics (``pinocchio.aba``: gravity,
Coriolis and centrifugal terms, configuration-dependent inertia) with a
fixed-step classical Runge-Kutta scheme (``substeps`` steps per sample).
The controller runs as deployed: :func:`admittance.controller.sampled_controller`
(the discretization that keeps Theorem 2 (i)), sampling the joint positions
``y = q - q0`` (plus encoder noise) and the measured interaction at ``t_k``;
its torque ``tau = g(q0) + u[k]`` is held over the sample (``g(q0)``: the
constant gravity compensation of the design pose).

The scenario generalizes Section IV: a sinusoidal push along each selected
axis in turn (a wrench at the frame, expressed in world axes, entering through
the Jacobian at the *current* configuration; joint torques for a joint-space
admittance), ``push_duration`` seconds each, and from the onset (the end of the
pushes) a payload of ``payload`` kg held at the frame, which the force sensor does not
measure (a disturbance): a point mass at the frame's origin added to the body that
carries it (:func:`~admittance.robots.perturb.perturbed_robot`, ``pinocchio.Inertia``
addition on a copy of the model), so the robot feels its weight *and* its inertia from
the onset (``payload_inertia = False``: its weight ``(0, 0, -payload * 9.81)`` N at the
frame only, the earlier model). The desired model is driven by the same measured force. Reported: the RMS
admittance error (the frame's displacement and twist on the selected axes
against the desired model's), the peak joint torques against the URDF's
effort limits, and how far the robot moved from the design pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from .._lti import SS
from ..exceptions import InvalidInputError, NumericalError
from ..problem import AdmittanceProblem
from ..validation import below_nyquist
from .linearize import frame_placement
from .model import require_pinocchio
from .perturb import payload_frame, perturbed_robot
from .problem import RobotSetup, robot_setup
from .units import axis_units, joint_units

__all__ = ["RobotScenario", "RobotSimulation", "simulate_robot", "GRAVITY"]

Matrix = NDArray[np.float64]

#: Standard gravity [m/s²] for the payload's weight.
GRAVITY = 9.81
#: Largest number of integration steps a scenario may ask for.
MAX_STEPS = 2e6


@dataclass(frozen=True)
class RobotScenario:
    """The interaction and disturbance scenario on a robot.

    Parameters
    ----------
    rate
        Controller sampling rate [Hz].
    force_amplitude
        Amplitude of the sinusoidal push [N on translations, N·m on rotations and joints].
    force_frequency
        Its frequency [Hz].
    push_duration
        Seconds of push per axis (one axis after the other).
    payload
        Mass hung at the frame from the onset [kg] (0: none); unmeasured.
    hold
        Seconds simulated after the onset, with the payload.
    duration
        Total simulated time [s]; default the pushes plus ``hold``.
    noise
        Standard deviation of the joint-encoder noise [rad] (0: none).
    seed
        Seed of the noise generator.
    substeps
        Runge-Kutta steps per sample.
    payload_inertia
        ``True``: the payload is a point mass on the link (weight and inertia); ``False``: its
        weight only, a force ``-payload * 9.81`` N along world z at the frame.
    """

    rate: float = 1000.0
    force_amplitude: float = 10.0
    force_frequency: float = 0.5
    push_duration: float = 4.0
    payload: float = 1.0
    hold: float = 4.0
    duration: float | None = None
    noise: float = 0.0
    seed: int = 0
    substeps: int = 2
    payload_inertia: bool = True

    def __post_init__(self) -> None:
        for name in ("rate", "push_duration"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidInputError(f"scenario.{name} must be a positive finite number; found {v!r}")
        for name in ("force_amplitude", "force_frequency", "payload", "hold", "noise"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InvalidInputError(f"scenario.{name} must be a finite number >= 0; found {v!r}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise InvalidInputError(f"scenario.duration must be a positive finite number; found {self.duration!r}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise InvalidInputError(f"scenario.substeps must be a positive integer; found {self.substeps!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise InvalidInputError(f"scenario.seed must be a non-negative integer; found {self.seed!r}")
        if not isinstance(self.payload_inertia, bool):
            raise InvalidInputError(f"scenario.payload_inertia must be true or false; found {self.payload_inertia!r}")
        below_nyquist("scenario.force_frequency", self.force_frequency, self.rate, "scenario.rate")

    def onset(self, axes: int) -> float:
        """Time the payload is hung [s]: after ``axes`` pushes.

        Parameters
        ----------
        axes
            Number of pushed axes (or joints).

        Returns
        -------
        float
        """
        return axes * self.push_duration

    def total(self, axes: int) -> float:
        """Simulated time [s] for ``axes`` pushed axes.

        Parameters
        ----------
        axes
            Number of pushed axes (or joints).

        Returns
        -------
        float
        """
        return self.duration if self.duration is not None else self.onset(axes) + self.hold

    def force(self, t: float, axes: int) -> Matrix:
        """The measured interaction on each axis at time ``t``: one axis pushed at a time.

        Parameters
        ----------
        t
            Time [s].
        axes
            Number of axes.

        Returns
        -------
        (axes,) array
        """
        f = np.zeros(axes)
        i = int(t // self.push_duration)
        if 0 <= i < axes:
            f[i] = self.force_amplitude * math.sin(2 * math.pi * self.force_frequency * (t - i * self.push_duration))
        return f

    def to_dict(self) -> dict[str, Any]:
        """The scenario's parameters, for reports."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class RobotSimulation:
    """Time series and metrics of :func:`simulate_robot`.

    Attributes
    ----------
    time : (N,) array
        Sample times [s].
    force : (N, n_a) array
        Measured interaction force on the selected axes (or joints).
    desired : (N, n_a) array
        The desired model's displacement ``p_d``.
    desired_velocity : (N, n_a) array
        Its velocity ``p_d'``.
    motion, velocity : dict of name -> (N, n_a) arrays
        The frame's displacement from the design pose (the rotation vector on
        rotational axes) and twist on the selected axes (joint displacement
        and velocity for a joint-space admittance), per controller.
    q, torque : dict of name -> (N, k) arrays
        Joint positions and applied torques ``g(q0) + u``, per controller.
    metrics : dict of name -> dict
        See :func:`simulate_robot`.
    onset
        Time the payload is hung [s].
    axes
        Names of the selected axes (or joints).
    scenario
        The scenario run.
    units
        Per selected axis (or joint) its ``(force, position, velocity)`` units
        (:mod:`admittance.robots.units`).
    joints
        The joint names (of ``q`` and ``torque``), with ``joint_units``: ``(position, effort)`` per joint.
    """

    time: Matrix
    force: Matrix
    desired: Matrix
    desired_velocity: Matrix
    motion: dict[str, Matrix]
    velocity: dict[str, Matrix]
    q: dict[str, Matrix]
    torque: dict[str, Matrix]
    metrics: dict[str, dict[str, Any]]
    onset: float
    axes: tuple[str, ...]
    scenario: RobotScenario = field(repr=False)
    units: tuple[tuple[str, str, str], ...] = ()
    joints: tuple[str, ...] = ()
    joint_units: tuple[tuple[str, str], ...] = ()


def _rms(e: Matrix) -> float:
    return float(np.sqrt(np.mean(e**2))) if e.size else float("nan")


def simulate_robot(
    problem: AdmittanceProblem,
    controllers: Mapping[str, Any],
    scenario: RobotScenario | None = None,
) -> RobotSimulation:
    """Run sampled controllers against the nonlinear robot of a URDF problem.

    Parameters
    ----------
    problem
        Built by :func:`~admittance.robots.problem.urdf_problem`.
    controllers
        Name -> :class:`~admittance.simulation.Sampled` controller at the
        scenario's rate (inputs ``[y; w2]``, output ``u``), e.g. the deployed one
        (:class:`admittance.export.DeployedController`, taken as it is) or
        ``design.sampled_controller(rate)``.
    scenario
        The scenario (defaults of :class:`RobotScenario`).

    Returns
    -------
    RobotSimulation
        ``metrics[name]`` holds ``rms_position_before/after`` and
        ``rms_velocity_before/after`` (the admittance errors before and after
        the onset, [m] and [m/s] on translations), ``relative_position_error``
        (RMS error over RMS desired displacement, before the onset),
        ``peak_torque`` (per joint), ``effort_limit``, ``peak_torque_ratio``
        (largest peak over its limit), ``max_joint_excursion`` [rad] and
        ``max_frame_excursion`` [m] from the design pose.

    Raises
    ------
    InvalidInputError
        Not a URDF problem, a controller of the wrong shape or rate.
    NumericalError
        The simulated robot diverged (non-finite state).
    """
    pin = require_pinocchio()
    from ..simulation import Sampled, as_sampled

    sc = scenario or RobotScenario()
    setup: RobotSetup = robot_setup(problem)
    lin = setup.linearization
    model = setup.robot.model
    data = model.createData()
    P, Dm = problem.plant, problem.desired
    k = lin.k
    cart = setup.cartesian
    if cart:
        S = np.eye(6)[[("x", "y", "z", "rx", "ry", "rz").index(a) for a in setup.axes]]
        names = setup.axes
        fid = setup.robot.frame_id(lin.frame)
        p0, R0 = frame_placement(setup.robot, data, lin.pose, fid)
    else:
        S = None
        names = tuple(lin.joint_names)
    # The payload's frame: the interaction frame, or the tool (the last frame of the chain) in joint space.
    pframe = payload_frame(setup.robot, lin.frame if cart else None)
    fid = setup.robot.frame_id(pframe)
    loaded = model
    if sc.payload > 0 and sc.payload_inertia:  # a point mass on the link: weight and inertia, from the onset
        loaded = perturbed_robot(setup.robot, payload=sc.payload, frame=pframe).model
    loaded_data = loaded.createData()
    na = len(names)
    if P.q2 != na:
        raise InvalidInputError(f"the problem has {P.q2} interaction inputs but the robot setup {na}")
    Ts = 1.0 / sc.rate
    T = sc.total(na)
    N = int(round(T * sc.rate))
    if N < 2:
        raise InvalidInputError("scenario: duration * rate must give at least 2 samples")
    if N * sc.substeps > MAX_STEPS:
        raise InvalidInputError(
            f"scenario: {N * sc.substeps:.3g} integration steps; at most {MAX_STEPS:.0e} (shorten it or lower the rate)")
    onset = sc.onset(na)
    if N <= int(math.ceil(onset * sc.rate - 1e-9)):  # no sample at or after the onset: no "after" metrics
        given = (f"scenario.duration = {sc.duration:g} s" if sc.duration is not None
                 else f"the pushes and scenario.hold = {sc.hold:g} s")
        raise InvalidInputError(
            f"scenario: the simulation ends at {T:g} s ({given}), before the payload is hung at {onset:g} s (after "
            f"{na} pushes of scenario.push_duration = {sc.push_duration:g} s), so the metrics after it would be "
            f"empty; give a duration above {onset:g} s (or leave it out: pushes + hold)"
            + (" and a hold above 0" if sc.duration is None else ""))
    h = Ts / sc.substeps
    junits = joint_units(model, k)
    q0, g0, D = lin.pose, lin.gravity_torque, np.diag(lin.damping)
    weight = np.array([0.0, 0.0, -sc.payload * GRAVITY])

    disc: dict[str, SS] = {}
    for nm, K in controllers.items():
        K = as_sampled(K)
        if not isinstance(K, Sampled):
            raise InvalidInputError(f"controller {nm!r} must be sampled (Design.sampled_controller(rate))")
        if abs(K.period - Ts) > 1e-12 * Ts:
            raise InvalidInputError(f"controller {nm!r} is sampled at {1 / K.period:g} Hz, the scenario at {sc.rate:g} Hz")
        if K.system.B.shape[1] != P.p + na or K.system.C.shape[0] != k:
            raise InvalidInputError(f"controller {nm!r} must have inputs [y; w2] ({P.p + na}) and outputs u ({k})")
        disc[nm] = K.system
    if not disc:
        raise InvalidInputError("no controller to simulate")

    time = np.arange(N) * Ts
    force = np.array([sc.force(t, na) for t in time])

    def accel(q: Matrix, v: Matrix, tau: Matrix, t: float) -> Matrix:
        ext = tau - D * v
        fh = sc.force(t, na)
        payload_on = t >= onset and sc.payload > 0
        weight_only = payload_on and not sc.payload_inertia
        if cart or weight_only:
            J = np.array(pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED))
            if cart:
                ext = ext + J.T @ (S.T @ fh)
            if weight_only:
                ext = ext + J[:3].T @ weight
        if not cart:
            ext = ext + fh
        if payload_on and sc.payload_inertia:
            return np.array(pin.aba(loaded, loaded_data, q, v, ext))
        return np.array(pin.aba(model, data, q, v, ext))

    # The desired model (linear), driven by the same force, with the same Runge-Kutta steps.
    def desired_rhs(xd: Matrix, t: float) -> Matrix:
        return Dm.Ad @ xd + Dm.Bd @ sc.force(t, na)

    xd = np.zeros(Dm.Ad.shape[0])
    xd_hist = np.zeros((N, xd.size))
    for i in range(N):
        xd_hist[i] = xd
        for s in range(sc.substeps):
            t = time[i] + s * h
            k1 = desired_rhs(xd, t)
            k2 = desired_rhs(xd + h / 2 * k1, t + h / 2)
            k3 = desired_rhs(xd + h / 2 * k2, t + h / 2)
            k4 = desired_rhs(xd + h * k3, t + h)
            xd = xd + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    pd, vd = xd_hist[:, :na], xd_hist[:, na : 2 * na]  # x_d = [p_d; p_d'] (per axis, or per joint)

    rng = np.random.default_rng(sc.seed)
    out_motion, out_vel, out_q, out_tau, metrics = {}, {}, {}, {}, {}
    for nm, K in disc.items():
        q, v = q0.copy(), np.zeros(k)
        xk = np.zeros(K.A.shape[0])
        q_hist, v_hist, tau_hist = np.zeros((N, k)), np.zeros((N, k)), np.zeros((N, k))
        noise = sc.noise * rng.standard_normal((N, P.p)) if sc.noise > 0 else np.zeros((N, P.p))
        for i in range(N):
            q_hist[i], v_hist[i] = q, v
            inp = np.concatenate([q - q0 + noise[i], force[i]])
            u = K.C @ xk + K.D @ inp
            xk = K.A @ xk + K.B @ inp
            tau = g0 + u
            tau_hist[i] = tau
            for s in range(sc.substeps):
                t = time[i] + s * h
                a1 = accel(q, v, tau, t)
                q2, v2 = q + h / 2 * v, v + h / 2 * a1
                a2 = accel(q2, v2, tau, t + h / 2)
                q3, v3 = q + h / 2 * v2, v + h / 2 * a2
                a3 = accel(q3, v3, tau, t + h / 2)
                q4, v4 = q + h * v3, v + h * a3
                a4 = accel(q4, v4, tau, t + h)
                q = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
                v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                raise NumericalError(
                    f"controller {nm!r}: the simulated robot diverged at t = {time[i]:.3g} s (non-finite state); "
                    f"the push (scenario.force_amplitude = {sc.force_amplitude:g}) or the payload (scenario.payload "
                    f"= {sc.payload:g} kg) may drive it far from the design pose, or the integration is too coarse: "
                    "try smaller ones, a larger scenario.substeps, or a higher rate (simulate --rate)")
        if cart:
            motion, twist = np.zeros((N, na)), np.zeros((N, na))
            for i in range(N):
                p, R = frame_placement(setup.robot, data, q_hist[i], fid)
                rot = np.array(pin.log3(R @ R0.T))
                J = np.array(pin.computeFrameJacobian(model, data, q_hist[i], fid, pin.LOCAL_WORLD_ALIGNED))
                motion[i] = S @ np.concatenate([p - p0, rot])
                twist[i] = S @ (J @ v_hist[i])
            frame_exc = float(np.max(np.linalg.norm(motion[:, [j for j, a in enumerate(names) if not a.startswith("r")]],
                                                    axis=1), initial=0.0))
        else:
            motion, twist = q_hist - q0, v_hist
            frame_exc = float("nan")
        before, after = time < onset, time >= onset
        e, ev = motion - pd, twist - vd
        peak = np.abs(tau_hist).max(axis=0)
        limit = lin.effort_limit
        with np.errstate(divide="ignore"):
            ratio = float(np.max(np.where(limit > 0, peak / np.where(limit > 0, limit, 1.0), 0.0)))
        rms_desired = _rms(pd[before])
        metrics[nm] = {
            "rms_position_before": _rms(e[before]),
            "rms_position_after": _rms(e[after]),
            "rms_velocity_before": _rms(ev[before]),
            "rms_velocity_after": _rms(ev[after]),
            "relative_position_error": _rms(e[before]) / rms_desired if rms_desired > 0 else float("nan"),
            "peak_torque": peak.tolist(),
            "effort_limit": limit.tolist(),
            "peak_torque_ratio": ratio,
            "max_joint_excursion": float(np.abs(q_hist - q0).max()),
            "max_frame_excursion": frame_exc,
        }
        out_motion[nm], out_vel[nm], out_q[nm], out_tau[nm] = motion, twist, q_hist, tau_hist
    return RobotSimulation(
        time=time, force=force, desired=pd, desired_velocity=vd, motion=out_motion, velocity=out_vel, q=out_q,
        torque=out_tau, metrics=metrics, onset=onset, axes=tuple(names), scenario=sc,
        units=tuple(axis_units(a) for a in names) if cart else tuple((e, p, f"{p}/s") for p, e in junits),
        joints=tuple(lin.joint_names), joint_units=tuple(junits),
    )
