"""Time-domain simulation of Section IV: sampled controllers against the nonlinear robot.

The robot is the mechanical model of the problem, ``M q'' + B q' + K q = u + d + τ``,
with the disturbance of Section IV acting from ``t = onset``:

    d = gravity · sin(q) + step + pulse(amplitude, period, width),

where ``sin(q)`` acts on the true joint angle (a nonlinear term the design never
saw). Controllers run as deployed: discretized at ``rate`` (Tustin's bilinear
map, which preserves stability and positive realness of the controller, or a
zero-order-hold equivalent), sampling ``y = q + noise`` and ``τ`` at ``t_k``
and holding ``u`` constant over the sample (zero-order hold).

Between samples the robot is integrated with an exponential integrator: the
linear dynamics and the sinusoidal force ``τ(t)`` exactly (matrix exponentials
of the system augmented with the force's oscillator), the nonlinear term
``gravity·sin(q(t))`` with a first-order hold between the integration points
(a predictor–corrector, second-order accurate), and the step and pulse
exactly when their edges fall on integration points (a part switched on
inside a step acts from that step's midpoint). ``substeps`` divides the
sample into smaller integration steps; the tests check that doubling it
changes the metrics by far less than 0.1 %.

All controllers are simulated together, batched, so that the loop over time is
paid once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ._lti import SS, Sampled, discretize, hold_matrices
from ._threads import problem_order, with_blas_policy
from .exceptions import InvalidInputError
from .problem import AdmittanceProblem
from .tolerances import MAX_STEPS

__all__ = ["Scenario", "SimulationResult", "Sampled", "as_sampled", "simulate", "discretize", "mechanics", "METRIC_KEYS",
           "DIVERGENCE_LIMIT"]

Matrix = NDArray[np.float64]


METRIC_KEYS = ("rms_position_before", "rms_position_after", "rms_velocity_before", "rms_velocity_after", "peak_u")


@dataclass(frozen=True)
class Scenario:
    """The interaction and disturbance scenario (Section IV by default).

    Parameters
    ----------
    duration
        Simulated time [s].
    rate
        Controller sampling rate [Hz].
    force_amplitude, force_frequency
        Interaction force ``τ = amplitude · sin(2π · frequency · t)`` [N·m, Hz]
        on every joint; the paper's ``4 sin(π t)`` is (4, 0.5).
    onset
        Time at which the disturbance starts [s].
    gravity
        Amplitude of the nonlinear term ``gravity · sin(q)`` [N·m].
    step
        Constant disturbance [N·m].
    pulse_amplitude, pulse_period, pulse_width
        Pulse train [N·m], period [s] and duty cycle (fraction of the period),
        starting high at ``onset``.
    noise
        Standard deviation of the angle-sensor noise [rad] (0: none).
    seed
        Seed of the noise generator.
    substeps
        Integration steps per sample.
    """

    duration: float = 20.0
    rate: float = 1000.0
    force_amplitude: float = 4.0
    force_frequency: float = 0.5
    onset: float = 10.0
    gravity: float = 20.0
    step: float = -60.0
    pulse_amplitude: float = 90.0
    pulse_period: float = 0.6
    pulse_width: float = 0.5
    noise: float = 0.0
    seed: int = 0
    substeps: int = 1

    def __post_init__(self) -> None:
        for name in ("duration", "rate", "pulse_period"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidInputError(f"{name} must be a positive finite number; found {v!r}")
        for name in ("force_amplitude", "force_frequency", "onset", "gravity", "step", "pulse_amplitude", "noise"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise InvalidInputError(f"{name} must be a finite number; found {v!r}")
        if self.noise < 0:
            raise InvalidInputError(f"noise must be >= 0; found {self.noise!r}")
        if not 0 <= self.pulse_width <= 1:
            raise InvalidInputError(f"pulse_width must be between 0 and 1; found {self.pulse_width!r}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise InvalidInputError(f"substeps must be a positive integer; found {self.substeps!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise InvalidInputError(f"seed must be a non-negative integer; found {self.seed!r}")
        samples = self.duration * self.rate * self.substeps
        if not math.isfinite(samples) or samples > MAX_STEPS:
            raise InvalidInputError(
                f"duration * rate * substeps = {samples:.3g} integration steps; at most {MAX_STEPS:.0e} are allowed "
                "(shorten the duration or lower the rate)")
        if round(self.duration * self.rate) < 2:
            raise InvalidInputError("duration * rate must give at least 2 samples")
        from .validation import below_nyquist

        below_nyquist("force_frequency", abs(self.force_frequency), self.rate)
        from .limits import PARAMETER_MAX

        if self.noise > PARAMETER_MAX:
            raise InvalidInputError(
                f"noise = {self.noise:.6g} rad is outside the accepted range [0, {PARAMETER_MAX:.0e}] "
                "(a standard deviation beyond it overflows the simulated loop)")
        last = (round(self.duration * self.rate) - 1) / self.rate  # time of the last sample
        if not 0 < self.onset <= last:
            raise InvalidInputError(
                f"onset = {self.onset:g} s is outside the run: the metrics compare the errors before and "
                f"after the disturbance's onset, so it must lie in (0, {last:g}] s (the last sample of "
                f"duration = {self.duration:g} s); lengthen the duration or move the onset")

    def force(self, t: NDArray[np.floating[Any]]) -> NDArray[np.floating[Any]]:
        """Interaction force ``τ(t)`` (same on every joint)."""
        return self.force_amplitude * np.sin(2 * np.pi * self.force_frequency * t)

    def held_disturbance(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Step plus pulse at ``t`` (zero before the onset), the part of ``d`` independent of ``q``."""
        t = np.asarray(t, dtype=float)
        after = t >= self.onset
        phase = np.mod(t - self.onset, self.pulse_period) / self.pulse_period
        pulse = np.where(phase < self.pulse_width, self.pulse_amplitude, 0.0)
        return np.where(after, self.step + pulse, 0.0)

    def to_dict(self) -> dict[str, Any]:
        """The scenario's parameters, for reports."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


#: A joint angle [rad] or velocity [rad/s] beyond this magnitude means the sampled loop has diverged
#: (no joint gets there physically; left running, the state overflows to inf and the metrics to NaN).
DIVERGENCE_LIMIT = 1e12


@dataclass(frozen=True)
class SimulationResult:
    """Time series and metrics of one simulation run.

    Attributes
    ----------
    time : (N,) array
        Sample times [s].
    q_desired, dq_desired : (N, k) arrays
        Desired joint angle [rad] and velocity [rad/s] (the desired model driven by τ).
    tau : (N, k) array
        Interaction force [N·m] at the samples.
    disturbance : dict of name -> (N, k) arrays
        The disturbance applied to each controller's robot [N·m] over each sample.
    q, dq, u : dict of name -> (N, k) arrays
        Joint angle, velocity and control input [N·m] for each controller.
    metrics : dict of name -> dict
        ``rms_position_before/after`` [rad], ``rms_velocity_before/after``
        [rad/s] of ``q - q_d`` and ``q' - q_d'`` before and after the onset,
        and ``peak_u`` [N·m]; ``None`` for a controller whose loop diverged.
    scenario : Scenario
    diverged : dict of name -> float
        Controllers whose loop diverged (a state beyond :data:`DIVERGENCE_LIMIT`), with the time [s]
        at which it was detected; their time series are ``nan`` from then on.
    """

    time: NDArray[np.floating[Any]]
    q_desired: Matrix
    dq_desired: Matrix
    tau: Matrix
    disturbance: dict[str, Matrix]
    q: dict[str, Matrix]
    dq: dict[str, Matrix]
    u: dict[str, Matrix]
    metrics: dict[str, dict[str, float | None]]
    scenario: Scenario = field(repr=False)
    diverged: dict[str, float] = field(default_factory=dict)


def _sine_response(A: Matrix, B: Matrix, amplitude: float, omega: float, h: float, t: NDArray[np.floating[Any]]
                   ) -> Matrix:
    """Exact contribution ``∫ e^{A(h-s)} B τ(t_i + s) ds`` of ``τ = amplitude · sin(omega t)`` over each step.

    The sinusoid is the output of the oscillator ``w' = [[0, ω], [-ω, 0]] w``,
    ``w = [sin ωt; cos ωt]``; one matrix exponential of the augmented system gives
    the coupling block ``Ψ`` with ``x(t_i + h) = e^{Ah} x(t_i) + Ψ w(t_i)``.
    Returns an array of shape ``(len(t), n)``.
    """
    n, k = B.shape
    Om = np.array([[0.0, omega], [-omega, 0.0]])
    coupling = amplitude * B.sum(axis=1, keepdims=True) @ np.array([[1.0, 0.0]])  # τ on every joint
    M = np.block([[A, coupling], [np.zeros((2, n)), Om]])
    Psi = sla.expm(M * h)[:n, n:]
    W = np.stack([np.sin(omega * t), np.cos(omega * t)], axis=1)
    return W @ Psi.T


def as_sampled(controller: Any) -> Any:
    """A controller as the simulations take it: a deployed controller (anything with a ``sampled()`` method,
    :meth:`admittance.export.DeployedController.sampled`) becomes its :class:`Sampled` matrices; anything
    else is returned as it is.

    Parameters
    ----------
    controller
        A continuous :class:`SS`, a :class:`Sampled`, or a deployed controller.

    Returns
    -------
    SS or Sampled
    """
    to_sampled = getattr(controller, "sampled", None)
    return to_sampled() if callable(to_sampled) else controller


def mechanics(problem: AdmittanceProblem) -> dict[str, Matrix]:
    """The joint matrices of a mechanical problem; a clear error for a raw state-space one.

    Parameters
    ----------
    problem : AdmittanceProblem
        A problem built from a mechanical model.
    """
    mech = problem.metadata.get("mechanics")
    if mech is None:
        raise InvalidInputError(
            "simulation needs a mechanical model (model = \"joint\" or \"joints\"): the disturbance d = gravity·sin(q) + ... "
            "is defined on joint torques, which a raw state-space plant does not identify"
        )
    return mech


@with_blas_policy(problem_order)
def simulate(
    problem: AdmittanceProblem,
    controllers: Mapping[str, SS],
    scenario: Scenario | None = None,
    *,
    method: str = "tustin",
) -> SimulationResult:
    """Simulate continuous-time controllers, sampled, against the nonlinear robot.

    Parameters
    ----------
    problem
        A mechanical problem (:func:`~admittance.builders.joint_problem` or
        :func:`~admittance.builders.joints_problem`).
    controllers
        Name -> controller with inputs ``[y; τ]`` and output ``u``: a
        continuous-time :class:`SS` (discretized here by ``method``), a
        :class:`Sampled` discrete-time one at the scenario's rate, or a deployed
        controller (:class:`admittance.export.DeployedController`: the exported matrices).
    scenario
        The scenario; the paper's by default.
    method
        Controller discretization, ``"tustin"`` or ``"zoh"``.

    Returns
    -------
    SimulationResult
    """
    sc = scenario or Scenario()
    mech = mechanics(problem)
    P, Dm = problem.plant, problem.desired
    k = mech["inertia"].shape[0]
    n, m, p = P.n, P.m, P.p
    if not controllers:
        raise InvalidInputError("no controller to simulate")
    Ts = 1.0 / sc.rate
    N = int(round(sc.duration * sc.rate))
    h = Ts / sc.substeps
    names = list(controllers)
    J = len(names)

    # Robot: x' = A x + Bf f with the generalized joint force f = u + d + τ (B2 = B3 = Bf).
    Bf = P.B3
    Phi, G0, G1 = hold_matrices(P.A, Bf, h)
    PhiD = sla.expm(Dm.Ad * h)

    # Controllers, discretized, stacked into one block-diagonal system with the shared input τ.
    disc = []
    for nm in names:
        K = as_sampled(controllers[nm])
        if isinstance(K, Sampled):
            if abs(K.period - Ts) > 1e-12 * Ts:
                raise InvalidInputError(f"controller {nm!r} is sampled at {1 / K.period:g} Hz, the scenario at {sc.rate:g} Hz")
            disc.append(K.system)
        else:
            disc.append(discretize(K, Ts, method))
    for nm, K in zip(names, disc):
        if K.B.shape[1] != p + k or K.C.shape[0] != m:
            raise InvalidInputError(f"controller {nm!r} must have inputs [y; tau] ({p + k}) and outputs u ({m})")
    Ak = sla.block_diag(*[K.A for K in disc])
    Cu = sla.block_diag(*[K.C for K in disc])
    By = sla.block_diag(*[K.B[:, :p] for K in disc])
    Dy = sla.block_diag(*[K.D[:, :p] for K in disc])
    Bt = np.vstack([K.B[:, p:] for K in disc])
    Dt = np.vstack([K.D[:, p:] for K in disc])
    nK = Ak.shape[0]
    # One linear map gives [u; x_k+] from [x_k; robots; noise; τ] (y = C3 x + noise for each robot).
    C3all = np.kron(np.eye(J), P.C3)
    ctrl = np.block([[Cu, Dy @ C3all, Dy, Dt], [Ak, By @ C3all, By, Bt]])
    PhiJ, G0J, G1J = (np.kron(np.eye(J), M) for M in (Phi, G0, G1))
    pos = (np.arange(J)[:, None] * n + np.arange(k)[None, :]).ravel()  # joint angles in the stacked state

    # Everything that does not depend on the state, precomputed per integration point.
    t_fine = np.arange(N * sc.substeps + 1) * h
    tau1 = sc.force(t_fine)
    omega = 2 * np.pi * sc.force_frequency
    tau_x = _sine_response(P.A, Bf, sc.force_amplitude, omega, h, t_fine[:-1])  # exact effect of τ on x
    tau_xd = _sine_response(Dm.Ad, Dm.Bd, sc.force_amplitude, omega, h, t_fine[:-1])
    tau_X = np.tile(tau_x, (1, J))
    held = sc.held_disturbance(t_fine[:-1] + h / 2)  # value on each step (same on every joint)
    # Gravity is on during a step if the step's midpoint is past the onset (as for the step and pulse):
    # its value at the step's end is the left limit, so a step ending at the onset sees no ramp.
    gravity_on = (t_fine[:-1] + h / 2 >= sc.onset).astype(float) * sc.gravity
    rng = np.random.default_rng(sc.seed)
    noise = sc.noise * rng.standard_normal((N, J * p)) if sc.noise > 0 else np.zeros((N, J * p))

    # Desired model (linear, driven by τ only): exact.
    xd = np.zeros(n)
    xd_hist = np.zeros((N, n))
    for i in range(N):
        xd_hist[i] = xd
        for s in range(i * sc.substeps, (i + 1) * sc.substeps):
            xd = PhiD @ xd + tau_xd[s]

    X = np.zeros(J * n)  # robot states, stacked per controller
    Xk = np.zeros(nK)
    k_off = np.cumsum([0] + [K.A.shape[0] for K in disc])  # controller j's states: Xk[k_off[j]:k_off[j+1]]
    diverged: dict[int, int] = {}  # controller -> first sample at which its loop had diverged
    x_hist = np.zeros((N, J * n))
    u_hist = np.zeros((N, J * m))
    d_hist = np.zeros((N, J * k))
    z = np.zeros(nK + J * n + J * p + k)
    for i in range(N):
        s0 = i * sc.substeps
        if not np.abs(X).max() <= DIVERGENCE_LIMIT or not np.abs(Xk).max(initial=0.0) <= DIVERGENCE_LIMIT:
            for j in range(J):
                if j not in diverged and not (np.abs(X[j * n:(j + 1) * n]).max() <= DIVERGENCE_LIMIT
                                              and np.abs(Xk[k_off[j]:k_off[j + 1]]).max(initial=0.0)
                                              <= DIVERGENCE_LIMIT):
                    diverged[j] = i
                    # Park the diverged loop at zero so that it cannot overflow; its series are masked below.
                    X[j * n:(j + 1) * n] = 0.0
                    Xk[k_off[j]:k_off[j + 1]] = 0.0
        x_hist[i] = X
        z[:nK], z[nK : nK + J * n], z[nK + J * n : -k], z[-k:] = Xk, X, noise[i], tau1[s0]
        w = ctrl @ z
        U, Xk = w[: J * m], w[J * m :]
        u_hist[i] = U
        d_hist[i] = held[s0] + gravity_on[s0] * np.sin(X[pos])  # d over the coming sample
        for s in range(s0, s0 + sc.substeps):
            # τ exactly; u, step and pulse held; g sin q(t) by a first-order hold (predictor-corrector).
            g = gravity_on[s]
            f0 = U + held[s] + g * np.sin(X[pos])
            Xp = PhiJ @ X + G0J @ f0 + tau_X[s]
            X = Xp + G1J @ (g * (np.sin(Xp[pos]) - np.sin(X[pos]))) if g else Xp
    for j, i0 in diverged.items():
        x_hist[i0:, j * n:(j + 1) * n] = np.nan
        u_hist[i0:, j * m:(j + 1) * m] = np.nan
        d_hist[i0:, j * k:(j + 1) * k] = np.nan
    x_hist = x_hist.reshape(N, J, n)
    q_hist = x_hist[:, :, :k].transpose(0, 2, 1)
    dq_hist = x_hist[:, :, k:].transpose(0, 2, 1)
    u_hist = u_hist.reshape(N, J, m).transpose(0, 2, 1)
    d_hist = d_hist.reshape(N, J, k).transpose(0, 2, 1)

    time = np.arange(N) * Ts
    qd, dqd = xd_hist[:, :k], xd_hist[:, k:]
    before, after = time < sc.onset, time >= sc.onset

    def rms(e: Matrix, mask: NDArray[np.bool_]) -> float:
        return float(np.sqrt(np.mean(e[mask] ** 2))) if mask.any() else float("nan")

    out_q, out_dq, out_u, out_d, metrics = {}, {}, {}, {}, {}
    for j, nm in enumerate(names):
        out_q[nm], out_dq[nm], out_u[nm], out_d[nm] = q_hist[:, :, j], dq_hist[:, :, j], u_hist[:, :, j], d_hist[:, :, j]
        if j in diverged:
            metrics[nm] = dict.fromkeys(METRIC_KEYS)
            continue
        eq, edq = out_q[nm] - qd, out_dq[nm] - dqd
        metrics[nm] = {
            "rms_position_before": rms(eq, before),
            "rms_position_after": rms(eq, after),
            "rms_velocity_before": rms(edq, before),
            "rms_velocity_after": rms(edq, after),
            "peak_u": float(np.abs(out_u[nm]).max()),
        }
    return SimulationResult(
        time=time, q_desired=qd, dq_desired=dqd, tau=np.repeat(tau1[:: sc.substeps][:N, None], k, axis=1), disturbance=out_d,
        q=out_q, dq=out_dq, u=out_u, metrics=metrics, scenario=sc,
        diverged={names[j]: float(i0 * Ts) for j, i0 in sorted(diverged.items())},
    )
