"""The run-time guard of the deployed controller, and a Python model of exactly what the C step runs.

A linear certificate (sampled-data passivity of the admittance at the deployment rate)
says nothing about what it does not model: a contact stiffer than the loop can take, a
lost or late sample, an actuator that saturates or cannot follow a torque step. The
exported step function therefore wraps the linear controller
``s[k+1] = A s[k] + B v[k], u[k] = C s[k] + D v[k]`` (``v = [y; w2]``) in a guard, on by
default, which at each sample does, in this order:

1. **Bumpless start** (the first step after ``init``/``reset``): the controller starts at
   rest (``s = x0 = 0``), the previous torque is taken as ``0`` (the robot applies its
   holding torque alone before the loop engages, so a torque-rate limit ramps from there),
   and the port position is taken from this sample (no velocity spike). The period is not
   checked at this step (there is no previous sample).
2. **Input check**: a non-finite ``y``, ``w2`` or ``dt`` holds the controller state and
   the previous torque (status :data:`STATUS_INPUT`).
3. **Passivity observer** (Ryu, Kwon and Hannaford, "Stability guaranteed control: time
   domain passivity approach", IEEE TCST 12(6), 2004) on the interaction port: the port
   position ``p = Pi y`` (``Pi`` maps the measured joint positions to the port's
   coordinates, ``z2 = Pi dq/dt`` with the design's sign: ``w2`` is the force *on* the
   robot, ``w2 . z2`` the power flowing *into* it) and the energy

   .. math:: E[k] = \\sum_{j \\le k} \\bar w_2[j] \\cdot v[j]\\, \\Delta t_j,
             \\qquad v[j] = (p[j] - p[j-1]) / \\Delta t_j,
             \\qquad \\bar w_2[j] = (w_2[j] + w_2[j-1]) / 2,

   i.e. ``E[k] = sum_j (w2[j] + w2[j-1])/2 . (p[j] - p[j-1])`` (independent of the measured
   period): the exact work of the design's first-order hold of ``w2`` over a sample at the
   sample-averaged velocity of the sampled-data certificate
   (:func:`admittance.sampled.sampled_passivity`). The trapezoid matters: with the force at
   the end of the sample alone, a lossless spring at the port would show a spurious
   deficit ``k sum (dp)^2 / 2``. ``E >= 0`` is what a passive robot, started at rest, can
   show at its port.
4. **Period check**: ``|dt - T| > period_tolerance * T`` (a lost, late or early sample)
   holds the controller state and the previous torque (status :data:`STATUS_PERIOD`);
   the observer still counts the energy that flowed.
5. **Linear controller**: ``u = C s + D v``, ``s <- A s + B v``.
6. **Passivity controller**: when ``E[k] < 0`` the port has given out ``-E[k]`` more than
   it received; a variable damper on the port, ``f = -alpha v`` with
   ``alpha = -E[k] / (dt |v|^2)``, is sized to dissipate exactly that deficit in one
   sample at the present port velocity, and enters the torques as ``u += G f`` (``G``
   the map of a port force to joint torques, ``B3 G = B2``; for a Cartesian port
   ``G = J_s'``). It is active only while the port's energy is negative, so it
   dissipates only energy the port would otherwise create (status
   :data:`STATUS_PASSIVITY`). ``alpha`` is capped at ``alpha_max = 1 / (T
   lambda_max(Cd B2))``, the damping that would stop the port's own inertia at the
   design pose in one sample: a sampled damper stronger than that overshoots and itself
   creates energy (status :data:`STATUS_DAMPER_LIMIT` when capped). Departure from the
   paper: Ryu et al. add the controller's past dissipation to the observed energy, since
   their damper acts in series with the measured port; here the damper acts through the
   robot's inertia and its work is already in the measured ``w2 . v``.
7. **Torque-rate limit** ``|u[k] - u[k-1]| <= torque_rate_limit * dt``
   (status :data:`STATUS_RATE_LIMITED`) and **saturation** ``|u| <= torque_limit``
   (status :data:`STATUS_SATURATED`), in that order (the result satisfies both, since
   the previous torque satisfies the saturation).

The controller's state advances with its own linear output: the guard's changes of
the torque reach its observer as a disturbance through the measurement ``y``.

A problem whose port velocity is not a function of the measured positions (a raw
state-space plant, not ``x = [q; dq/dt]`` with ``y = q``) has no observer and no
passivity controller; the other parts of the guard run as above.

:class:`Runtime` is this algorithm in Python, step for step the generated C code
(:mod:`~admittance.export.c`, the same order of operations, in double precision): a
simulation that steps it runs what the robot runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidInputError
from ..validation import positive_numbers, relative_tolerance

if TYPE_CHECKING:  # pragma: no cover
    from ..problem import AdmittanceProblem
    from .deployed import DeployedController
    from .native import NativeRuntime

__all__ = ["run_steps",
    "GuardSettings", "PortMap", "port_map", "Runtime", "RuntimeRun", "STATUS_BITS", "STATUS_START", "STATUS_INPUT",
    "STATUS_PERIOD", "STATUS_PASSIVITY", "STATUS_DAMPER_LIMIT", "STATUS_SATURATED", "STATUS_RATE_LIMITED",
    "DEFAULT_PERIOD_TOLERANCE", "status_names",
]

Matrix = NDArray[np.float64]

#: First step after ``init``/``reset``: the bumpless start.
STATUS_START = 0x01
#: A non-finite input: state and previous torque held.
STATUS_INPUT = 0x02
#: The measured period is outside the tolerance: state and previous torque held.
STATUS_PERIOD = 0x04
#: The passivity controller's damper acted (the port's energy was negative).
STATUS_PASSIVITY = 0x08
#: The damper was capped at ``alpha_max``: part of the deficit is left for the next samples.
STATUS_DAMPER_LIMIT = 0x10
#: A torque was clipped at its limit.
STATUS_SATURATED = 0x20
#: A torque change was clipped at the rate limit.
STATUS_RATE_LIMITED = 0x40

#: Name -> bit of the status word (the C header documents the same macros, ``ADMITTANCE_STATUS_<NAME>``).
STATUS_BITS = {"START": STATUS_START, "INPUT": STATUS_INPUT, "PERIOD": STATUS_PERIOD,
               "PASSIVITY": STATUS_PASSIVITY, "DAMPER_LIMIT": STATUS_DAMPER_LIMIT,
               "SATURATED": STATUS_SATURATED, "RATE_LIMITED": STATUS_RATE_LIMITED}

#: Relative period deviation tolerated by default: a lost sample (``dt = 2 T``) is held, jitter of
#: half a period is not.
DEFAULT_PERIOD_TOLERANCE = 0.5


def status_names(status: int) -> list[str]:
    """The names of the bits set in a status word.

    Parameters
    ----------
    status
        A status word of :meth:`Runtime.step` or of the C step function.

    Returns
    -------
    list of str
        Names from :data:`STATUS_BITS`, in bit order.

    Examples
    --------
    >>> status_names(STATUS_START | STATUS_SATURATED)
    ['START', 'SATURATED']
    """
    return [name for name, bit in STATUS_BITS.items() if status & bit]


@dataclass(frozen=True)
class GuardSettings:
    """The ``[guard]`` table: limits of the run-time guard (the guard itself is always on).

    Parameters
    ----------
    torque_limit
        ``|u_i| <= torque_limit_i`` [N·m, or N for a prismatic joint]: one number or one per
        control; ``None`` for no saturation.
    torque_rate_limit
        ``|u_i[k] - u_i[k-1]| <= torque_rate_limit_i * dt`` [N·m/s]; ``None`` for no limit.
    period_tolerance
        Relative deviation of the measured period from the design period beyond which a
        step holds the state (in ``(0, 1]``).
    """

    torque_limit: tuple[float, ...] | None = None
    torque_rate_limit: tuple[float, ...] | None = None
    period_tolerance: float = DEFAULT_PERIOD_TOLERANCE

    def __post_init__(self) -> None:
        for key in ("torque_limit", "torque_rate_limit"):
            value = getattr(self, key)
            if value is not None:
                object.__setattr__(self, key, positive_numbers(f"guard.{key}", value))
        tol = relative_tolerance("guard.period_tolerance", self.period_tolerance, 1e-6, 1.0,
                                 "a fraction of the design period")
        object.__setattr__(self, "period_tolerance", tol)

    @classmethod
    def from_table(cls, table: dict[str, Any]) -> "GuardSettings":
        """Settings from a parsed ``[guard]`` table (keys: ``torque_limit``, ``torque_rate_limit``,
        ``period_tolerance``).

        Parameters
        ----------
        table
            The TOML table (an empty one gives the defaults).

        Returns
        -------
        GuardSettings

        Raises
        ------
        InvalidInputError
            An unknown key or a bad value, naming the key.
        """
        known = {"torque_limit", "torque_rate_limit", "period_tolerance"}
        for key in table:
            if key not in known:
                raise InvalidInputError(f"unknown key guard.{key}; the keys are {', '.join(sorted(known))}")
        if "period_tolerance" in table and isinstance(table["period_tolerance"], bool):
            raise InvalidInputError(f"guard.period_tolerance must be a number; found {table['period_tolerance']!r}")
        return cls(table.get("torque_limit"), table.get("torque_rate_limit"),
                   table.get("period_tolerance", DEFAULT_PERIOD_TOLERANCE))


@dataclass(frozen=True)
class PortMap:
    """The interaction port seen from the measurements, for the passivity observer and controller.

    Attributes
    ----------
    position
        ``Pi`` (q2, p): the port position ``p = Pi y`` (its rate is ``z2 = Cd x``).
    force_to_torque
        ``G`` (m, q2): a port force ``f`` acts as the torques ``u = G f`` (``B3 G = B2``).
    damping_limit
        ``alpha_max`` [port force per port velocity]: ``1 / (T lambda_max(Cd B2))``.
    """

    position: Matrix
    force_to_torque: Matrix
    damping_limit: float


def port_map(problem: "AdmittanceProblem", period: float) -> PortMap | None:
    """The port map of a mechanical problem (``x = [q; dq/dt]``, ``y = C3q q``, ``z2 = Cv dq/dt``), else ``None``.

    Parameters
    ----------
    problem
        The design problem.
    period
        Sampling period [s] (for the damper's cap).

    Returns
    -------
    PortMap or None
        ``None`` when the port velocity is not the rate of a linear function of ``y``
        (no passivity observer is then possible from the measurements).
    """
    P = problem.plant
    n = P.n
    if n % 2 or P.p != n // 2:
        return None
    k = n // 2
    scale = max(1.0, float(np.abs(P.A).max()))
    tol = 1e-12
    kin_ok = (np.abs(P.A[:k, :k]).max() <= tol * scale and np.abs(P.A[:k, k:] - np.eye(k)).max() <= tol * scale)
    if not kin_ok or np.abs(P.C3[:, k:]).max() > 0 or np.abs(P.Cd[:, :k]).max() > 0:
        return None
    if np.abs(P.B2[:k]).max() > 0 or np.abs(P.B3[:k]).max() > 0:
        return None
    C3q = P.C3[:, :k]
    if np.linalg.cond(C3q) > 1e12:
        return None
    Pi = P.Cd[:, k:] @ np.linalg.inv(C3q)
    G, *_ = np.linalg.lstsq(P.B3[k:], P.B2[k:], rcond=None)
    if np.abs(P.B3[k:] @ G - P.B2[k:]).max() > 1e-10 * max(np.abs(P.B2).max(), 1e-300):
        return None  # the port force does not act through the actuators
    lam = float(np.linalg.eigvalsh((P.Cd @ P.B2 + (P.Cd @ P.B2).T) / 2).max())
    if not lam > 0:
        return None
    return PortMap(position=Pi, force_to_torque=np.asarray(G, dtype=float), damping_limit=1.0 / (period * lam))


@dataclass(frozen=True)
class RuntimeRun:
    """The outputs of :meth:`Runtime.run`.

    Attributes
    ----------
    u : (N, m) array
        Applied torques.
    status : (N,) int array
        Status word of each step.
    energy : (N,) array
        The observer's port energy ``E[k]`` after each step [J].
    dissipated : (N,) array
        The damper's cumulative dissipation ``sum alpha |v|^2 dt`` after each step [J].
    """

    u: Matrix
    status: NDArray[np.int64]
    energy: Matrix
    dissipated: Matrix = field(repr=False)


class Runtime:
    """The deployed controller with its run-time guard, stepped as the generated C code steps it.

    Parameters
    ----------
    controller
        The deployed controller (:func:`~admittance.export.deployed.deploy`).
    guard
        ``False`` runs the linear controller with the saturation alone (the C code compiled
        with ``-DADMITTANCE_GUARD=0``).

    Examples
    --------
    >>> from admittance.examples import paper
    >>> from admittance.export import deploy
    >>> from admittance.synthesis import design
    >>> rt = Runtime(deploy(design(paper(), gamma=11.0), 1000.0, measure_float=False))
    >>> u = rt.step([0.0], [1.0])
    >>> status_names(rt.status)
    ['START']
    """

    def __init__(self, controller: "DeployedController", *, guard: bool = True) -> None:
        K = controller
        self.controller = K
        self.guard = bool(guard)
        self.A, self.B, self.C, self.D = K.A, K.B, K.C, K.D
        self.period = K.period
        self.port = K.port
        self.u_min, self.u_max = K.u_min, K.u_max
        self.rate_limit = K.torque_rate_limit
        self.tolerance = K.guard.period_tolerance
        self.reset()

    def reset(self) -> None:
        """Back to the initial state; the next step is a bumpless start."""
        K = self.controller
        self.x = K.x0.astype(float).copy()
        self.u_prev = np.zeros(self.C.shape[0])
        self.p_prev = np.zeros(0 if self.port is None else self.port.position.shape[0])
        self.w2_prev = np.zeros(self.controller.nw2)
        self.energy = 0.0
        self.dissipated = 0.0
        self.started = False
        self.status = 0

    def _linear(self, v: Matrix) -> Matrix:
        u = self.C @ self.x + self.D @ v
        self.x = self.A @ self.x + self.B @ v
        return u

    def step(self, y: ArrayLike, w2: ArrayLike, dt: float | None = None) -> Matrix:
        """One sample: the torques to apply now; the status word in :attr:`status`.

        Parameters
        ----------
        y
            Measurements ``y[k]`` (p,).
        w2
            Interaction force ``w2[k]`` (q2,).
        dt
            Measured time since the previous step [s]; the design period by default.

        Returns
        -------
        (m,) array
            The torques ``u[k]``.
        """
        K = self.controller
        y = np.asarray(y, dtype=float).reshape(-1)
        w2 = np.asarray(w2, dtype=float).reshape(-1)
        if y.shape != (K.ny,) or w2.shape != (K.nw2,):
            raise InvalidInputError(f"expected y ({K.ny},) and w2 ({K.nw2},); found {y.shape}, {w2.shape}")
        h = self.period if dt is None else float(dt)
        v = np.concatenate([y, w2])
        if not self.guard:
            u = self._linear(v)
            if self.u_min is not None and self.u_max is not None:
                u = np.minimum(np.maximum(u, self.u_min), self.u_max)
            self.status = 0
            return u
        status = 0
        first = not self.started
        if first:
            status |= STATUS_START
        if not (np.all(np.isfinite(v)) and math.isfinite(h)):
            self.status = status | STATUS_INPUT
            return self.u_prev.copy()
        if first:
            self.started = True
            self.u_prev = np.zeros_like(self.u_prev)
            if self.port is not None:
                self.p_prev = self.port.position @ y
                self.w2_prev = w2.copy()
        dp = np.zeros(0)
        if self.port is not None:
            p = self.port.position @ y
            dp = p - self.p_prev
            self.energy += float(((w2 + self.w2_prev) * 0.5) @ dp)
            self.p_prev = p
            self.w2_prev = w2.copy()
        if first:
            h = self.period
        elif not abs(h - self.period) <= self.tolerance * self.period:
            self.status = status | STATUS_PERIOD
            return self.u_prev.copy()
        u = self._linear(v)
        if self.port is not None and self.energy < 0:
            dd = float(dp @ dp)
            if dd > 0:
                alpha = -self.energy * h / dd
                if alpha > self.port.damping_limit:
                    alpha = self.port.damping_limit
                    status |= STATUS_DAMPER_LIMIT
                u = u + self.port.force_to_torque @ (-alpha * dp / h)
                self.dissipated += alpha * dd / h
                status |= STATUS_PASSIVITY
        if self.rate_limit is not None:
            step = self.rate_limit * h
            lo, hi = self.u_prev - step, self.u_prev + step
            if np.any(u < lo) or np.any(u > hi):
                status |= STATUS_RATE_LIMITED
            u = np.minimum(np.maximum(u, lo), hi)
        if self.u_min is not None and self.u_max is not None:
            if np.any(u < self.u_min) or np.any(u > self.u_max):
                status |= STATUS_SATURATED
            u = np.minimum(np.maximum(u, self.u_min), self.u_max)
        self.u_prev = u.copy()
        self.status = status
        return u

    def run(self, y: ArrayLike, w2: ArrayLike, dt: ArrayLike | None = None) -> RuntimeRun:
        """Step through input sequences from the present state.

        Parameters
        ----------
        y : (N, p) array
            Measurements.
        w2 : (N, q2) array
            Interaction forces.
        dt : (N,) array, optional
            Measured periods (the design period by default).

        Returns
        -------
        RuntimeRun
        """
        return run_steps(self, self.C.shape[0], y, w2, dt)


def run_steps(runtime: "Runtime | NativeRuntime", nu: int, y: ArrayLike, w2: ArrayLike,
              dt: ArrayLike | None = None) -> RuntimeRun:
    """Step ``runtime`` through input sequences from its present state (``run`` of both step functions).

    Parameters
    ----------
    runtime
        A :class:`Runtime` or a :class:`~admittance.export.native.NativeRuntime` (``step``, ``status``,
        ``energy``, ``dissipated``).
    nu
        Number of torques.
    y : (N, p) array
        Measurements.
    w2 : (N, q2) array
        Interaction forces.
    dt : (N,) array, optional
        Measured periods (the design period by default).

    Returns
    -------
    RuntimeRun
    """
    ys = np.atleast_2d(np.asarray(y, dtype=float))
    ws = np.atleast_2d(np.asarray(w2, dtype=float))
    if ys.shape[0] != ws.shape[0]:
        raise InvalidInputError(f"y and w2 must have one row per sample; found {ys.shape[0]} and {ws.shape[0]}")
    N = ys.shape[0]
    dts: Sequence[float | None] = [None] * N if dt is None else [float(v) for v in np.asarray(dt, dtype=float).reshape(-1)]
    if len(dts) != N:
        raise InvalidInputError(f"dt must have one entry per sample ({N}); found {len(dts)}")
    u = np.empty((N, nu))
    status = np.empty(N, dtype=np.int64)
    energy, diss = np.empty(N), np.empty(N)
    for k in range(N):
        u[k] = runtime.step(ys[k], ws[k], dts[k])
        status[k], energy[k], diss[k] = runtime.status, runtime.energy, runtime.dissipated
    return RuntimeRun(u, status, energy, diss)
