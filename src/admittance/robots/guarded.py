"""The deployed step function with its run-time guard on the nonlinear robot, in a real-time loop.

:func:`simulate_guarded` runs what the robot runs, the exported C step
(:class:`~admittance.export.native.NativeRuntime`, compiled on the fly) or its Python model
(:class:`~admittance.export.runtime.Runtime`), against the full rigid-body model of a URDF
problem (pinocchio, as :mod:`~admittance.robots.simulate`), with something on the port:

    (M(q) + m J_p' J_p) q'' = tau - D q' - h(q, q') + J_p' (f_h + f_t - m J_p' q' - b v_p - k (p - p_a)),

``J_p`` the port Jacobian (the frame Jacobian's selected rows in world axes, ``LOCAL_WORLD_ALIGNED``;
the identity for a joint-space admittance), ``J_p' q'`` its time derivative times ``q'``
(the frame's classical acceleration at ``q'' = 0``), ``p`` the port position (displacement
and rotation vector from the design pose, or ``q - q0``), ``v_p = J_p q'``. The
environment (:class:`PortEnvironment`) is a mass ``m`` held rigidly at the port with a
damper ``b`` and a spring ``k`` to an anchor at the design pose ``p_a = 0``: a person's limb
(mass, damping, stiffness) or a stiff contact (``k`` alone); ``f_h`` is the person's own
push (measured), ``f_t`` a tap (unmeasured, e.g. a knock on the link). The force sensor
measures the wrench the environment exerts on the robot,
``w2 = f_h - m (J_p q'' + J_p' q') - b v_p - k p``, sampled at ``t_k`` with the torque held
just before (the reaction to ``u[k-1]``, as issue 23's limb model).

The loop: the controller is called at ``t_k``, ``t_{k+1} - t_k = T (1 + jitter n_k)``
(``n_k`` standard normal, the period clipped to ``[0.05 T, 1.95 T]``), and each call is
lost with probability ``lost`` (the update is not called; the robot holds the previous
torque until the next call, which measures the longer ``dt``). The controller gets
``y = q - q0`` (plus encoder noise), ``w2`` and the measured ``dt``; the robot gets
``tau = g(q0) + u`` held to the next call. Integration: classical Runge-Kutta,
``substeps`` steps per nominal period. A run whose joints leave the design pose by more
than ``divergence`` rad (or turn non-finite) is stopped and reported as diverged.

The admittance error: the port's motion and velocity against the desired model
``x_d' = A_d x_d + B_d w2`` driven by the measured force (held between calls).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidInputError
from ..problem import AdmittanceProblem
from ..validation import finite_number, nonnegative_number, positive_number
from .linearize import frame_placement
from .model import require_pinocchio
from .problem import robot_setup

__all__ = ["PortEnvironment", "GuardedScenario", "GuardedRun", "StepFunction", "simulate_guarded",
           "guarded_controllers", "parse_scenario_spec"]

Matrix = NDArray[np.float64]

_AXES = ("x", "y", "z", "rx", "ry", "rz")


class StepFunction(Protocol):
    """What the loop calls: :class:`~admittance.export.runtime.Runtime` or
    :class:`~admittance.export.native.NativeRuntime`."""

    status: int

    @property
    def energy(self) -> float: ...  # noqa: D102

    def step(self, y: ArrayLike, w2: ArrayLike, dt: float | None = None) -> Matrix: ...  # noqa: D102

    def reset(self) -> None: ...  # noqa: D102


@dataclass(frozen=True)
class PortEnvironment:
    """What touches the port: a rigidly held mass with a damper and a spring to the design pose.

    Parameters
    ----------
    mass
        Mass held at the port [kg on translations, kg·m² on rotations and joints] (a limb).
    damping
        Damping to ground [N·s/m, N·m·s/rad].
    stiffness
        Stiffness to the design pose [N/m, N·m/rad] (a contact, or a person's arm stiffness).
    """

    mass: float = 0.0
    damping: float = 0.0
    stiffness: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mass", "damping", "stiffness"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InvalidInputError(f"environment.{name} must be a finite number >= 0; found {v!r}")
            object.__setattr__(self, name, float(v))


@dataclass(frozen=True)
class GuardedScenario:
    """The real-time loop's scenario (module docstring).

    Parameters
    ----------
    rate
        Design rate of the step function [Hz] (the deployed controller's).
    duration
        Simulated time [s].
    environment
        On the port.
    force_amplitude, force_frequency
        The person's measured push ``f_h``: ``amplitude sin(2 pi f t - i pi/2)`` on port axis ``i``.
    tap, tap_duration
        An unmeasured force ``f_t`` of ``tap`` on every port axis during the first ``tap_duration`` s.
    jitter
        Standard deviation of the period, relative to ``T``.
    lost
        Probability that a call is lost.
    noise
        Encoder noise standard deviation [rad].
    seed
        Seed of the jitter, loss and noise generator.
    substeps
        Runge-Kutta steps per nominal period.
    divergence
        Joint excursion from the design pose [rad] beyond which the run is stopped as diverged.
    """

    rate: float = 1000.0
    duration: float = 2.0
    environment: PortEnvironment = field(default_factory=PortEnvironment)
    force_amplitude: float = 0.0
    force_frequency: float = 0.5
    tap: float = 0.0
    tap_duration: float = 0.05
    jitter: float = 0.0
    lost: float = 0.0
    noise: float = 0.0
    seed: int = 0
    substeps: int = 2
    divergence: float = 1.0

    def __post_init__(self) -> None:
        for name in ("rate", "duration", "tap_duration", "divergence", "force_frequency"):
            positive_number(f"scenario.{name}", getattr(self, name))
        for name in ("force_amplitude", "tap"):
            finite_number(f"scenario.{name}", getattr(self, name))
        nonnegative_number("scenario.noise", self.noise)
        if not 0 <= nonnegative_number("scenario.jitter", self.jitter) <= 0.5:
            raise InvalidInputError(f"scenario.jitter must be in [0, 0.5] (relative to the period); found {self.jitter!r}")
        if not 0 <= finite_number("scenario.lost", self.lost) < 1:
            raise InvalidInputError(f"scenario.lost must be a probability in [0, 1); found {self.lost!r}")
        for name in ("seed", "substeps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if name == "substeps" else 0):
                raise InvalidInputError(f"scenario.{name} must be an integer >= {1 if name == 'substeps' else 0}; "
                                        f"found {v!r}")
        if self.duration * self.rate * self.substeps > 2e6:
            raise InvalidInputError("scenario: more than 2e6 integration steps; shorten it or lower the rate")

    def push(self, t: float, axes: int) -> Matrix:
        """The person's measured push at ``t`` on each port axis.

        Parameters
        ----------
        t
            Time [s].
        axes
            Number of port axes.

        Returns
        -------
        (axes,) array
        """
        w = 2 * math.pi * self.force_frequency * t
        return self.force_amplitude * np.sin(w - np.arange(axes) * math.pi / 2)

    def to_dict(self) -> dict[str, Any]:
        """The scenario's parameters, for reports."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "environment"}
        d["environment"] = {k: getattr(self.environment, k) for k in ("mass", "damping", "stiffness")}
        return d


@dataclass(frozen=True)
class GuardedRun:
    """One controller's run of :func:`simulate_guarded`.

    Attributes
    ----------
    time : (N,) array
        The call instants [s] (lost calls left out).
    dt : (N,) array
        The measured periods handed to the step function.
    port, port_velocity : (N, n_a) arrays
        The port's position and velocity at the calls.
    force : (N, n_a) array
        The measured ``w2``.
    u : (N, k) array
        The step function's output (applied as ``g(q0) + u``).
    status : (N,) int array
        The status words.
    energy : (N,) array
        The observer's port energy after each call [J].
    metrics : dict
        ``rms_position_error``, ``rms_velocity_error`` (the admittance error, [m], [m/s] on
        translations), ``max_port_excursion``, ``final_port_excursion`` (largest in the last
        tenth), ``max_joint_excursion`` [rad], ``diverged``, ``diverged_at`` [s] or ``None``,
        ``calls``, ``lost_calls``, ``passivity_calls`` and ``held_calls`` (status
        ``PASSIVITY``, ``PERIOD`` or ``INPUT``), ``min_energy`` [J], ``tap_work`` (the tap's work
        on the port [J], ``f_t . dp`` over each Runge-Kutta step), ``backend``.
    """

    time: Matrix
    dt: Matrix
    port: Matrix
    port_velocity: Matrix
    force: Matrix
    u: Matrix
    status: NDArray[np.int64]
    energy: Matrix
    metrics: dict[str, Any]


def guarded_controllers(deployed: Any, native: bool | None = None) -> tuple[dict[str, StepFunction], str]:
    """The deployed controller's step function with and without its guard.

    Parameters
    ----------
    deployed
        A :class:`~admittance.export.deployed.DeployedController`.
    native
        As :func:`~admittance.export.native.runtime_for` (``None``: the C step when a compiler works).

    Returns
    -------
    controllers, backend
        ``{"guarded": ..., "unguarded": ...}`` and the backend's name.
    """
    from ..export.native import runtime_for

    guarded, backend = runtime_for(deployed, guard=True, native=native)
    unguarded, _ = runtime_for(deployed, guard=False, native=native if backend == "c" else False)
    return {"guarded": guarded, "unguarded": unguarded}, backend


def _rms(e: Matrix) -> float:
    return float(np.sqrt(np.mean(e**2))) if e.size else float("nan")


def simulate_guarded(problem: AdmittanceProblem, controllers: Mapping[str, StepFunction],
                     scenario: GuardedScenario | None = None, *, backend: str = "") -> dict[str, GuardedRun]:
    """Run step functions against the nonlinear robot of a URDF problem with an environment on the port.

    Parameters
    ----------
    problem
        Built by :func:`~admittance.robots.problem.urdf_problem`.
    controllers
        Name -> step function (:func:`guarded_controllers`); each is reset first.
    scenario
        The loop's scenario (defaults of :class:`GuardedScenario`).
    backend
        Recorded in the metrics.

    Returns
    -------
    dict of name -> GuardedRun
        Every controller sees the same call instants, losses and noise.

    Raises
    ------
    InvalidInputError
        Not a URDF problem, a controller of the wrong shape, no controller.
    """
    pin = require_pinocchio()
    sc = scenario or GuardedScenario()
    if not controllers:
        raise InvalidInputError("no controller to simulate")
    setup = robot_setup(problem)
    lin = setup.linearization
    model = setup.robot.model
    data = model.createData()
    P, Dm = problem.plant, problem.desired
    k = lin.k
    q0, g0, Dj = lin.pose, lin.gravity_torque, np.diag(lin.damping)
    cart = setup.cartesian
    if cart:
        if setup.axes is None or lin.frame is None:  # pragma: no cover - a Cartesian setup has both
            raise InvalidInputError("a Cartesian robot setup without its frame and axes")
        S = np.eye(6)[[_AXES.index(a) for a in setup.axes]]
        fid = setup.robot.frame_id(lin.frame)
        p0, R0 = frame_placement(setup.robot, data, q0, fid)
    na = S.shape[0] if cart else k
    if P.q2 != na:
        raise InvalidInputError(f"the problem has {P.q2} interaction inputs but the robot setup {na}")
    env = sc.environment
    m_e, b_e, k_e = env.mass, env.damping, env.stiffness
    T = 1.0 / sc.rate
    h = T / sc.substeps
    ticks = int(round(sc.duration * sc.rate))
    rng = np.random.default_rng(sc.seed)
    periods = T * np.clip(1 + sc.jitter * rng.standard_normal(ticks), 0.05, 1.95)
    calls = rng.random(ticks) >= sc.lost
    calls[0] = True
    noise = sc.noise * rng.standard_normal((ticks, P.p)) if sc.noise > 0 else np.zeros((ticks, P.p))

    def port_jac(q: Matrix, v: Matrix, need_drift: bool) -> tuple[Matrix, Matrix]:
        if not cart:
            return np.eye(k), np.zeros(k)
        J = S @ np.array(pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED))
        if not need_drift:
            return J, np.zeros(na)
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        a = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        return J, S @ np.concatenate([np.array(a.linear), np.array(a.angular)])

    def port_pos(q: Matrix) -> Matrix:
        if not cart:
            return q - q0
        p, R = frame_placement(setup.robot, data, q, fid)
        return S @ np.concatenate([p - p0, np.array(pin.log3(R @ R0.T))])

    def dynamics(q: Matrix, v: Matrix, tau: Matrix, t: float) -> tuple[Matrix, Matrix]:
        """Joint accelerations and the measured force."""
        J, drift = port_jac(q, v, m_e > 0)
        vp = J @ v
        f_env = sc.push(t, na) - b_e * vp - (k_e * port_pos(q) if k_e > 0 else 0.0)
        f_tap = np.full(na, sc.tap) if t < sc.tap_duration else np.zeros(na)
        ext = tau - Dj * v
        if m_e > 0:
            M = np.array(pin.crba(model, data, q))
            M = np.triu(M) + np.triu(M, 1).T
            nle = np.array(pin.nonLinearEffects(model, data, q, v))
            rhs = ext - nle + J.T @ (f_env + f_tap - m_e * drift)
            a = np.linalg.solve(M + m_e * J.T @ J, rhs)
            return a, f_env - m_e * (J @ a + drift)
        a = np.array(pin.aba(model, data, q, v, ext + J.T @ (f_env + f_tap)))
        return a, f_env

    ndx = Dm.Ad.shape[0]
    runs: dict[str, GuardedRun] = {}
    for name, ctrl in controllers.items():
        ctrl.reset()
        q, v = q0.copy(), np.zeros(k)
        xd = np.zeros(ndx)
        tau = g0.copy()
        t, t_prev = 0.0, None
        rows: list[tuple[Any, ...]] = []
        err_p, err_v = [], []
        diverged_at = None
        excursion, tap_work = 0.0, 0.0
        for i in range(ticks):
            if calls[i]:
                _, w2 = dynamics(q, v, tau, t)
                dt = T if t_prev is None else t - t_prev
                u = np.asarray(ctrl.step(q - q0 + noise[i], w2, dt), dtype=float)
                if u.shape != (k,):
                    raise InvalidInputError(f"controller {name!r} returned {u.shape} torques; the robot has {k} joints")
                tau = g0 + u
                t_prev = t
                pp, vp = port_pos(q), port_jac(q, v, False)[0] @ v
                rows.append((t, dt, pp, vp, w2, u, ctrl.status, ctrl.energy))
                err_p.append(pp - xd[:na])
                err_v.append(vp - xd[na:2 * na])
                w_held = w2
            Ti = periods[i]
            hi = Ti / max(1, round(Ti / h))
            for _ in range(max(1, round(Ti / h))):
                tapping = t < sc.tap_duration and sc.tap != 0
                if tapping:
                    p_before = port_pos(q)
                a1 = dynamics(q, v, tau, t)[0]
                q2, v2 = q + hi / 2 * v, v + hi / 2 * a1
                a2 = dynamics(q2, v2, tau, t + hi / 2)[0]
                q3, v3 = q + hi / 2 * v2, v + hi / 2 * a2
                a3 = dynamics(q3, v3, tau, t + hi / 2)[0]
                q4, v4 = q + hi * v3, v + hi * a3
                a4 = dynamics(q4, v4, tau, t + hi)[0]
                q = q + hi / 6 * (v + 2 * v2 + 2 * v3 + v4)
                v = v + hi / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
                if tapping:
                    tap_work += float(np.sum(sc.tap * (port_pos(q) - p_before)))
                d1 = Dm.Ad @ xd + Dm.Bd @ w_held
                d2 = Dm.Ad @ (xd + hi / 2 * d1) + Dm.Bd @ w_held
                d3 = Dm.Ad @ (xd + hi / 2 * d2) + Dm.Bd @ w_held
                d4 = Dm.Ad @ (xd + hi * d3) + Dm.Bd @ w_held
                xd = xd + hi / 6 * (d1 + 2 * d2 + 2 * d3 + d4)
                t += hi
            excursion = max(excursion, float(np.abs(q - q0).max()))
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))) or not excursion <= sc.divergence:
                diverged_at = t
                break
        time = np.array([r[0] for r in rows])
        port = np.array([r[2] for r in rows])
        status = np.array([r[6] for r in rows], dtype=np.int64)
        energy = np.array([r[7] for r in rows])
        tail = port[int(0.9 * len(rows)):]
        from ..export.runtime import STATUS_INPUT, STATUS_PASSIVITY, STATUS_PERIOD

        metrics = {
            "rms_position_error": _rms(np.array(err_p)),
            "rms_velocity_error": _rms(np.array(err_v)),
            "max_port_excursion": float(np.abs(port).max()),
            "final_port_excursion": float(np.abs(tail).max()) if tail.size else float("nan"),
            "max_joint_excursion": excursion,
            "diverged": diverged_at is not None,
            "diverged_at": diverged_at,
            "calls": len(rows),
            "lost_calls": int((~calls[:i + 1]).sum()),
            "passivity_calls": int(np.count_nonzero(status & STATUS_PASSIVITY)),
            "held_calls": int(np.count_nonzero(status & (STATUS_PERIOD | STATUS_INPUT))),
            "min_energy": float(energy.min()),
            "tap_work": tap_work,
            "backend": backend,
        }
        runs[name] = GuardedRun(time=time, dt=np.array([r[1] for r in rows]), port=port,
                                port_velocity=np.array([r[3] for r in rows]), force=np.array([r[4] for r in rows]),
                                u=np.array([r[5] for r in rows]), status=status, energy=energy, metrics=metrics)
    return runs


_SPEC_KEYS = {"duration", "push", "frequency", "tap", "jitter", "lost", "noise", "seed", "contact", "person"}


def parse_scenario_spec(spec: str, rate: float) -> GuardedScenario:
    """A :class:`GuardedScenario` from ``simulate --guarded``'s text.

    Parameters
    ----------
    spec
        Space- or semicolon-separated ``key=value``: ``contact=K`` (a spring of ``K`` on the
        port), ``person=M,B,K`` (a limb), ``push=F`` and ``frequency=HZ`` (the measured push),
        ``tap=F``, ``jitter=R``, ``lost=P``, ``noise=RAD``, ``duration=S``, ``seed=N``;
        ``""`` or ``"free"``: free motion with the defaults.
    rate
        The deployment rate [Hz].

    Returns
    -------
    GuardedScenario

    Raises
    ------
    InvalidInputError
        An unknown key or a bad value, naming it.

    Examples
    --------
    >>> parse_scenario_spec("contact=2e5 tap=20 jitter=0.05", 1000.0).environment.stiffness
    200000.0
    """
    sc = GuardedScenario(rate=rate)
    changes: dict[str, Any] = {}
    for item in spec.replace(";", " ").split():
        if item == "free":
            continue
        key, sep, value = item.partition("=")
        if not sep or key not in _SPEC_KEYS:
            raise InvalidInputError(f"--guarded: {item!r} is not key=value with a key among {', '.join(sorted(_SPEC_KEYS))}")
        try:
            numbers = [float(v) for v in value.split(",")]
        except ValueError:
            raise InvalidInputError(f"--guarded: {key} must be a number (or M,B,K for person); found {value!r}") from None
        if key == "person":
            if len(numbers) != 3:
                raise InvalidInputError(f"--guarded: person=M,B,K (mass, damping, stiffness); found {value!r}")
            changes["environment"] = PortEnvironment(*numbers)
            continue
        if len(numbers) != 1:
            raise InvalidInputError(f"--guarded: {key} takes one number; found {value!r}")
        x = numbers[0]
        if key == "contact":
            changes["environment"] = PortEnvironment(stiffness=x)
        elif key == "seed":
            if x != int(x):
                raise InvalidInputError(f"--guarded: seed must be an integer; found {value!r}")
            changes["seed"] = int(x)
        else:
            changes[{"push": "force_amplitude", "frequency": "force_frequency"}.get(key, key)] = x
    return replace(sc, **changes)
