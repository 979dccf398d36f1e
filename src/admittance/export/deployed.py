"""The controller a robot runs: the sampled controller (11) at one rate, with its certificates.

:func:`deploy` takes a design and a rate, makes the sampled loop passive at that rate
(:func:`~admittance.export.rate.rate_aware_design`), and returns a
:class:`DeployedController`: the discrete-time matrices of
:func:`admittance.controller.sampled_controller` (the observer-consistent
discretization that keeps Theorem 2 (i), not a Tustin copy of (11)), signal names
and units, the initial state, optional saturation limits, the certificates, and the
SHA-256 hashes of the problem and of the controller, the wiring contract
(:func:`wiring`: each signal's unit, frame and offset, ``q0``, ``g(q0)``) and the
run-time guard's settings (:mod:`~admittance.export.runtime`). The JSON and C99 writers
(:mod:`~admittance.export.json`, :mod:`~admittance.export.c`) only format it.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
from numpy.typing import NDArray

from .._lti import SS
from ..exceptions import InvalidInputError
from ..provenance import problem_hash  # the one problem hash (design --json, export, report)
from .rate import RateDesign, rate_aware_design
from .runtime import GuardSettings, PortMap, port_map

if TYPE_CHECKING:  # pragma: no cover
    from .._lti import Sampled
    from ..envelope import EnvelopeCertificate
    from ..problem import AdmittanceProblem
    from ..simulation import Scenario
    from ..synthesis import Design

__all__ = ["DeployedController", "FloatDeviation", "deploy", "port_channels", "problem_hash", "scenario_inputs", "wiring",
           "environment_units", "PRECISIONS"]

Matrix = NDArray[np.float64]

#: Accepted arithmetic of the generated code.
PRECISIONS = ("double", "float")


def _hash_arrays(items: Sequence[tuple[str, Any]]) -> str:
    """SHA-256 over names, shapes and the exact IEEE-754 bytes of each array (row-major, little endian)."""
    h = hashlib.sha256()
    for name, value in items:
        if isinstance(value, str):
            h.update(f"{name}=str:{value};".encode())
            continue
        arr = np.ascontiguousarray(np.atleast_2d(np.asarray(value, dtype="<f8")))
        h.update(f"{name}={arr.shape};".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


@dataclass(frozen=True)
class FloatDeviation:
    """Measured deviation of single-precision arithmetic from double on a scenario.

    Attributes
    ----------
    max_abs
        ``max_k max_i |u_float[k, i] - u_double[k, i]|`` [units of ``u``].
    max_relative
        ``max_abs / max_k,i |u_double[k, i]|``.
    samples
        Number of samples compared.
    scenario
        What the inputs were.
    """

    max_abs: float
    max_relative: float
    samples: int
    scenario: str


@dataclass(frozen=True)
class DeployedController:
    """The sampled controller ``s[k+1] = A s[k] + B v[k]``, ``u[k] = sat(C s[k] + D v[k])``, ``v = [y; w2]``.

    Attributes
    ----------
    A, B, C, D
        Discrete-time matrices (:func:`admittance.controller.sampled_controller`).
    rate
        Sampling rate [Hz].
    inputs, input_units, outputs, output_units, states
        Signal names and units (inputs ``[y; w2]``, outputs ``u``).
    x0
        Initial state (zero: the loop at rest).
    u_min, u_max
        Saturation limits of ``u`` (per output), or ``None``.
    rate_design
        The rate-aware design behind it (its ``design``, sampled passivity, note).
    problem_sha256
        :func:`admittance.provenance.problem_hash` of the problem (the design JSON's
        ``provenance.problem_sha256``).
    float_deviation
        Measured single-precision deviation on the scenario, or ``None`` if not measured.
    wiring
        The wiring contract (:func:`wiring`): per signal its name, quantity, unit, frame
        and offset; ``q0``, ``g(q0)``, the frame and axes of a robot.
    guard
        The run-time guard's settings (:class:`~admittance.export.runtime.GuardSettings`).
    torque_rate_limit
        Per-control torque-rate limit [units of ``u`` per second], or ``None``.
    port
        The interaction port for the passivity observer, or ``None`` (no observer).
    envelope
        The deployed loop's certificate with the declared environment and deployment
        (:func:`admittance.envelope.certify_envelope`), or ``None`` when none was declared.
    """

    A: Matrix
    B: Matrix
    C: Matrix
    D: Matrix
    rate: float
    inputs: list[str]
    input_units: list[str]
    outputs: list[str]
    output_units: list[str]
    states: list[str]
    x0: Matrix
    u_min: Matrix | None
    u_max: Matrix | None
    rate_design: RateDesign
    problem_sha256: str
    float_deviation: FloatDeviation | None = field(default=None)
    wiring: dict[str, Any] = field(default_factory=dict)
    guard: GuardSettings = field(default_factory=GuardSettings)
    torque_rate_limit: Matrix | None = None
    port: PortMap | None = None
    envelope: EnvelopeCertificate | None = None

    @property
    def period(self) -> float:
        """Sampling period [s]."""
        return 1.0 / self.rate

    def sampled(self) -> "Sampled":
        """The deployed matrices as a :class:`~admittance._lti.Sampled` controller, for the simulations.

        :func:`admittance.simulation.simulate`, :func:`admittance.linear_simulation.simulate_linear` and
        :func:`admittance.robots.simulate.simulate_robot` take this (or the controller itself) and run
        exactly the matrices the generated code holds (without the run-time guard and saturation).

        Returns
        -------
        Sampled
        """
        from .._lti import Sampled

        return Sampled(SS(self.A, self.B, self.C, self.D), self.period)

    @property
    def ny(self) -> int:
        """Number of measurements ``y``."""
        return self.rate_design.design.problem.plant.p

    @property
    def nw2(self) -> int:
        """Number of interaction forces ``w2``."""
        return self.rate_design.design.problem.plant.q2

    @property
    def controller_sha256(self) -> str:
        """SHA-256 of the deployed matrices, rate, initial state and limits (what runs on the robot)."""
        items: list[tuple[str, Any]] = [("A", self.A), ("B", self.B), ("C", self.C), ("D", self.D),
                                        ("rate", self.rate), ("x0", self.x0)]
        if self.u_min is not None and self.u_max is not None:
            items += [("u_min", self.u_min), ("u_max", self.u_max)]
        if self.torque_rate_limit is not None:
            items.append(("torque_rate_limit", self.torque_rate_limit))
        if self.guard.period_tolerance != GuardSettings().period_tolerance:
            items.append(("period_tolerance", self.guard.period_tolerance))
        return _hash_arrays(items)

    def run(self, y: Matrix, w2: Matrix, precision: str = "double") -> Matrix:
        """Run the controller from ``x0`` on the input sequences, as the generated C code does.

        Parameters
        ----------
        y : (N, p) array
            Measurements at the samples.
        w2 : (N, q2) array
            Interaction forces at the samples.
        precision
            ``"double"``, or ``"float"`` (IEEE single precision, the C code's order of
            operations: each row accumulated left to right, states then inputs).

        Returns
        -------
        (N, m) array
            The controls ``u[k]``.
        """
        if precision not in PRECISIONS:
            raise InvalidInputError(f"precision must be one of {PRECISIONS}; found {precision!r}")
        y = np.atleast_2d(np.asarray(y, dtype=float))
        w2 = np.atleast_2d(np.asarray(w2, dtype=float))
        if y.shape[1] != self.ny or w2.shape[1] != self.nw2 or y.shape[0] != w2.shape[0]:
            raise InvalidInputError(f"expected y (N, {self.ny}) and w2 (N, {self.nw2}); found {y.shape}, {w2.shape}")
        v = np.hstack([y, w2])
        if precision == "double":
            M = np.vstack([np.hstack([self.C, self.D]), np.hstack([self.A, self.B])])
            m = self.C.shape[0]
            x = self.x0.copy()
            u = np.empty((len(v), m))
            for k in range(len(v)):
                out = M @ np.concatenate([x, v[k]])
                u[k], x = out[:m], out[m:]
            return self._saturate(u)
        f = np.float32
        Cf, Df, Af, Bf = (np.asarray(X, dtype=f) for X in (self.C, self.D, self.A, self.B))
        x = self.x0.astype(f)
        u = np.empty((len(v), self.C.shape[0]))
        vf = v.astype(f)  # the C code converts the double inputs to float first
        for k in range(len(v)):
            uk = np.zeros(Cf.shape[0], dtype=f)
            xn = np.zeros(Af.shape[0], dtype=f)
            for j in range(Af.shape[0]):  # same order as the C loops: states, then inputs
                uk = uk + Cf[:, j] * x[j]
                xn = xn + Af[:, j] * x[j]
            for j in range(vf.shape[1]):
                uk = uk + Df[:, j] * vf[k, j]
                xn = xn + Bf[:, j] * vf[k, j]
            u[k], x = uk.astype(float), xn
        return self._saturate(u)

    def _saturate(self, u: Matrix) -> Matrix:
        if self.u_min is None or self.u_max is None:
            return u
        return np.clip(u, self.u_min, self.u_max)

    def certificates(self) -> dict[str, Any]:
        """The design's guarantees at this rate, for the JSON file and the report."""
        rd = self.rate_design
        d = rd.design
        pas = d.admittance_passivity
        unchanged, central = d.theorem2_summary()
        s = rd.sampled
        out: dict[str, Any] = {
            "gamma": d.robust.gamma,
            "gamma_opt": d.robust.gamma_opt,
            "hinf_z1w1": d.robust.hinf_z1w1,
            **({"q_note": d.robust.note} if d.robust.note else {}),
            "hinf_z1w2": d.feedforward.hinf_z1w2,
            "hinf_z1w2_continuous_design": rd.hinf_z1w2_continuous_design,
            "continuous_passivity": {"passive": bool(pas.passive), "verdict": pas.verdict, "margin": float(pas.margin),
                                     "tolerance": float(pas.tolerance), "frequency": float(pas.frequency),
                                     "reason": pas.reason},
            "sampled_passivity": {"rate": s.rate, "stable": bool(s.stable), "spectral_radius": s.spectral_radius,
                                  "passive": bool(s.passive), "verdict": s.verdict, "margin": s.margin,
                                  "tolerance": s.tolerance, "frequency": s.frequency,
                                  "output": "sample-averaged velocity", "redesigned_for_rate": rd.redesigned,
                                  "note": rd.note},
            "theorem2": {"nominal_unchanged": unchanged, "equals_central": central, "rtol": d.theorem2.rtol,
                         "checks": d.theorem2.as_dict()},
        }
        if self.envelope is not None:  # only when declared: without it, the certificates are what they were
            out["envelope"] = self.envelope.as_dict()
        return out


def scenario_inputs(design: "Design", controller: DeployedController, scenario: "Scenario") -> tuple[Matrix, Matrix]:
    """The sampled inputs ``(y, w2)`` the deployed controller sees in ``scenario`` (noise free).

    The robot of :func:`admittance.simulation.simulate` is run in closed loop with the
    deployed controller; ``y[k] = C3 x(t_k)`` and ``w2[k] = τ(t_k)``.

    Parameters
    ----------
    design
        The design (a mechanical problem).
    controller
        The deployed controller.
    scenario
        The scenario; its rate is replaced by the controller's.

    Returns
    -------
    (y, w2) : (N, p) and (N, q2) arrays
    """
    from .._lti import Sampled
    from ..simulation import simulate

    sc = replace(scenario, rate=controller.rate, noise=0.0)
    K = Sampled(SS(controller.A, controller.B, controller.C, controller.D), controller.period)
    sim = simulate(design.problem, {"deployed": K}, sc)
    P = design.problem.plant
    x = np.hstack([sim.q["deployed"], sim.dq["deployed"]])
    return x @ P.C3.T, sim.tau


def _limits(value: float | Sequence[float] | None, m: int, name: str) -> Matrix | None:
    if value is None:
        return None
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.size == 1:
        arr = np.full(m, float(arr[0]))
    if arr.shape != (m,) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be one finite number or {m} of them; found {value!r}")
    return arr


def _axis_units(axis: str) -> tuple[str, str, str]:
    """(force, position, velocity) units of a Cartesian axis (:data:`admittance.robots.units.AXIS_UNITS`)."""
    from ..robots.units import axis_units

    return axis_units(axis)


def _joint_units(setup: Any, k: int) -> list[tuple[str, str]]:
    """(position, effort) unit of each joint (:func:`admittance.robots.units.joint_units`)."""
    from ..robots.units import joint_units

    return joint_units(None if setup is None else setup.robot.model, k)


def wiring(problem: "AdmittanceProblem") -> dict[str, Any]:
    """The wiring contract of a problem's controller: what each input and output is, in which unit and frame.

    Parameters
    ----------
    problem
        The design problem.

    Returns
    -------
    dict
        ``y``, ``w2``, ``u``: one entry per signal (``index``, ``name``, ``quantity``, ``unit``);
        ``y_offset`` (``"q - q0"``, ``"q"`` or ``null`` for a raw model), ``u_offset``
        (``"g(q0)"``: apply ``tau = g(q0) + u``; ``null``: apply ``u``), ``q0``, ``g_q0``,
        ``joints``, ``frame``, ``axes``, ``wrench_axes`` and ``port`` (the port velocity
        ``z2`` the passivity certificate and the run-time guard use, with its units).
    """
    from ..robots.problem import RobotSetup

    P = problem.plant
    setup = problem.metadata.get("robot")
    setup = setup if isinstance(setup, RobotSetup) else None
    cart = problem.metadata.get("cartesian")
    mech = problem.metadata.get("mechanics")
    if setup is None and cart is None and mech is None:
        raw = "as defined by the state-space model (no physical units known)"
        return {
            "y": [{"index": i, "name": f"y[{i}]", "quantity": f"measurement y = C3 x + D31 w1, {raw}", "unit": ""}
                  for i in range(P.p)],
            "w2": [{"index": i, "name": f"w2[{i}]", "quantity": f"interaction input, {raw}", "unit": ""}
                   for i in range(P.q2)],
            "u": [{"index": i, "name": f"u[{i}]", "quantity": f"control input, {raw}", "unit": ""} for i in range(P.m)],
            "y_offset": None, "u_offset": None, "q0": None, "g_q0": None, "joints": None, "frame": None,
            "axes": None, "wrench_axes": None,
            "port": {"velocity": "z2 = Cd x", "units": [""] * P.q2},
        }
    k = P.m
    units = _joint_units(setup, k)
    lin = None if setup is None else setup.linearization
    joints = [f"joint{i}" for i in range(k)] if lin is None else list(lin.joint_names)
    robot = lin is not None
    ypos = "joint position minus its design pose, q - q0" if robot else "joint position of the linear model, q"
    uq = ("joint torque on top of the holding torque: apply tau = g(q0) + u" if robot
          else "actuator joint torque: apply tau = u")
    y = [{"index": i, "name": joints[i], "quantity": ypos, "unit": units[i][0]} for i in range(P.p)]
    u = [{"index": i, "name": joints[i], "quantity": uq, "unit": units[i][1]} for i in range(P.m)]
    axes = None
    frame = None if lin is None else lin.frame
    if cart is not None:
        axes = list(cart["axes"])
        where = f"at the origin of frame {frame!r}" if frame else "at the interaction frame"
        w2 = [{"index": i, "name": a, "unit": _axis_units(a)[0],
               "quantity": (f"{'force' if a in ('x', 'y', 'z') else 'moment'} applied on the robot {where}, "
                            f"along world axis {a[-1]} (pinocchio LOCAL_WORLD_ALIGNED)")}
              for i, a in enumerate(axes)]
        port_units = [_axis_units(a)[2] for a in axes]
        port = (f"z2 = J_s(q0) dq/dt: the frame's {'twist' if any(a.startswith('r') for a in axes) else 'velocity'} "
                f"on the selected axes, world axes")
    else:
        w2 = [{"index": i, "name": joints[i], "unit": units[i][1],
               "quantity": "external torque applied on the joint by the person or the environment"}
              for i in range(P.q2)]
        port_units = [f"{units[i][0]}/s" for i in range(P.q2)]
        port = "z2 = dq/dt: the joint velocities"
    return {
        "y": y, "w2": w2, "u": u,
        "y_offset": "q - q0" if robot else "q",
        "u_offset": "g(q0)" if robot else None,
        "q0": None if lin is None else np.asarray(lin.pose, dtype=float).tolist(),
        "g_q0": None if lin is None else np.asarray(lin.gravity_torque, dtype=float).tolist(),
        "joints": joints, "frame": frame, "axes": axes,
        "wrench_axes": None if axes is None else "world axes at the frame origin (LOCAL_WORLD_ALIGNED)",
        "port": {"velocity": port, "units": port_units,
                 "power": "w2 . z2 = power flowing into the robot from the person or the environment"},
    }


def port_channels(problem: "AdmittanceProblem") -> tuple[list[str], str]:
    """The interaction channels' names and the admittance's unit, for figures: ``(["x", "z"], "m/s per N")``.

    Parameters
    ----------
    problem
        The design problem.

    Returns
    -------
    names, unit
        One name per channel of ``w2`` (an axis, a joint name, ``w2[i]`` for a raw model) and the
        unit of ``T_z2w2`` (several joined by ``", "`` when the axes mix translations and rotations;
        ``""`` for a raw model).
    """
    from ..robots.units import admittance_unit

    w = wiring(problem)
    names = [sig["name"] for sig in w["w2"]]
    units = [admittance_unit(sig["unit"], v) for sig, v in zip(w["w2"], w["port"]["units"])]
    seen = [u for i, u in enumerate(units) if u and u not in units[:i]]
    return names, ", ".join(seen)
#: Units of an environment's mass, damping and stiffness on a port, by the port velocity's unit.
_ENVIRONMENT_UNITS = {"rad/s": {"mass": "kg·m²", "damping": "N·m·s/rad", "stiffness": "N·m/rad"},
                      "m/s": {"mass": "kg", "damping": "N·s/m", "stiffness": "N/m"}}


def environment_units(wire: dict[str, Any]) -> dict[str, str]:
    """Units of the environment's mass, damping and stiffness on the ports (empty when unknown or mixed).

    Parameters
    ----------
    wire
        The wiring contract (:func:`wiring`).

    Returns
    -------
    dict
        ``{"mass", "damping", "stiffness"}``: ``kg·m²``, ``N·m·s/rad``, ``N·m/rad`` on rotational
        ports, ``kg``, ``N·s/m``, ``N/m`` on translational ones.
    """
    units = set(wire["port"]["units"])
    if len(units) == 1 and (u := units.pop()) in _ENVIRONMENT_UNITS:
        return dict(_ENVIRONMENT_UNITS[u])
    return {"mass": "", "damping": "", "stiffness": ""}


def deploy(
    design: "Design",
    rate: float,
    *,
    u_max: float | Sequence[float] | None = None,
    u_min: float | Sequence[float] | None = None,
    scenario: "Scenario | None" = None,
    measure_float: bool = True,
    guard: GuardSettings | None = None,
) -> DeployedController:
    """The controller to deploy at ``rate`` Hz, passive there, with its certificates.

    Parameters
    ----------
    design
        A continuous design (:func:`admittance.design`).
    rate
        Sampling rate [Hz].
    u_max, u_min
        Optional saturation of ``u`` (one number for every output, or one per output);
        ``u_min`` defaults to ``-u_max``.
    scenario
        Scenario for the single-precision measurement (Section IV's by default);
        ignored for a non-mechanical problem.
    measure_float
        Measure the single-precision deviation on the scenario.
    guard
        The run-time guard's limits (the config's ``[guard]`` table); its
        ``torque_limit`` saturates ``u`` too (the tighter of it and ``u_max`` applies).

    Returns
    -------
    DeployedController

    Raises
    ------
    InvalidInputError
        A bad rate or bad limits.
    RateInfeasibleError
        No feed-forward makes the sampled loop passive at ``rate``.
    """
    rd = rate_aware_design(design, rate)
    d = rd.design
    P = d.problem.plant
    S = d.sampled_controller(rd.rate)
    A, B, C, D = (np.array(M, dtype=float) for M in S.system)
    mech = d.problem.metadata.get("mechanics")
    g = guard or GuardSettings()
    wire = wiring(d.problem)
    nq = A.shape[0] - P.n - d.problem.nd
    hi = _limits(u_max, P.m, "u_max")
    lo = _limits(u_min, P.m, "u_min") if u_min is not None else (None if hi is None else -hi)
    if hi is not None and lo is not None and not np.all(lo < hi):
        raise InvalidInputError(f"u_min must be below u_max for every output; found {lo} and {hi}")
    if (hi is None) != (lo is None):
        raise InvalidInputError("give u_max (and optionally u_min) for a saturation, not u_min alone")
    tl = _limits(g.torque_limit, P.m, "guard.torque_limit")
    if tl is not None:
        hi = tl if hi is None else np.minimum(hi, tl)
        lo = -tl if lo is None else np.maximum(lo, -tl)
        if not np.all(lo < hi):
            raise InvalidInputError(f"u_min must be below guard.torque_limit for every output; found {lo} and {hi}")
    dep = DeployedController(
        A=A, B=B, C=C, D=D, rate=rd.rate,
        inputs=[f"y[{i}]" for i in range(P.p)] + [f"w2[{i}]" for i in range(P.q2)],
        input_units=[s_["unit"] for s_ in wire["y"]] + [s_["unit"] for s_ in wire["w2"]],
        outputs=[f"u[{i}]" for i in range(P.m)], output_units=[s_["unit"] for s_ in wire["u"]],
        states=[f"xi[{i}]" for i in range(P.n)] + [f"xi_d[{i}]" for i in range(d.problem.nd)]
        + [f"x_q[{i}]" for i in range(nq)],
        x0=np.zeros(A.shape[0]), u_min=lo, u_max=hi, rate_design=rd, problem_sha256=problem_hash(d.problem),
        wiring=wire, guard=g, torque_rate_limit=_limits(g.torque_rate_limit, P.m, "guard.torque_rate_limit"),
        port=port_map(d.problem, 1.0 / rd.rate))
    if measure_float and mech is not None:
        from ..simulation import Scenario

        sc = scenario or Scenario()
        y, w2 = scenario_inputs(d, dep, sc)
        ud, uf = dep.run(y, w2, "double"), dep.run(y, w2, "float")
        err = float(np.abs(uf - ud).max())
        peak = float(np.abs(ud).max())
        dep = replace(dep, float_deviation=FloatDeviation(
            err, err / peak if peak > 0 else math.inf, len(y),
            f"Section IV scenario ({sc.duration:g} s at {rd.rate:g} Hz, no noise)"))
    return dep
